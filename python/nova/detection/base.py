"""The detector interface shared by the simulated detector and the future neural one."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import List, Protocol, Tuple, runtime_checkable

from nova.sensors import CameraFrame

__all__ = ["Detection", "Detector", "validate_crop"]


@dataclass(frozen=True)
class Detection:
    """One detected object."""

    box: Tuple[float, float, float, float]
    """(cx, cy, w, h) in FULL-IMAGE pixels."""
    confidence: float
    """In [0, 1]."""
    label: str
    """Class name: "person", "stop sign", …"""


@runtime_checkable
class Detector(Protocol):
    """Runs on the adaptive zoom crop only, resized to `input_size`, and returns boxes in full-image pixels."""

    input_size: Tuple[int, int]
    """Detector input (w, h) px, default (320, 256)."""

    def detect(self, frame: CameraFrame, crop: Tuple[int, int, int, int]) -> List[Detection]:
        """Detections inside crop = (x0, y0, w, h) image pixels."""
        ...


def validate_crop(crop, width: int, height: int) -> Tuple[int, int, int, int]:
    """The crop (x0, y0, w, h) as ints, clipped to the image; ValueError if malformed or outside the image."""
    try:
        vals = tuple(crop)
    except TypeError:
        raise TypeError(f"crop must be a tuple (x0, y0, w, h), got {type(crop).__name__}") from None
    if len(vals) != 4:
        raise ValueError(f"crop must have 4 values (x0, y0, w, h), got {len(vals)}")
    try:
        x0, y0, w, h = (float(v) for v in vals)
    except (TypeError, ValueError):
        raise TypeError(f"crop values must be numbers, got {vals!r}") from None
    if not all(math.isfinite(v) for v in (x0, y0, w, h)):
        raise ValueError(f"crop values must be finite, got {vals!r}")
    if w < 1 or h < 1:
        raise ValueError(f"crop (x0={x0:g}, y0={y0:g}, w={w:g}, h={h:g}) needs w ≥ 1 and h ≥ 1 px")
    xa, ya = max(int(math.floor(x0)), 0), max(int(math.floor(y0)), 0)
    xb, yb = min(int(math.ceil(x0 + w)), width), min(int(math.ceil(y0 + h)), height)
    if xb <= xa or yb <= ya:
        raise ValueError(f"crop (x0={x0:g}, y0={y0:g}, w={w:g}, h={h:g}) lies outside the {width}×{height} image")
    return xa, ya, xb - xa, yb - ya
