"""A monocular relative-disparity network in onnxruntime: :class:`OnnxRelativeDisparity` (docs/perception.md,
"A monocular network").

It reads a model with one fixed-size RGB input [1, 3, H, W] and one output of relative disparity (larger = nearer,
up to an unknown monotone map: what Depth-Anything-V2 and MiDaS give), [1, H', W'] or [1, 1, H', W'], and returns it
resized to the camera frame. A fixed size, because the dynamic-shape ONNX export of Depth-Anything-V2 was measured
on this project's machines to give wrong results silently: export one size per resolution
(:func:`nova.depth.export.export_depth_anything_v2`).
"""

from __future__ import annotations

import os
from typing import Sequence, Union

import numpy as np

from nova.detection.yolo_onnx import _resize, check_image  # the detector's resize: area when it shrinks
from nova.onnxrt import fixed_image_input, open_session
from nova.sensors import CameraFrame

__all__ = ["IMAGENET_MEAN", "IMAGENET_STD", "OnnxRelativeDisparity"]

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)
"""Depth-Anything-V2's input normalisation (RGB in [0, 1], then (x − mean) / std per channel)."""


def _triple(name: str, v: Sequence[float]) -> np.ndarray:
    arr = np.asarray(v, dtype=np.float32)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be 3 finite numbers (R, G, B), got {v!r}")
    return arr


class OnnxRelativeDisparity:
    """Implements :class:`nova.depth.RelativeDisparity` with an ONNX network on the frame's RGB image.

    ``mean`` / ``std``: the input normalisation (default Depth-Anything-V2's, ImageNet's); ``threads``: onnxruntime
    intra-op threads. The input size is the model's own (fixed) one; the frame is resized to it (stretched), the
    output back to the frame's size.
    """

    def __init__(self, model_path: Union[str, os.PathLike], *, mean: Sequence[float] = IMAGENET_MEAN,
                 std: Sequence[float] = IMAGENET_STD, threads: int = 2) -> None:
        self.mean, self.std = _triple("mean", mean), _triple("std", std)
        if np.any(self.std <= 0):
            raise ValueError(f"std must be > 0 per channel, got {tuple(std)}")
        self.session = open_session(model_path, threads, "an export of nova.depth.export.export_depth_anything_v2")
        path = os.fspath(model_path)
        self.input_name, self.input_size = fixed_image_input(
            self.session, path, " (export one fixed size: Depth-Anything-V2's dynamic-shape export was measured to "
                                "give wrong results silently)")
        outputs = self.session.get_outputs()
        if len(outputs) < 1:
            raise ValueError(f"{path!r}: the model has no output")
        self.output_name = outputs[0].name
        oshape = list(outputs[0].shape)
        if not (len(oshape) == 3 or (len(oshape) == 4 and oshape[1] in (1, "1"))):
            raise ValueError(f"{path!r}: expected a relative-disparity output [1, H, W] or [1, 1, H, W], got {oshape}")
        self.path = path

    def infer(self, rgb: np.ndarray) -> np.ndarray:
        """The network's relative disparity (h', w') float32 for an (H, W, 3) uint8 RGB image, at its output size;
        ValueError for a wrong image or an output that is not finite."""
        img = check_image(rgb)
        w, h = self.input_size
        x = _resize(img, w, h).astype(np.float32) * np.float32(1.0 / 255.0)
        x = (x - self.mean) / self.std
        tensor = np.ascontiguousarray(x.transpose(2, 0, 1)[None], dtype=np.float32)
        out = self.session.run([self.output_name], {self.input_name: tensor})[0]
        if out.ndim == 4 and out.shape[:2] == (1, 1):
            out = out[0, 0]
        elif out.ndim == 3 and out.shape[0] == 1:
            out = out[0]
        else:
            raise ValueError(f"{self.path!r}: output has shape {list(out.shape)}, expected [1, H, W] or [1, 1, H, W]")
        if not np.all(np.isfinite(out)):
            raise ValueError(f"{self.path!r}: the network's disparity has {int(np.sum(~np.isfinite(out)))} non-finite "
                             "values")
        return out.astype(np.float32, copy=False)

    def relative_disparity(self, frame: CameraFrame) -> np.ndarray:
        """RelativeDisparity interface: (H, W) float32 at the frame's size, larger = nearer, no holes."""
        if frame.rgb is None:
            raise ValueError("OnnxRelativeDisparity needs frame.rgb, an (H, W, 3) uint8 image; this frame has none "
                             "(the simulator's fast mode renders no RGB: fly rendered, or the simulated backend)")
        out = self.infer(frame.rgb)
        H, W = frame.rgb.shape[:2]
        return np.ascontiguousarray(_resize(out, W, H), dtype=np.float32)
