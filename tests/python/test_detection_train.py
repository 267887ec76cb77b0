"""A two-iteration training smoke test: a tiny YOLO-layout data set written here, `train`, and the exported ONNX
models load in OnnxDetector with NOVA's classes and the YOLO output layout. Skipped when torch (the 'train' extra)
is absent."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

torch = pytest.importorskip("torch", reason="torch is a training-only extra (pip install 'nova-autonomy[train]')")
pytest.importorskip("onnx")
pytest.importorskip("onnxruntime")
cv2 = pytest.importorskip("cv2")

from nova.detection import OnnxDetector  # noqa: E402
from nova.detection.dataset import CLASSES  # noqa: E402
from nova.detection.train import TrainSettings, build_model, detection_loss, train  # noqa: E402


def _tiny_dataset(root, n: int = 8):
    rng = np.random.default_rng(0)
    for split in ("train", "val"):
        os.makedirs(root / "images" / split)
        os.makedirs(root / "labels" / split)
    for i in range(n):
        img = np.full((256, 320, 3), 90, np.uint8)
        x, y = int(rng.integers(20, 250)), int(rng.integers(20, 180))
        img[y:y + 60, x:x + 40] = (200, 30, 20)
        cv2.imwrite(str(root / "images" / "train" / f"{i}.jpg"), img)
        (root / "labels" / "train" / f"{i}.txt").write_text(
            f"1 {(x + 20) / 320:.5f} {(y + 30) / 256:.5f} {40 / 320:.5f} {60 / 256:.5f}\n")
    return str(root)


def test_two_iterations_export_a_loadable_onnx(tmp_path):
    data = _tiny_dataset(tmp_path / "data")
    out = str(tmp_path / "m.onnx")
    s = TrainSettings(epochs=1, batch=4, width=8, max_iters=2, warmup_iters=1)
    res = train(data, out, s, progress=False)
    assert res["iters"] == 2 and res["train_images"] == 8
    for path, size in ((out, (320, 256)), (res["model_640x480"], (640, 480))):
        det = OnnxDetector(path, conf_threshold=0.0)
        assert det.input_size == size and det.class_names == list(CLASSES)
        a = sum((size[0] // s) * (size[1] // s) for s in (8, 16, 32))
        raw = det.raw(np.zeros((1, 3, size[1], size[0]), np.float32))
        assert raw.shape == (1, 4 + len(CLASSES), a)
        assert np.all((raw[0, 4:] >= 0) & (raw[0, 4:] <= 1)) and np.all(raw[0, 2:4] > 0)
        meta = json.loads(det.metadata["nova_train"])
        assert meta["iters"] == 2
    # The checkpoint resumes: two more iterations continue from iteration 2.
    res2 = train(data, out, TrainSettings(epochs=2, batch=4, width=8, max_iters=4, warmup_iters=1),
                 progress=False)
    assert res2["iters"] == 4 and res2["checkpoint"] == out + ".ckpt"


def test_loss_falls_on_one_batch():
    """The assignment and losses train: 30 steps on one batch lower the loss by more than half."""
    torch.manual_seed(0)
    net = build_model(2, 8)
    x = torch.full((2, 3, 128, 160), 0.35)
    x[:, 0, 30:90, 40:80] = 0.8
    gb = torch.tensor([[[40.0, 30.0, 80.0, 90.0]], [[40.0, 30.0, 80.0, 90.0]]])
    gc = torch.tensor([[1], [1]])
    gm = torch.ones(2, 1, dtype=torch.bool)
    opt = torch.optim.Adam(net.parameters(), 3e-3)
    losses = []
    for _ in range(30):
        loss, _ = detection_loss(torch, net(x), gb, gc, gm)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(float(loss))
    assert losses[-1] < 0.5 * losses[0]


def test_bad_arguments(tmp_path):
    with pytest.raises(ValueError, match=".onnx"):
        train(str(tmp_path), str(tmp_path / "m.pt"))
    with pytest.raises(ValueError, match="not a folder"):
        train(str(tmp_path / "nope"), str(tmp_path / "m.onnx"))
    with pytest.raises(ValueError, match="no images"):
        train(str(tmp_path), str(tmp_path / "m.onnx"))
    with pytest.raises(ValueError, match="epochs"):
        train(str(tmp_path), str(tmp_path / "m.onnx"), TrainSettings(epochs=0))
