"""The evaluation's scoring: greedy matching with ignored objects, COCO-style AP, IoU."""

from __future__ import annotations

import numpy as np
import pytest

from nova.detection.evaluate import average_precision, iou_cxcywh, match


def test_iou():
    a = np.array([[10, 10, 10, 10]])
    assert iou_cxcywh(a, a)[0, 0] == pytest.approx(1.0)
    assert iou_cxcywh(a, [[15, 10, 10, 10]])[0, 0] == pytest.approx(50 / 150)
    assert iou_cxcywh(a, [[40, 40, 4, 4]])[0, 0] == 0.0


def test_match_greedy_by_score_with_ignored_objects():
    gt = np.array([[10, 10, 10, 10], [50, 50, 10, 10], [90, 90, 10, 10]], float)
    ignore = np.array([False, False, True])
    det = np.array([[10, 10, 10, 10], [11, 10, 10, 10], [50, 51, 10, 10], [90, 90, 10, 10], [200, 200, 5, 5]])
    scores = np.array([0.6, 0.9, 0.8, 0.7, 0.5])
    tp, ign, hit = match(det, scores, gt, ignore, 0.5)
    # The 0.9 box takes object 0, so the 0.6 box on it is a duplicate (false); the ignored object's box is neither.
    assert tp.tolist() == [False, True, True, False, False]
    assert ign.tolist() == [False, False, False, True, False]
    assert hit.tolist() == [True, True, False]


def test_average_precision():
    assert average_precision(np.array([0.9, 0.8]), np.array([True, True]), 2) == pytest.approx(1.0)
    assert average_precision(np.array([0.9]), np.array([True]), 2) == pytest.approx(51 / 101)  # recall 0.5 only
    # A false positive ranked first: precision 0.5 at recall 1 (both recall points).
    assert average_precision(np.array([0.9, 0.8]), np.array([False, True]), 1) == pytest.approx(0.5)
    assert average_precision(np.zeros(0), np.zeros(0, bool), 3) == 0.0
    assert np.isnan(average_precision(np.zeros(0), np.zeros(0, bool), 0))


def _egl() -> bool:
    from nova.sim.world import egl_available

    return egl_available()[0]


@pytest.mark.skipif(not _egl(), reason="needs MuJoCo offscreen rendering (EGL/OSMesa)")
def test_evaluate_scores_at_the_models_per_class_operating_point(tmp_path):
    pytest.importorskip("onnxruntime")
    import json

    from nova.detection.evaluate import evaluate, format_markdown
    from nova.detection.yolo_onnx import OnnxDetector
    from nova.models import DEFAULT_DETECTOR

    rep = evaluate(frames=2, decoys=1, progress=False, out_dir=str(tmp_path))
    meta = OnnxDetector(DEFAULT_DETECTOR).metadata
    per_class = json.loads(meta["conf_thresholds"]) if "conf_thresholds" in meta else None
    expected = per_class or {c: float(meta["conf_threshold"]) for c in ("person", "vehicle")}
    assert rep["thresholds"] == pytest.approx(expected) and rep["threshold"] == float(meta["conf_threshold"])
    assert rep["frames"] == 2 and rep["decoys"]["trials"] == 1
    assert {"zoom", "full"} <= set(rep["decoys"]) and "latency_320x256" in rep
    assert "| zoom crop 320×256 |" in format_markdown(rep)
    assert (tmp_path / "report.json").is_file()
