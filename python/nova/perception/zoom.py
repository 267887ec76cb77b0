"""Adaptive zoom window (seed: "Target Detection", zoom module).

The detector sees a crop of the camera image, resized to its input size (320 × 256 by default). After a hit the
crop frames the new box enlarged by α, with the detector's aspect ratio; after each miss it grows by
`grow_factor` around the last box until it covers the whole frame.

Boxes are centre format `(cx, cy, w, h)` px, like every box in nova.perception; crops are top-left format
`(x0, y0, w, h)` integer px, ready for slicing `image[y0:y0 + h, x0:x0 + w]`.
"""

from __future__ import annotations

import math
from typing import Optional, Sequence, Tuple

Box = Tuple[float, float, float, float]
Crop = Tuple[int, int, int, int]

__all__ = ["AdaptiveZoom", "Box", "Crop", "crop_to_image", "image_to_crop", "input_scale"]


def _box(box: Sequence[float], name: str = "box") -> Box:
    try:
        cx, cy, w, h = (float(v) for v in box)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be 4 numbers (cx, cy, w, h), got {box!r}") from None
    if not all(math.isfinite(v) for v in (cx, cy, w, h)):
        raise ValueError(f"{name} (cx, cy, w, h) must be finite, got {box!r}")
    if w < 0 or h < 0:
        raise ValueError(f"{name} size must be >= 0 px, got w={w}, h={h}")
    return cx, cy, w, h


def _crop(crop: Sequence[int]) -> Crop:
    x0, y0, w, h = (int(v) for v in crop)
    if w <= 0 or h <= 0:
        raise ValueError(f"crop (x0, y0, w, h) must have a positive size, got {crop!r}")
    return x0, y0, w, h


def crop_to_image(box: Sequence[float], crop: Sequence[int]) -> Box:
    """A box in crop pixels → image pixels (a translation by the crop origin)."""
    cx, cy, w, h = _box(box)
    x0, y0, _, _ = _crop(crop)
    return cx + x0, cy + y0, w, h


def image_to_crop(box: Sequence[float], crop: Sequence[int]) -> Box:
    """A box in image pixels → crop pixels."""
    cx, cy, w, h = _box(box)
    x0, y0, _, _ = _crop(crop)
    return cx - x0, cy - y0, w, h


def input_scale(crop: Sequence[int], input_width: int = 320, input_height: int = 256) -> Tuple[float, float]:
    """(sx, sy): detector-input pixels per crop pixel when the crop is resized to the detector input."""
    _, _, w, h = _crop(crop)
    return input_width / w, input_height / h


class AdaptiveZoom:
    """The zoom state machine: `window()` gives the crop for the next detection, `update(box or None)` records
    the outcome of that detection (box in image pixels).

    * no box yet, or after enough misses: the full frame `(0, 0, W, H)` (resized non-uniformly when its aspect
      differs from the detector's; every other crop has the detector's aspect up to integer rounding);
    * after a hit: the box enlarged by `alpha` (the smaller side grown to the detector aspect, at least
      `min_crop_px` tall), centred on the box, shifted inside the image, shrunk (aspect kept) only when the image
      is too small;
    * after n consecutive misses: that crop's size × grow_factor**n around the last box, until it would reach
      the image size in either direction, then the full frame.
    """

    def __init__(self, image_width: int, image_height: int, input_width: int = 320, input_height: int = 256,
                 alpha: float = 2.0, grow_factor: float = 1.5, min_crop_px: int = 32):
        for name, v in (("image_width", image_width), ("image_height", image_height), ("input_width", input_width),
                        ("input_height", input_height), ("min_crop_px", min_crop_px)):
            if isinstance(v, bool) or not isinstance(v, int):
                raise TypeError(f"{name} must be an int, got {type(v).__name__}")
            if v <= 0:
                raise ValueError(f"{name} must be > 0, got {v}")
        if not (math.isfinite(alpha) and alpha > 1.0):
            raise ValueError(f"alpha must be > 1, got {alpha}")
        if not (math.isfinite(grow_factor) and grow_factor > 1.0):
            raise ValueError(f"grow_factor must be > 1, got {grow_factor}")
        self.image_width, self.image_height = image_width, image_height
        self.input_width, self.input_height = input_width, input_height
        self.alpha, self.grow_factor, self.min_crop_px = float(alpha), float(grow_factor), min_crop_px
        self.aspect = input_width / input_height
        self._box: Optional[Box] = None
        self._misses = 0

    @classmethod
    def from_config(cls, perception, camera) -> "AdaptiveZoom":
        """From `cfg.perception` (detector input size, zoom α and growth) and `cfg.camera` (image size)."""
        return cls(camera.width, camera.height, perception.detector.input_width, perception.detector.input_height,
                   perception.zoom.alpha, perception.zoom.grow_factor)

    # ------------------------------------------------------------------ state
    @property
    def last_box(self) -> Optional[Box]:
        return self._box

    @property
    def misses(self) -> int:
        """Consecutive misses since the last hit."""
        return self._misses

    @property
    def full_frame(self) -> bool:
        return self.window() == (0, 0, self.image_width, self.image_height)

    def reset(self) -> None:
        self._box, self._misses = None, 0

    def update(self, box: Optional[Sequence[float]]) -> None:
        """Record one detection attempt: a box (cx, cy, w, h) in image pixels, or None for a miss."""
        if box is None:
            if self._box is not None:
                self._misses += 1
            return
        self._box = _box(box)
        self._misses = 0

    # ------------------------------------------------------------------ crop
    def window(self) -> Crop:
        """The crop (x0, y0, w, h) to run the detector on now."""
        W, H = self.image_width, self.image_height
        if self._box is None:
            return 0, 0, W, H
        cx, cy, bw, bh = self._box
        w, h = self.alpha * bw, self.alpha * bh
        h = max(h, w / self.aspect, float(self.min_crop_px))
        w = h * self.aspect
        g = self.grow_factor ** self._misses
        w, h = w * g, h * g
        if self._misses > 0 and (w >= W or h >= H):
            return 0, 0, W, H
        shrink = min(1.0, W / w, H / h)
        w, h = w * shrink, h * shrink
        wi = min(W, max(1, int(round(w))))
        hi = min(H, max(1, int(round(h))))
        x0 = int(round(cx - 0.5 * wi))
        y0 = int(round(cy - 0.5 * hi))
        x0 = min(max(x0, 0), W - wi)
        y0 = min(max(y0, 0), H - hi)
        return x0, y0, wi, hi

    # ------------------------------------------------------------------ maps
    def input_scale(self, crop: Sequence[int]) -> Tuple[float, float]:
        """(sx, sy): detector-input pixels per crop pixel."""
        return input_scale(crop, self.input_width, self.input_height)

    def input_to_image(self, box: Sequence[float], crop: Sequence[int]) -> Box:
        """A detection (cx, cy, w, h) in detector-input pixels → image pixels."""
        cx, cy, w, h = _box(box)
        sx, sy = self.input_scale(crop)
        return crop_to_image((cx / sx, cy / sy, w / sx, h / sy), crop)

    def image_to_input(self, box: Sequence[float], crop: Sequence[int]) -> Box:
        """A box in image pixels → detector-input pixels of this crop."""
        cx, cy, w, h = image_to_crop(box, crop)
        sx, sy = self.input_scale(crop)
        return cx * sx, cy * sy, w * sx, h * sy
