"""SIMULATED detector: reads the simulator's segmentation inside the zoom crop only (no network)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Dict, List, Optional, Tuple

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

    ``failures`` (a :class:`nova.sim.sensing.DetectorFailureConfig`, the simulator's sensing profile) adds what a
    small network gets wrong (:meth:`_detect_with_failures`): misses in episodes correlated in time, more misses
    for objects few *source* pixels tall, false boxes on unlabelled pixels, duplicate and split boxes, overlapping
    confidences and box errors correlated frame to frame. None: the model above alone, draw for draw.
    """

    def __init__(self, input_size: Tuple[int, int] = (320, 256), seed: int = 0,
                 settings: SimulatedDetectorSettings = SimulatedDetectorSettings(), failures=None) -> None:
        if len(input_size) != 2 or min(int(v) for v in input_size) < 8:
            raise ValueError(f"input_size must be (w, h) with both ≥ 8 px, got {input_size!r}")
        self.input_size = (int(input_size[0]), int(input_size[1]))
        self.settings = settings
        self._rng = np.random.default_rng([int(seed), 404])
        self.failures = failures
        self._episodes: Dict[int, object] = {}  # label → EpisodeChain
        self._box_errors: Dict[int, object] = {}  # label → GaussMarkov (4 normalised components)
        self._false_boxes: List[Tuple[float, float, float, float, float]] = []  # (cx, cy, w, h, conf) last frame
        self.stats = {"false_positives": 0, "duplicates": 0, "splits": 0, "episode_misses": 0}
        """Counts of the failure model's events (false boxes emitted, duplicate and split objects, objects missed
        inside an episode)."""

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
        if self.failures is not None:
            return self._detect_with_failures(frame, (x0, y0, cw, ch), view, rows, cols, counts, bounds)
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

    # -- the failure model (nova.sim.sensing.DetectorFailureConfig) -------------------------------------------------

    def _detect_with_failures(self, frame: CameraFrame, crop, view: np.ndarray, rows: np.ndarray, cols: np.ndarray,
                              counts: np.ndarray, bounds: np.ndarray) -> List[Detection]:
        from nova.sim.processes import EpisodeChain, GaussMarkov

        f, s, rng, truth = self.failures, self.settings, self._rng, frame.sim_truth
        x0, y0, cw, ch = crop
        iw, ih = self.input_size
        sx, sy = cw / iw, ch / ih
        t = float(frame.t)
        light = 0.6 + 0.4 * float(np.clip(truth.illumination, 0, 1))
        out: List[Detection] = []
        for lab in np.flatnonzero(counts[1:]) + 1:
            lab = int(lab)
            if int(counts[lab]) < s.min_pixels:
                continue
            u0, u1, v0, v1 = (int(b) for b in bounds[lab])
            h_in, w_in = float(v1 - v0), float(u1 - u0)
            h_src = h_in * sy  # the object's height in the camera's own pixels
            p_src = 1.0 / (1.0 + math.exp(-(f.source_h50_px - h_src) / f.source_h_width_px))
            p_in = self._size_miss(h_in, f.miss_floor, truth.illumination)
            p_detect = (1.0 - p_in) * (1.0 - p_src)
            chain = self._episodes.get(lab)
            if chain is None:
                chain = self._episodes[lab] = EpisodeChain(f.miss_episode_fraction, f.miss_episode_mean_s, rng)
            in_episode = chain.at(t)
            if in_episode:
                p_detect *= f.episode_detect_prob
            if rng.random() >= p_detect:
                self.stats["episode_misses"] += int(in_episode)
                continue
            err = self._box_errors.get(lab)
            if err is None:
                err = self._box_errors[lab] = GaussMarkov(4, 1.0, f.box_error_tau_s, rng)
            e = err.at(t)
            sd_w = f.box_error_frac * w_in + s.noise_px
            sd_h = f.box_error_frac * h_in + s.noise_px
            cx = x0 + (0.5 * (u0 + u1) + e[0] * sd_w) * sx
            cy = y0 + (0.5 * (v0 + v1) + e[1] * sd_h) * sy
            bw = max(w_in + e[2] * sd_w, 1.0) * sx
            bh = max(h_in + e[3] * sd_h, 1.0) * sy
            truncated = u0 == 0 or v0 == 0 or u1 == iw or v1 == ih
            size_conf = 1.0 / (1.0 + math.exp(-(h_in - s.h50_px) / s.h_width_px))
            conf = float(np.clip(rng.normal(*f.true_confidence), 0.01, 0.99)) * size_conf * light
            conf = float(np.clip(conf - (s.edge_penalty if truncated else 0.0), 0.01, 1.0))
            u = rng.random()
            if u < f.split_prob:  # the object as two part boxes (e.g. the rider and the vehicle)
                self.stats["splits"] += 1
                cut = float(rng.uniform(0.35, 0.65))
                top = cy - bh / 2
                for yc, hh in ((top + cut * bh / 2, cut * bh), (top + cut * bh + (1 - cut) * bh / 2, (1 - cut) * bh)):
                    out.append(Detection((cx, yc, bw, hh), conf * float(rng.uniform(0.6, 0.95)), s.label))
                continue
            out.append(Detection((cx, cy, bw, bh), conf, s.label))
            if u < f.split_prob + f.duplicate_prob:  # a second, offset box on the same object
                self.stats["duplicates"] += 1
                d = rng.normal(0.0, 0.15, 2)
                k = float(rng.uniform(0.7, 1.1))
                out.append(Detection((cx + d[0] * bw, cy + d[1] * bh, k * bw, k * bh),
                                     conf * float(rng.uniform(0.5, 0.9)), s.label))
        out += self._false_positives(truth, crop, view, rows, cols)
        return [out[j] for j in rng.permutation(len(out))]

    def _size_miss(self, h_in_px: float, floor: float, illumination: float) -> float:
        s = self.settings
        p = floor + (1.0 - floor) / (1.0 + math.exp(-(s.h50_px - h_in_px) / s.h_width_px))
        return float(min(p + s.dark_miss * (1.0 - float(np.clip(illumination, 0.0, 1.0))), 1.0))

    def _false_positives(self, truth, crop, view: np.ndarray, rows: np.ndarray, cols: np.ndarray) -> List[Detection]:
        """Last frame's false boxes that persist (moved a little), then new ones (Poisson), each centred on an
        unlabelled pixel of the crop: on a structure (finite true depth) with probability fp_on_structure."""
        f, s, rng = self.failures, self.settings, self._rng
        x0, y0, cw, ch = crop
        kept = []
        for cx, cy, bw, bh, conf in self._false_boxes:
            if rng.random() < f.fp_persist_prob:
                cx, cy = cx + rng.normal(0.0, 0.05) * bw, cy + rng.normal(0.0, 0.05) * bh
                if x0 <= cx < x0 + cw and y0 <= cy < y0 + ch:
                    kept.append((cx, cy, bw, bh, float(np.clip(conf + rng.normal(0.0, 0.05), 0.01, 0.99))))
        for _ in range(int(rng.poisson(f.false_positives_per_frame))):
            place = self._background_pixel(truth, view, rows, cols, rng.random() < f.fp_on_structure)
            if place is None:
                continue
            cx, cy = place
            bh = float(rng.uniform(*f.fp_height_frac)) * ch
            bw = bh * float(rng.uniform(0.5, 1.6))
            conf = float(np.clip(rng.normal(*f.false_confidence), 0.01, 0.99))
            kept.append((cx, cy, bw, bh, conf))
        self._false_boxes = kept
        self.stats["false_positives"] += len(kept)
        return [Detection((cx, cy, bw, bh), conf, s.label) for cx, cy, bw, bh, conf in kept]

    def _background_pixel(self, truth, view: np.ndarray, rows: np.ndarray, cols: np.ndarray,
                          on_structure: bool) -> Optional[Tuple[float, float]]:
        """A random unlabelled pixel of the crop (full-image px), on a structure if asked and one is found among 64
        draws; None when the crop is all labelled."""
        rng = self._rng
        ih, iw = view.shape
        fallback = None
        for _ in range(64):
            r, c = int(rng.integers(ih)), int(rng.integers(iw))
            if view[r, c] != 0:
                continue
            xy = (float(cols[c]) + 0.5, float(rows[r]) + 0.5)
            if not on_structure or math.isfinite(float(truth.depth_m[rows[r], cols[c]])):
                return xy
            fallback = fallback or xy
        return fallback
