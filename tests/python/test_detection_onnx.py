"""The ONNX (YOLO-layout) detector on small graphs built here with known outputs: decode, class filter, NMS,
crop → full-image mapping with stretch and letterbox, boxes cut by the crop border, bad input."""

from __future__ import annotations

import numpy as np
import pytest

onnx = pytest.importorskip("onnx")
pytest.importorskip("onnxruntime")
from onnx import TensorProto, helper  # noqa: E402

from nova.detection import Detector, OnnxDetector  # noqa: E402
from nova.detection.yolo_onnx import decode_yolo, nms, preprocess  # noqa: E402
from nova.sensors import CameraFrame  # noqa: E402

NAMES = ["person", "vehicle", "dog"]
IN_W, IN_H = 64, 48


def _model(path, table: np.ndarray, in_w: int = IN_W, in_h: int = IN_H, names=NAMES, out_shape=None,
           meta=None) -> str:
    """An ONNX model whose output is `table` (plus 0 × the input's sum, so the input is really consumed)."""
    table = np.asarray(table, np.float32)
    const = helper.make_tensor("table", TensorProto.FLOAT, table.shape, table.ravel().tolist())
    nodes = [
        helper.make_node("Constant", [], ["t"], value=const),
        helper.make_node("ReduceSum", ["images"], ["s"], keepdims=0),
        helper.make_node("Constant", [], ["zero"], value=helper.make_tensor("z", TensorProto.FLOAT, [], [0.0])),
        helper.make_node("Mul", ["s", "zero"], ["s0"]),
        helper.make_node("Add", ["t", "s0"], ["output0"]),
    ]
    graph = helper.make_graph(
        nodes, "yolo_stub", [helper.make_tensor_value_info("images", TensorProto.FLOAT, [1, 3, in_h, in_w])],
        [helper.make_tensor_value_info("output0", TensorProto.FLOAT, out_shape or list(table.shape))])
    m = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    m.ir_version = 8
    props = dict(meta or {})
    if names is not None:
        props["names"] = repr({i: n for i, n in enumerate(names)})
    if props:
        helper.set_model_props(m, props)
    onnx.checker.check_model(m)
    onnx.save(m, str(path))
    return str(path)


def _table(rows):
    """rows: (cx, cy, w, h, score per class…) per anchor → [1, 4 + C, A], padded with score-0 anchors to 16
    (a real model has far more anchors than rows; fewer reads as the transposed layout)."""
    a = np.asarray(rows, np.float32)
    a = np.concatenate([a, np.zeros((max(16 - len(a), 0), a.shape[1]), np.float32)])
    return a.T[None]


def test_decode_class_filter_and_nms(tmp_path):
    rows = [
        (20, 20, 10, 10, 0.90, 0.10, 0.0),  # person
        (21, 20, 10, 10, 0.80, 0.05, 0.0),  # person, overlaps the first (IoU ≈ 0.82) → suppressed
        (22, 21, 10, 10, 0.10, 0.70, 0.0),  # vehicle on the same spot: another class, kept
        (50, 30, 8, 8, 0.05, 0.10, 0.0),  # below the threshold
        (45, 10, 6, 6, 0.0, 0.0, 0.60),  # dog
    ]
    det = OnnxDetector(_model(tmp_path / "m.onnx", _table(rows)), iou_threshold=0.5)
    assert det.input_size == (IN_W, IN_H) and det.class_names == NAMES
    assert det.conf_threshold == 0.25  # no threshold in the metadata
    assert isinstance(det, Detector)
    img = np.zeros((IN_H, IN_W, 3), np.uint8)  # input-sized image: input px = image px
    out = det.detect_image(img)
    got = sorted((d.label, round(d.confidence, 2), tuple(round(v, 3) for v in d.box)) for d in out)
    assert got == [("dog", 0.6, (45, 10, 6, 6)), ("person", 0.9, (20, 20, 10, 10)),
                   ("vehicle", 0.7, (22, 21, 10, 10))]
    only = OnnxDetector(_model(tmp_path / "m.onnx", _table(rows)), classes=["vehicle", 2])
    assert sorted(d.label for d in only.detect_image(img)) == ["dog", "vehicle"]
    # With the filter the vehicle row's vehicle score is its best class even where person scores higher.
    rows2 = [(20, 20, 10, 10, 0.90, 0.30, 0.0)]
    veh = OnnxDetector(_model(tmp_path / "m2.onnx", _table(rows2)), classes=["vehicle"])
    [d] = veh.detect_image(img)
    assert d.label == "vehicle" and d.confidence == pytest.approx(0.3)


