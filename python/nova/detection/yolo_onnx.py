"""A neural detector backend: a YOLO-layout ONNX model run with onnxruntime (no torch at inference).

Reads the output layout of an ultralytics YOLOv8/11 export and of NOVA's own model (`nova detector train`):
one output `[1, 4 + classes, anchors]`, rows 0-3 the box (cx, cy, w, h) in detector-input pixels, rows 4… the
per-class scores in [0, 1] (already sigmoid). The crop is resized to the model's fixed input either by stretching
(what `AdaptiveZoom` assumes: the crop already has the detector's aspect, the full frame is stretched) or by
letterboxing (what an ultralytics export was trained with); boxes come back in full-image pixels, cut by the crop
border.
"""

from __future__ import annotations

import ast
import json
import logging
import os
from typing import Dict, List, Optional, Sequence, Tuple, Union

import numpy as np

from nova.detection.base import Detection, validate_crop
from nova.onnxrt import fixed_image_input, open_session
from nova.sensors import CameraFrame

_log = logging.getLogger(__name__)

__all__ = ["OnnxDetector", "Preprocessed", "decode_yolo", "nms", "preprocess"]

LETTERBOX_FILL = 114  # grey of the letterbox bars, as ultralytics pads
DEFAULT_CONF = 0.25  # operating threshold of a model whose metadata names none


class Preprocessed:
    """The detector input of one crop and the map back: input px = (crop px) · scale + pad."""

    __slots__ = ("tensor", "scale", "pad", "crop")

    def __init__(self, tensor: np.ndarray, scale: Tuple[float, float], pad: Tuple[float, float],
                 crop: Tuple[int, int, int, int]) -> None:
        self.tensor, self.scale, self.pad, self.crop = tensor, scale, pad, crop

    def to_image(self, boxes_in: np.ndarray) -> np.ndarray:
        """(N, 4) boxes (cx, cy, w, h) in input px → full-image px, cut by the crop border (rows may get w or h 0)."""
        x0, y0, cw, ch = self.crop
        sx, sy = self.scale
        px, py = self.pad
        b = np.asarray(boxes_in, dtype=np.float64).reshape(-1, 4)
        xa = (b[:, 0] - 0.5 * b[:, 2] - px) / sx
        xb = (b[:, 0] + 0.5 * b[:, 2] - px) / sx
        ya = (b[:, 1] - 0.5 * b[:, 3] - py) / sy
        yb = (b[:, 1] + 0.5 * b[:, 3] - py) / sy
        xa, xb = np.clip(xa, 0, cw) + x0, np.clip(xb, 0, cw) + x0
        ya, yb = np.clip(ya, 0, ch) + y0, np.clip(yb, 0, ch) + y0
        return np.stack([0.5 * (xa + xb), 0.5 * (ya + yb), xb - xa, yb - ya], axis=1)


def _resize(img: np.ndarray, w: int, h: int) -> np.ndarray:
    if img.shape[1] == w and img.shape[0] == h:
        return img
    try:
        import cv2
    except ImportError:  # pragma: no cover - depends on the install
        cv2 = None
    if cv2 is not None:
        interp = cv2.INTER_AREA if (w < img.shape[1] and h < img.shape[0]) else cv2.INTER_LINEAR
        return cv2.resize(img, (w, h), interpolation=interp)
    # Pixel-centre nearest neighbour (the 'detect' extra brings OpenCV; this keeps the core usable without it).
    rows = np.minimum(((np.arange(h) + 0.5) * img.shape[0] / h).astype(np.int64), img.shape[0] - 1)
    cols = np.minimum(((np.arange(w) + 0.5) * img.shape[1] / w).astype(np.int64), img.shape[1] - 1)
    return img[rows][:, cols]


def check_image(image) -> np.ndarray:
    """The image as an (H, W, 3) uint8 array; TypeError / ValueError naming what was expected otherwise."""
    if not isinstance(image, np.ndarray):
        raise TypeError(f"image must be a numpy array (H, W, 3) uint8 RGB, got {type(image).__name__}")
    if image.dtype != np.uint8:
        raise TypeError(f"image must be uint8 RGB (H, W, 3), got dtype {image.dtype}")
    if image.ndim != 3 or image.shape[2] != 3 or image.shape[0] < 1 or image.shape[1] < 1:
        raise ValueError(f"image must have shape (H, W, 3) RGB, got {image.shape}")
    return image


