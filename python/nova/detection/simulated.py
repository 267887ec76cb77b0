"""SIMULATED detector: reads the simulator's segmentation inside the zoom crop only (no network)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import List, Tuple

import numpy as np

from nova.detection.base import Detection, validate_crop
from nova.sensors import CameraFrame

__all__ = ["SimulatedDetector", "SimulatedDetectorSettings"]


def _label_boxes(view: np.ndarray):
    """(count (K,), bounds (K, 4) [x0, x1, y0, y1] half-open) per label 0 … K − 1 of an int32 label image."""
    try:
        from nova._core import sim as _native
    except ImportError:  # pragma: no cover - numpy fallback without the native module
        _native = None
    if _native is not None:
        return _native.label_boxes(np.ascontiguousarray(view, dtype=np.int32))
    counts = np.bincount(view.ravel()) if view.size else np.zeros(1, np.int64)
    bounds = np.zeros((counts.size, 4), np.int64)
    for lab in np.flatnonzero(counts):
        mask = view == lab
        ys = np.nonzero(mask.any(axis=1))[0]
        xs = np.nonzero(mask.any(axis=0))[0]
        bounds[lab] = (xs[0], xs[-1] + 1, ys[0], ys[-1] + 1)
    return counts, bounds


@dataclass(frozen=True)
class SimulatedDetectorSettings:
    """Error model at detector-input scale (px of the resized crop)."""

    h50_px: float = 10.0  # box height (input px) at which half the detections are missed
    h_width_px: float = 2.5  # softness of that transition (logistic scale, px)
    miss_floor: float = 0.01  # miss probability of a large, fully visible, well-lit object
    dark_miss: float = 0.25  # extra miss probability in full darkness (scaled by 1 − illumination)
    min_pixels: int = 6  # fewer visible input pixels than this: never detected
    noise_frac: float = 0.03  # box noise std as a fraction of its size …
    noise_px: float = 0.5  # … plus this (input px)
    edge_penalty: float = 0.3  # confidence lost by a box cut by the crop border
    label: str = "person"


class SimulatedDetector:
    """Simulated detector (clearly not a network): projected boxes of the target (seg 1) and decoys (seg ≥ 2).

    It sees only the crop, resampled to `input_size` by nearest neighbour exactly as an image would be resized,
    so an object that shrinks below a few input pixels disappears. Per object: miss with probability
    p = floor + (1 − floor)·σ((h50 − h_in)/width) + dark_miss·(1 − illumination); box = the visible mask's bounds
    plus Gaussian noise; confidence falls with size, darkness and truncation. Decoys get the same label as the
    target, so the pipeline has to reject them by geometry.
    """

    def __init__(self, input_size: Tuple[int, int] = (320, 256), seed: int = 0,
                 settings: SimulatedDetectorSettings = SimulatedDetectorSettings()) -> None:
        if len(input_size) != 2 or min(int(v) for v in input_size) < 8:
            raise ValueError(f"input_size must be (w, h) with both ≥ 8 px, got {input_size!r}")
        self.input_size = (int(input_size[0]), int(input_size[1]))
        self.settings = settings
        self._rng = np.random.default_rng([int(seed), 404])

    def miss_probability(self, h_in_px: float, illumination: float = 1.0) -> float:
        """Miss probability of an object `h_in_px` tall at detector-input scale."""
        s = self.settings
        p = s.miss_floor + (1.0 - s.miss_floor) / (1.0 + np.exp(-(s.h50_px - h_in_px) / s.h_width_px))
        return float(min(p + s.dark_miss * (1.0 - float(np.clip(illumination, 0.0, 1.0))), 1.0))

    def detect(self, frame: CameraFrame, crop: Tuple[int, int, int, int]) -> List[Detection]:
        truth = frame.sim_truth
        if truth is None:
            raise ValueError("SimulatedDetector needs frame.sim_truth (a simulator frame); onboard use a real detector")
        H, W = truth.seg.shape
        x0, y0, cw, ch = validate_crop(crop, W, H)
        iw, ih = self.input_size
        # The crop as the detector sees it: resized to the input by nearest-neighbour sampling.
        sx, sy = cw / iw, ch / ih
        cols = np.minimum((x0 + (np.arange(iw) + 0.5) * sx).astype(np.int64), x0 + cw - 1)
        rows = np.minimum((y0 + (np.arange(ih) + 0.5) * sy).astype(np.int64), y0 + ch - 1)
        view = np.take(np.take(truth.seg, rows, axis=0), cols, axis=1)  # = seg[rows[:, None], cols[None, :]]
        # Labels present, ascending, with their pixel counts and input-px bounds (one native pass over the view).
        counts, bounds = _label_boxes(view)
        out: List[Detection] = []
        s = self.settings
        for lab in np.flatnonzero(counts[1:]) + 1:
            n_px = int(counts[lab])
            if n_px < s.min_pixels:
                continue
            u0, u1, v0, v1 = (int(b) for b in bounds[lab])  # input px, half-open
            h_in, w_in = float(v1 - v0), float(u1 - u0)
            if self._rng.random() < self.miss_probability(h_in, truth.illumination):
                continue
            truncated = u0 == 0 or v0 == 0 or u1 == iw or v1 == ih
            sd_w = s.noise_frac * w_in + s.noise_px
            sd_h = s.noise_frac * h_in + s.noise_px
            n = self._rng.standard_normal(4)
            cx_in = 0.5 * (u0 + u1) + n[0] * sd_w
            cy_in = 0.5 * (v0 + v1) + n[1] * sd_h
            w_n = max(w_in + n[2] * sd_w, 1.0)
            h_n = max(h_in + n[3] * sd_h, 1.0)
            size_conf = 1.0 / (1.0 + np.exp(-(h_in - s.h50_px) / s.h_width_px))
            conf = 0.95 * size_conf * (0.6 + 0.4 * float(np.clip(truth.illumination, 0, 1)))
            conf -= s.edge_penalty if truncated else 0.0
            conf = float(np.clip(conf + 0.03 * self._rng.standard_normal(), 0.01, 1.0))
            box = (x0 + cx_in * sx, y0 + cy_in * sy, w_n * sx, h_n * sy)
            out.append(Detection(tuple(float(v) for v in box), conf, s.label))
        return out