def test_threshold_from_metadata(tmp_path):
    rows = [(20, 20, 10, 10, 0.5, 0, 0), (40, 30, 10, 10, 0.3, 0, 0)]
    path = _model(tmp_path / "m.onnx", _table(rows), meta={"conf_threshold": "0.4"})
    det = OnnxDetector(path)
    assert det.conf_threshold == 0.4
    assert [d.confidence for d in det.detect_image(np.zeros((IN_H, IN_W, 3), np.uint8))] == [0.5]
    assert len(OnnxDetector(path, conf_threshold=0.2).detect_image(np.zeros((IN_H, IN_W, 3), np.uint8))) == 2


def test_per_class_thresholds_from_metadata(tmp_path, caplog):
    rows = [(10, 10, 8, 8, 0.45, 0, 0), (30, 10, 8, 8, 0, 0.45, 0), (50, 30, 8, 8, 0, 0, 0.45),
            (10, 35, 8, 8, 0.3, 0, 0)]
    img = np.zeros((IN_H, IN_W, 3), np.uint8)
    meta = {"conf_threshold": "0.5", "conf_thresholds": '{"person": 0.4, "vehicle": 0.6}'}
    det = OnnxDetector(_model(tmp_path / "m.onnx", _table(rows), meta=meta))
    # person 0.4 and vehicle 0.6 from the per-class entry; dog, which it does not name, the single 0.5.
    assert det.class_thresholds.tolist() == [0.4, 0.6, 0.5] and det.conf_threshold == 0.5
    assert [(d.label, round(d.confidence, 2)) for d in det.detect_image(img)] == [("person", 0.45)]
    # An explicit threshold is one threshold for every class.
    explicit = OnnxDetector(_model(tmp_path / "m.onnx", _table(rows), meta=meta), conf_threshold=0.2)
    assert explicit.class_thresholds is None and len(explicit.detect_image(img)) == 4
    # Malformed per-class metadata falls back to the single threshold, with a warning.
    for bad in ("[0.4]", '{"person": 2}', "{not json", '{"person": true}'):
        caplog.clear()
        d = OnnxDetector(_model(tmp_path / "b.onnx", _table(rows), meta={"conf_threshold": "0.4",
                                                                        "conf_thresholds": bad}))
        assert d.class_thresholds is None and "conf_thresholds" in caplog.text
        assert sorted(x.label for x in d.detect_image(img)) == ["dog", "person", "vehicle"]


def test_nms_keeps_highest_and_separate_boxes():
    boxes = np.array([[0, 0, 10, 10], [1, 0, 10, 10], [30, 30, 10, 10], [0.5, 0.5, 10, 10]], float)
    scores = np.array([0.5, 0.9, 0.8, 0.7])
    assert nms(boxes, scores, 0.5).tolist() == [1, 2]
    assert nms(boxes, scores, 0.95).tolist() == [1, 2, 3, 0]  # IoU < 0.95: all kept, by score


def test_max_detections_by_score():
    rows = [(10 * i + 5, 5, 4, 4, 0.3 + 0.05 * i) for i in range(6)]
    boxes, scores, cls = decode_yolo(_table(rows), 0.25, 0.5, max_detections=3)
    assert scores.tolist() == pytest.approx([0.55, 0.5, 0.45]) and cls.tolist() == [0, 0, 0]