def preprocess(image: np.ndarray, crop: Optional[Sequence[int]], input_size: Tuple[int, int],
               resize: str = "stretch") -> Preprocessed:
    """Cut `crop` (x0, y0, w, h) from an RGB uint8 image (None: the whole image), resize it to input_size (w, h)
    by 'stretch' or 'letterbox', and make the (1, 3, h, w) float32 tensor in [0, 1]."""
    image = check_image(image)
    H, W = image.shape[:2]
    crop = (0, 0, W, H) if crop is None else validate_crop(crop, W, H)
    x0, y0, cw, ch = crop
    iw, ih = input_size
    patch = image[y0:y0 + ch, x0:x0 + cw]
    if resize == "stretch":
        scale, pad = (iw / cw, ih / ch), (0.0, 0.0)
        inp = _resize(patch, iw, ih)
    elif resize == "letterbox":
        s = min(iw / cw, ih / ch)
        nw, nh = max(1, min(iw, int(round(cw * s)))), max(1, min(ih, int(round(ch * s))))
        px, py = (iw - nw) // 2, (ih - nh) // 2
        inp = np.full((ih, iw, 3), LETTERBOX_FILL, np.uint8)
        inp[py:py + nh, px:px + nw] = _resize(patch, nw, nh)
        scale, pad = (nw / cw, nh / ch), (float(px), float(py))
    else:
        raise ValueError(f"resize must be 'stretch' or 'letterbox', got {resize!r}")
    tensor = np.ascontiguousarray(inp.transpose(2, 0, 1)[None], dtype=np.float32) * np.float32(1.0 / 255.0)
    return Preprocessed(tensor, scale, pad, crop)


def nms(boxes: np.ndarray, scores: np.ndarray, iou_threshold: float) -> np.ndarray:
    """Indices kept by greedy non-maximum suppression, highest score first; boxes (N, 4) as (cx, cy, w, h)."""
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    x1, y1 = b[:, 0] - 0.5 * b[:, 2], b[:, 1] - 0.5 * b[:, 3]
    x2, y2 = b[:, 0] + 0.5 * b[:, 2], b[:, 1] + 0.5 * b[:, 3]
    area = np.maximum(x2 - x1, 0) * np.maximum(y2 - y1, 0)
    order = np.argsort(-np.asarray(scores), kind="stable")
    keep: List[int] = []
    while order.size:
        i = int(order[0])
        keep.append(i)
        rest = order[1:]
        iw = np.maximum(np.minimum(x2[i], x2[rest]) - np.maximum(x1[i], x1[rest]), 0)
        ih = np.maximum(np.minimum(y2[i], y2[rest]) - np.maximum(y1[i], y1[rest]), 0)
        inter = iw * ih
        iou = inter / np.maximum(area[i] + area[rest] - inter, 1e-12)
        order = rest[iou <= iou_threshold]
    return np.array(keep, dtype=np.int64)


def decode_yolo(output: np.ndarray, conf_threshold: float, iou_threshold: float,
                class_ids: Optional[Sequence[int]] = None, max_detections: int = 100):
    """(boxes (K, 4) cx, cy, w, h input px, scores (K,), classes (K,)) from one `[1, 4 + C, A]` output: best class
    per anchor, class filter, score threshold, class-wise NMS, at most max_detections by score."""
    out = np.asarray(output)
    if out.ndim != 3 or out.shape[0] != 1 or out.shape[1] < 5:
        raise ValueError(f"detector output must have shape [1, 4 + classes, anchors], got {list(out.shape)}")
    pred = out[0].T  # (A, 4 + C)
    scores_all = pred[:, 4:]
    if class_ids is not None:
        mask = np.zeros(scores_all.shape[1], bool)
        mask[list(class_ids)] = True
        scores_all = np.where(mask[None, :], scores_all, -np.inf)
    cls = np.argmax(scores_all, axis=1)
    score = scores_all[np.arange(pred.shape[0]), cls]
    sel = np.nonzero(score >= conf_threshold)[0]
    boxes, score, cls = pred[sel, :4].astype(np.float64), score[sel].astype(np.float64), cls[sel]
    # Class-wise NMS in one pass: boxes of different classes are shifted apart so they never overlap.
    shift = (cls.astype(np.float64) * (np.abs(boxes[:, :2]).max(initial=0.0) + boxes[:, 2:].max(initial=0.0) + 1e4))
    shifted = boxes.copy()
    shifted[:, 0] += shift
    keep = nms(shifted, score, iou_threshold)[:max_detections]
    return boxes[keep], score[keep], cls[keep]


