"""The neural detector in the loop (issue 17, step 1): `perception.detector.backend: onnx` / `nova sim --detector`
fly NOVA's shipped ONNX model on the rendered RGB image through the same Detector interface."""

from __future__ import annotations

import pytest

from nova.config import ConfigError, NovaConfig
from nova.config.perception import DetectorConfig

pytest.importorskip("onnxruntime")


def test_the_detector_section_checks_its_backend_settings():
    assert DetectorConfig().backend == "simulated"
    with pytest.raises(ConfigError, match="model_path is for backend 'onnx'"):
        NovaConfig.from_dict({"perception": {"detector": {"model_path": "m.onnx"}}})
    with pytest.raises(ConfigError, match="at least one class"):
        NovaConfig.from_dict({"perception": {"detector": {"backend": "onnx", "classes": []}}})
    with pytest.raises(ConfigError, match="backend"):
        NovaConfig.from_dict({"perception": {"detector": {"backend": "yolo"}}})


def test_the_factory_builds_the_shipped_model_for_the_target_class_and_refuses_what_it_cannot_build(tmp_path):
    from nova.detection import OnnxDetector, neural_detector

    det = neural_detector(DetectorConfig(backend="onnx"))
    assert isinstance(det, OnnxDetector) and det.input_size == (320, 256)
    assert [det.class_names[i] for i in det.class_ids] == ["vehicle"]
    with pytest.raises(ValueError, match="simulated detector is built by the simulator"):
        neural_detector(DetectorConfig())
    with pytest.raises(ValueError, match="is not a file"):
        neural_detector(DetectorConfig(backend="onnx", model_path=str(tmp_path / "missing.onnx")))
    bad = tmp_path / "bad.onnx"
    bad.write_bytes(b"not a model")
    with pytest.raises(ValueError):
        neural_detector(DetectorConfig(backend="onnx", model_path=str(bad)))
    with pytest.raises(TypeError, match="DetectorConfig"):
        neural_detector({"backend": "onnx"})


@pytest.mark.parametrize("args, message", [
    (["--detector", "onnx", "--fast"], "renders no RGB"),
    (["--detector", "yolo"], "simulated, onnx or onnx:PATH"),
    (["--detector", "onnx:"], "needs a path"),
    (["--detector", "simulated:x.onnx"], "simulated, onnx or onnx:PATH"),
])
def test_nova_sim_rejects_a_detector_it_cannot_fly(args, message, capsys, tmp_path):
    from nova.cli import main

    assert main(["sim", "--scenario", "urban-maze", "--duration", "1", "--out", str(tmp_path), *args]) == 2
    assert message in capsys.readouterr().err


def test_the_shipped_network_acquires_and_tracks_the_target_in_a_rendered_mission(monkeypatch):
    """Urban-maze, rendered with RGB, 4 s: the network's boxes seed the track and keep it (no simulated labels
    read by the detector; the identity metric reads them afterwards)."""
    from nova.detection.yolo_onnx import OnnxDetector
    from nova.sim.config import SimConfig
    from nova.sim.runner import make_mission_world, run_mission

    calls = []
    detect = OnnxDetector.detect
    monkeypatch.setattr(OnnxDetector, "detect",
                        lambda self, frame, crop: calls.append((crop, self.input_size)) or detect(self, frame, crop))

    config = NovaConfig().updated({"perception": {"detector": {"backend": "onnx"}}})
    world, config = make_mission_world("urban-maze", seed=0, render=True, config=config, render_rgb=True)
    result = run_mission(world, seed=0, duration_s=4.0, config=config, sim=SimConfig())
    m = result.metrics
    assert len(calls) == len(result.frames) > 90  # every frame of 4 s at 30 Hz went through the network
    # The prompt: the whole frame through the shipped 640×480 twin until the acquisition (seed_frames of them, the
    # target is in view from the start); then the 320×256 network on the zoom crop.
    n_prompt = config.pipeline.seed_frames
    assert calls[:n_prompt] == [((0, 0, 640, 480), (640, 480))] * n_prompt
    assert calls[n_prompt][1] == (320, 256) and calls[-1][0] != calls[0][0]
    assert m["collisions"] == 0 and m["identity_switches"] == 0
    assert m["detection_rate"] > 0.8


def test_a_real_camera_gets_the_configured_network_and_no_simulated_detector():
    """`nova run`'s pipeline for a source without a simulator seed (a RealSense, a replayed real log)."""
    pytest.importorskip("pymavlink")
    from nova.detection import OnnxDetector
    from nova.detection.factory import with_detector
    from nova.runtime.cli import build_pipeline

    with pytest.raises(ValueError, match="a real camera needs a real detector: --detector onnx"):
        build_pipeline(NovaConfig(), {})
    pipeline = build_pipeline(with_detector(NovaConfig(), "onnx"), {})
    assert isinstance(pipeline.detector, OnnxDetector) and pipeline.relative_disparity is None
    assert with_detector(NovaConfig(), None) == NovaConfig()
    assert with_detector(NovaConfig(), "onnx:/m.onnx").perception.detector.model_path == "/m.onnx"