def test_stretch_crop_maps_to_full_image(tmp_path):
    # Crop (100, 50, 128, 96) of a 640×480 image → 64×48 input: scale 0.5 both ways.
    rows = [(32, 24, 16, 8, 0.9, 0, 0)]
    det = OnnxDetector(_model(tmp_path / "m.onnx", _table(rows)))
    frame = CameraFrame(0.0, np.zeros((480, 640, 3), np.uint8), np.zeros((480, 640), np.float32))
    [d] = det.detect(frame, (100, 50, 128, 96))
    assert d.box == pytest.approx((100 + 64, 50 + 48, 32, 16))


def test_letterbox_crop_maps_to_full_image(tmp_path):
    # A 200×100 crop into 64×48 letterboxed: scale 0.32, resized to 64×32, padded 8 px top and bottom.
    pre = preprocess(np.full((300, 400, 3), 200, np.uint8), (50, 60, 200, 100), (IN_W, IN_H), "letterbox")
    assert pre.scale == pytest.approx((0.32, 0.32)) and pre.pad == (0.0, 8.0)
    t = pre.tensor[0]
    assert t.shape == (3, IN_H, IN_W)
    assert np.allclose(t[:, :8], 114 / 255) and np.allclose(t[:, 40:], 114 / 255)  # bars
    assert np.allclose(t[:, 8:40], 200 / 255)  # the image
    rows = [(32, 24, 16, 16, 0.9, 0, 0)]
    det = OnnxDetector(_model(tmp_path / "m.onnx", _table(rows)), resize="letterbox")
    [d] = det.detect_image(np.zeros((300, 400, 3), np.uint8), (50, 60, 200, 100))
    assert d.box == pytest.approx((50 + 100, 60 + 50, 16 / 0.32, 16 / 0.32))


def test_boxes_cut_by_the_crop_border(tmp_path):
    rows = [
        (2, 24, 12, 10, 0.9, 0, 0),  # overhangs the left edge of the input by 4 px
        (62, 46, 8, 8, 0, 0.8, 0),  # overhangs right and bottom by 2 px
        (-20, 10, 8, 8, 0, 0, 0.7),  # wholly outside: dropped
    ]
    det = OnnxDetector(_model(tmp_path / "m.onnx", _table(rows)))
    out = {d.label: d.box for d in det.detect_image(np.zeros((96, 128, 3), np.uint8), (0, 0, 128, 96))}
    assert set(out) == {"person", "vehicle"}
    # Input → image scale 2: person x ∈ [−4, 8] → [0, 16]; vehicle x ∈ [58, 66] → [116, 128], y [84, 96].
    assert out["person"] == pytest.approx((8, 48, 16, 20))
    assert out["vehicle"] == pytest.approx((122, 90, 12, 12))
    # Inside a crop the border is the crop's, not the image's.
    crop_out = {d.label: d.box for d in det.detect_image(np.zeros((480, 640, 3), np.uint8), (200, 100, 64, 48))}
    assert crop_out["person"] == pytest.approx((200 + 4, 100 + 24, 8, 10))


def test_bad_model_files(tmp_path):
    with pytest.raises(ValueError, match="does not exist"):
        OnnxDetector(tmp_path / "missing.onnx")
    bad = tmp_path / "corrupt.onnx"
    bad.write_bytes(b"this is not a protobuf" * 10)
    with pytest.raises(ValueError, match="not a loadable ONNX model"):
        OnnxDetector(bad)
    with pytest.raises(TypeError, match="path"):
        OnnxDetector(12)
    # Transposed layout [1, anchors, 4 + C] (as some exports write it).
    t = np.zeros((1, 10, 7), np.float32)
    with pytest.raises(ValueError, match="transposed"):
        OnnxDetector(_model(tmp_path / "t.onnx", t, names=None))
    with pytest.raises(ValueError, match="2 class names but the output has 3 class rows"):
        OnnxDetector(_model(tmp_path / "n.onnx", _table([(1, 1, 1, 1, 0, 0, 0)] * 8), names=["a", "b"]))
    two_d = np.zeros((7, 10), np.float32)
    with pytest.raises(ValueError, match=r"\[1, 4 \+ classes, anchors\]"):
        OnnxDetector(_model(tmp_path / "2d.onnx", two_d))
    with pytest.raises(ValueError, match="not one of the model's classes"):
        OnnxDetector(_model(tmp_path / "c.onnx", _table([(1, 1, 1, 1, 0, 0, 0)] * 8)), classes=["cat"])