def _parse_names(meta: Dict[str, str]) -> Optional[List[str]]:
    raw = meta.get("names")
    if not raw:
        return None
    try:
        val = ast.literal_eval(raw)
    except (ValueError, SyntaxError):
        return None
    if isinstance(val, dict):
        return [str(val[k]) for k in sorted(val)]
    if isinstance(val, (list, tuple)):
        return [str(v) for v in val]
    return None


def _class_thresholds(text: Optional[str], names: Sequence[str], default: float) -> Optional[np.ndarray]:
    """The ``conf_thresholds`` metadata (a JSON object class name → threshold in [0, 1]) as one value per class,
    ``default`` for a class it does not name; None without it. A malformed entry is ignored with a warning."""
    if not text:
        return None
    try:
        val = json.loads(text)
        if not isinstance(val, dict):
            raise ValueError("not an object")
        out = np.full(len(names), float(default))
        for k, v in val.items():
            if k in names:
                if not (isinstance(v, (int, float)) and not isinstance(v, bool) and 0.0 <= float(v) <= 1.0):
                    raise ValueError(f"{k!r}: {v!r} is not a number in [0, 1]")
                out[list(names).index(k)] = float(v)
        return out
    except ValueError as e:  # json.JSONDecodeError is a ValueError
        _log.warning("the model's conf_thresholds metadata %r is not usable (%s): one threshold, %g, for all classes",
                     text, e, default)
        return None


