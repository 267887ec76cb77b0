"""The shipped detector (python/nova/models/) finds the target in fixed rendered frames it was not trained on.

The frames come from scene seeds EVAL_SEED_BASE + 500 … 505, a range no data set and no default evaluation uses,
fixed before the model was trained; the zoom crop is AdaptiveZoom's after a hit on the true box (α = 2)."""

from __future__ import annotations

import os

import numpy as np
import pytest

pytest.importorskip("onnxruntime")
pytest.importorskip("cv2")

from nova.detection import Detector, OnnxDetector  # noqa: E402
from nova.detection.dataset import EVAL_SEED_BASE, TARGET_LABEL, label_boxes, zoom_crop  # noqa: E402
from nova.detection.evaluate import iou_cxcywh  # noqa: E402
from nova.models import DEFAULT_DETECTOR, DEFAULT_DETECTOR_FULL_FRAME  # noqa: E402

FRAMES = [(EVAL_SEED_BASE + 500 + k, d) for k, d in enumerate((4.0, 7.0, 10.0, 13.0, 16.0, 19.0))]


def _egl() -> bool:
    from nova.sim.world import egl_available

    return egl_available()[0]


def test_shipped_model_files():
    for path in (DEFAULT_DETECTOR, DEFAULT_DETECTOR_FULL_FRAME):
        assert os.path.isfile(path)
        assert os.path.getsize(path) < 10 * 2**20 / 2  # two files, ≤ 10 MB together
    det = OnnxDetector(DEFAULT_DETECTOR)
    assert isinstance(det, Detector)
    assert det.input_size == (320, 256) and det.class_names == ["person", "vehicle"]
    assert OnnxDetector(DEFAULT_DETECTOR_FULL_FRAME).input_size == (640, 480)
    assert "NOVA" in det.metadata["license"] and "NOVA" in det.metadata["author"]


@pytest.mark.skipif(not _egl(), reason="needs MuJoCo offscreen rendering (EGL/OSMesa)")
def test_shipped_model_finds_the_target():
    from nova.detection.dataset import SceneSampler

    det = OnnxDetector(DEFAULT_DETECTOR, classes=["vehicle"])
    rng = np.random.default_rng(0)
    found = []
    for scene_seed, d in FRAMES:
        s = SceneSampler(scene_seed, views=1)
        try:
            v = s.view(0, d)
        finally:
            s.close()
        assert v is not None
        [tgt] = [lb for lb in label_boxes(v.seg, v.seg_alone, v.label_class) if lb.seg_label == TARGET_LABEL]
        crop = zoom_crop(tgt.box, rng, jitter=False)
        dets = det.detect_image(v.rgb, crop)
        best = max((iou_cxcywh([x.box], [tgt.box])[0, 0] for x in dets), default=0.0)
        found.append(round(float(best), 2))
    assert all(iou >= 0.5 for iou in found), f"IoU of the best box with the target per frame: {found}"


def test_nova_bench_detector_times_the_network_and_the_whole_call(capsys):
    import json

    from nova.bench import discover
    from nova.cli import main

    assert "detector" in discover()
    assert main(["bench", "detector", "--runs", "3", "--threads", "1", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["input_wh"] == [320, 256] and out["runs"] == 3 and out["threads"] == 1
    assert out["model"] == os.path.abspath(DEFAULT_DETECTOR)
    for part in ("network", "detect_image"):
        assert 0 < out[part]["median_ms"] <= out[part]["p99_ms"]
    for bad in (["--runs", "0"], ["--threads", "0"], ["--model", "/no/such/model.onnx"]):
        assert main(["bench", "detector", *bad]) == 2
        assert "error" in capsys.readouterr().err