def test_bad_images(tmp_path):
    det = OnnxDetector(_model(tmp_path / "m.onnx", _table([(1, 1, 1, 1, 0.9, 0, 0)] * 8)))
    with pytest.raises(TypeError, match="uint8"):
        det.detect_image(np.zeros((48, 64, 3), np.float32))
    with pytest.raises(ValueError, match=r"\(H, W, 3\)"):
        det.detect_image(np.zeros((48, 64), np.uint8))
    with pytest.raises(TypeError, match="numpy array"):
        det.detect_image([[0, 0, 0]])
    with pytest.raises(ValueError, match="outside"):
        det.detect_image(np.zeros((48, 64, 3), np.uint8), (100, 100, 10, 10))
    with pytest.raises(ValueError, match="frame.rgb"):
        det.detect(CameraFrame(0.0, None, np.zeros((48, 64), np.float32)), (0, 0, 64, 48))


def test_nova_detector_calibrate_writes_one_threshold_and_one_per_class(tmp_path):
    import json
    import os

    import cv2

    from nova.cli import main
    from nova.detection.train import calibrate_model, full_frame_twin

    # A 320×256 stub that always sees a vehicle where the labels have one (score 0.7) and a person where there is
    # none (0.47, a false positive in every image).
    rows = [(100, 100, 40, 40, 0.0, 0.7), (250, 200, 20, 40, 0.47, 0.0)]
    model = _model(tmp_path / "m.onnx", _table(rows), in_w=320, in_h=256, names=["person", "vehicle"],
                   meta={"author": "test"})
    twin = _model(full_frame_twin(model), _table(rows), in_w=320, in_h=256, names=["person", "vehicle"])
    data = tmp_path / "data"
    os.makedirs(data / "images" / "val")
    os.makedirs(data / "labels" / "val")
    for k in range(4):
        cv2.imwrite(str(data / "images" / "val" / f"i{k}.png"), np.zeros((256, 320, 3), np.uint8))
        (data / "labels" / "val" / f"i{k}.txt").write_text(f"1 {100 / 320} {100 / 256} {40 / 320} {40 / 256}\n")
    out = calibrate_model(model, str(data))
    # One threshold for all: the lowest grid value above the person's 0.47; per class: the vehicle needs none.
    assert out["threshold"] == 0.5 and out["per_class"] == {"person": 0.5, "vehicle": 0.2}
    assert out["models"] == [model, twin]
    for path in (model, twin):
        det = OnnxDetector(path)
        assert det.conf_threshold == 0.5 and det.class_thresholds.tolist() == [0.5, 0.2]
        assert json.loads(det.metadata["nova_calibration"])["val_images"] == 4
    assert OnnxDetector(model).metadata["author"] == "test"  # other metadata kept
    assert main(["detector", "calibrate", "--model", model, "--data", str(data)]) == 0
    assert main(["detector", "calibrate", "--model", model, "--data", str(data), "--fp-per-100", "0"]) == 2
    assert main(["detector", "calibrate", "--model", model, "--data", str(tmp_path / "nothing")]) == 2
    assert main(["detector", "calibrate", "--model", str(tmp_path / "none.onnx"), "--data", str(data)]) == 2