class OnnxDetector:
    """A YOLO-layout ONNX detector implementing :class:`nova.detection.Detector`.

    `classes` keeps only those class names (or indices); `conf_threshold` is the operating threshold (default: the
    model's `conf_threshold` metadata, which `nova detector train` chooses on validation data, else 0.25). Class names
    come from the model's metadata (`names`, as ultralytics and NOVA write it) or from `class_names`.
    """

    def __init__(self, model_path: Union[str, os.PathLike], *, conf_threshold: Optional[float] = None,
                 iou_threshold: float = 0.5, classes: Optional[Sequence[Union[str, int]]] = None,
                 class_names: Optional[Sequence[str]] = None, resize: str = "stretch", threads: int = 2,
                 max_detections: int = 100) -> None:
        if resize not in ("stretch", "letterbox"):
            raise ValueError(f"resize must be 'stretch' or 'letterbox', got {resize!r}")
        for name, v in (("conf_threshold", conf_threshold), ("iou_threshold", iou_threshold)):
            if name == "conf_threshold" and v is None:
                continue
            if not (isinstance(v, (int, float)) and 0.0 <= float(v) <= 1.0):
                raise ValueError(f"{name} must be a number in [0, 1], got {v!r}")
        self.session = open_session(model_path, threads, "nova.models.DEFAULT_DETECTOR")
        path = os.fspath(model_path)
        self.input_name, self.input_size = fixed_image_input(self.session, path)
        outputs = self.session.get_outputs()
        if len(outputs) < 1:
            raise ValueError(f"{path!r}: the model has no output")
        self.output_name = outputs[0].name
        oshape = list(outputs[0].shape)
        meta = self.session.get_modelmeta().custom_metadata_map
        names = list(class_names) if class_names is not None else _parse_names(meta)
        n_rows = oshape[1] if len(oshape) == 3 and isinstance(oshape[1], int) else None
        if len(oshape) != 3 or (isinstance(oshape[0], int) and oshape[0] != 1):
            raise ValueError(f"{path!r}: expected the output layout [1, 4 + classes, anchors], got {oshape}")
        if n_rows is not None:
            if n_rows < 5:
                raise ValueError(f"{path!r}: expected the output layout [1, 4 + classes, anchors], got {oshape} "
                                 "(fewer than 5 rows)")
            if isinstance(oshape[2], int) and oshape[2] < n_rows:
                raise ValueError(f"{path!r}: expected the output layout [1, 4 + classes, anchors], got {oshape}: "
                                 "fewer anchors than rows, probably the transposed [1, anchors, 4 + classes]")
            if names is not None and len(names) != n_rows - 4:
                raise ValueError(f"{path!r}: {len(names)} class names but the output has {n_rows - 4} class rows "
                                 f"({oshape})")
        if names is None:
            if n_rows is None:
                raise ValueError(f"{path!r}: output {oshape} has a dynamic class dimension and no 'names' metadata; "
                                 "pass class_names")
            names = [f"class{i}" for i in range(n_rows - 4)]
        self.class_names: List[str] = names
        self.class_ids: Optional[List[int]] = None
        if classes is not None:
            ids = []
            for c in classes:
                if isinstance(c, str):
                    if c not in names:
                        raise ValueError(f"class {c!r} is not one of the model's classes {names}")
                    ids.append(names.index(c))
                elif isinstance(c, (int, np.integer)) and not isinstance(c, bool) and 0 <= int(c) < len(names):
                    ids.append(int(c))
                else:
                    raise ValueError(f"class {c!r} must be a name in {names} or an index in [0, {len(names)})")
            self.class_ids = ids
        self.class_thresholds: Optional[np.ndarray] = None
        """Per-class operating thresholds (one per class, in class order) when the model's metadata names them
        (``conf_thresholds``, which `nova detector train` / `calibrate` write) and no conf_threshold was passed;
        None: conf_threshold for every class."""
        if conf_threshold is None:  # the model's own operating threshold (NOVA writes it), else 0.25
            try:
                conf_threshold = float(meta.get("conf_threshold", DEFAULT_CONF))
            except ValueError:
                conf_threshold = DEFAULT_CONF
            self.class_thresholds = _class_thresholds(meta.get("conf_thresholds"), names, float(conf_threshold))
        self.conf_threshold = float(conf_threshold)
        self.iou_threshold = float(iou_threshold)
        self.resize = resize
        self.max_detections = int(max_detections)
        self.metadata = dict(meta)

    def raw(self, tensor: np.ndarray) -> np.ndarray:
        """The model's raw output for a (1, 3, h, w) float32 input; ValueError if its layout is not YOLO's."""
        out = self.session.run([self.output_name], {self.input_name: tensor})[0]
        if out.ndim != 3 or out.shape[0] != 1 or out.shape[1] != 4 + len(self.class_names):
            raise ValueError(f"model output has shape {list(out.shape)}, expected [1, {4 + len(self.class_names)}, "
                             "anchors] (4 box rows + one row per class)")
        return out

    def detect_image(self, image: np.ndarray, crop: Optional[Sequence[int]] = None) -> List[Detection]:
        """Detections (boxes in full-image px) in `crop` (x0, y0, w, h) of an RGB uint8 image (None: all of it)."""
        pre = preprocess(image, crop, self.input_size, self.resize)
        ct = self.class_thresholds
        boxes, scores, cls = decode_yolo(self.raw(pre.tensor), self.conf_threshold if ct is None else float(ct.min()),
                                         self.iou_threshold, self.class_ids, self.max_detections)
        if ct is not None:
            keep = scores >= ct[cls.astype(int)]
            boxes, scores, cls = boxes[keep], scores[keep], cls[keep]
        full = pre.to_image(boxes)
        return [Detection(tuple(float(v) for v in full[i]), float(scores[i]), self.class_names[int(cls[i])])
                for i in range(full.shape[0]) if full[i, 2] > 0 and full[i, 3] > 0]

    def detect(self, frame: CameraFrame, crop: Tuple[int, int, int, int]) -> List[Detection]:
        """Detector interface: the frame's RGB image inside the crop."""
        if frame.rgb is None:
            raise ValueError("OnnxDetector needs frame.rgb, an (H, W, 3) uint8 image; this frame has none (the "
                             "simulator's fast mode renders no RGB: use render=True or the SimulatedDetector)")
        return self.detect_image(frame.rgb, crop)
