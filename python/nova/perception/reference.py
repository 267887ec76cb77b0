"""Plain numpy reference implementations of the native perception kernels.

They follow the same definitions as the C++ core (cpp/include/nova/perception/*.hpp) with straightforward array
code, and serve two purposes: equivalence tests (tests/python/test_perception_*.py) and the baseline of
`nova bench kernels`. They are not meant for the flight loop.

Conventions shared with the native code: depth maps are (H, W) metres, invalid = 0, negative, NaN, ±inf or
outside [min, max]; comparisons happen in float64; boxes are (cx, cy, w, h) px.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional, Tuple

import numpy as np

from nova.rotations import rotation_matrix

__all__ = [
    "CollisionResult",
    "DepthCompletionReference",
    "DepthResult",
    "FitResult",
    "box_pixels",
    "center_pixel_depth",
    "collision_points",
    "histogram_depth",
    "mean_depth",
    "quat_to_matrix",
    "speckle_labels",
    "valid_depth",
]

INVALID, KEPT, SPECKLE = 1, 2, 3


def valid_depth(depth: np.ndarray, min_depth_m: float, max_depth_m: float) -> np.ndarray:
    """Usable depths: finite, > 0 and inside [min, max] (compared in float64, like the core)."""
    d = np.asarray(depth, dtype=np.float64)
    with np.errstate(invalid="ignore"):
        return (d > 0.0) & (d >= min_depth_m) & (d <= max_depth_m)


def box_pixels(box, width: int, height: int) -> Tuple[int, int, int, int]:
    """(x0, y0, x1, y1): columns floor(cx − w/2) … ceil(cx + w/2) − 1 (at least one), clipped to the image."""
    cx, cy, w, h = (float(v) for v in box)

    def span(c: float, s: float, n: int) -> Tuple[int, int]:
        lo = int(min(max(math.floor(c - 0.5 * s), -1), n + 1))
        hi = int(min(max(math.ceil(c + 0.5 * s), -1), n + 1))
        if hi <= lo:
            hi = lo + 1
        return max(lo, 0), min(hi, n)

    x0, x1 = span(cx, w, width)
    y0, y1 = span(cy, h, height)
    return x0, y0, x1, y1


@dataclass(frozen=True)
class DepthResult:
    status: str
    depth_m: Optional[float]
    count: int
    n_valid: int
    fraction: float

    @property
    def valid(self) -> bool:
        return self.status == "ok"


def _box_values(depth, box, min_depth_m, max_depth_m):
    H, W = depth.shape
    x0, y0, x1, y1 = box_pixels(box, W, H)
    if x1 <= x0 or y1 <= y0:
        return None
    sub = np.asarray(depth[y0:y1, x0:x1], dtype=np.float64)
    return sub[valid_depth(sub, min_depth_m, max_depth_m)]


def histogram_depth(depth, box, bin_m=0.15, min_depth_m=0.3, max_depth_m=20.0, estimate="bin_mean") -> DepthResult:
    """Modal bin of the valid depths in the box; bins [min + k·bin, min + (k + 1)·bin), ties to the nearer bin."""
    v = _box_values(depth, box, min_depth_m, max_depth_m)
    if v is None:
        return DepthResult("box_outside", None, 0, 0, 0.0)
    if v.size == 0:
        return DepthResult("no_valid_pixel", None, 0, 0, 0.0)
    nbins = max(1, int(math.ceil((max_depth_m - min_depth_m) / bin_m)))
    k = np.minimum(((v - min_depth_m) * (1.0 / bin_m)).astype(np.int64), nbins - 1)
    counts = np.bincount(k, minlength=nbins)
    mode = int(np.argmax(counts))
    count = int(counts[mode])
    if estimate == "bin_mean":
        d = float(v[k == mode].mean())
    else:
        d = min_depth_m + (mode + 0.5) * bin_m
    return DepthResult("ok", d, count, int(v.size), count / v.size)


def center_pixel_depth(depth, box, min_depth_m=0.3, max_depth_m=20.0) -> DepthResult:
    H, W = depth.shape
    x, y = math.floor(box[0]), math.floor(box[1])
    if x < 0 or y < 0 or x >= W or y >= H:
        return DepthResult("box_outside", None, 0, 0, 0.0)
    d = float(depth[y, x])
    if not valid_depth(np.array(d), min_depth_m, max_depth_m):
        return DepthResult("no_valid_pixel", None, 0, 0, 0.0)
    return DepthResult("ok", d, 1, 1, 1.0)


def mean_depth(depth, box, min_depth_m=0.3, max_depth_m=20.0) -> DepthResult:
    v = _box_values(depth, box, min_depth_m, max_depth_m)
    if v is None:
        return DepthResult("box_outside", None, 0, 0, 0.0)
    if v.size == 0:
        return DepthResult("no_valid_pixel", None, 0, 0, 0.0)
    return DepthResult("ok", float(v.mean()), int(v.size), int(v.size), 1.0)


def speckle_labels(depth, max_px=40, max_diff_m=0.3, min_depth_m=0.3, max_depth_m=20.0) -> Tuple[np.ndarray, int]:
    """Labels (1 invalid, 2 kept, 3 speckle) from 4-connected components joined where |ΔD| ≤ max_diff_m.

    Components by vectorised hooking of root labels plus pointer jumping (no graph library needed).
    """
    d = np.asarray(depth, dtype=np.float64)
    valid = valid_depth(d, min_depth_m, max_depth_m)
    if max_px == 0:
        return np.where(valid, KEPT, INVALID).astype(np.uint8), 0
    H, W = d.shape
    n = H * W
    idx = np.arange(n, dtype=np.int64).reshape(H, W)
    with np.errstate(invalid="ignore"):
        eh = valid[:, :-1] & valid[:, 1:] & (np.abs(d[:, :-1] - d[:, 1:]) <= max_diff_m)
        ev = valid[:-1, :] & valid[1:, :] & (np.abs(d[:-1, :] - d[1:, :]) <= max_diff_m)
    u = np.concatenate([idx[:, :-1][eh], idx[:-1, :][ev]])
    v = np.concatenate([idx[:, 1:][eh], idx[1:, :][ev]])
    lab = np.arange(n, dtype=np.int64)
    while u.size:
        lu, lv = lab[u], lab[v]
        diff = lu != lv
        if not diff.any():
            break
        np.minimum.at(lab, np.maximum(lu[diff], lv[diff]), np.minimum(lu[diff], lv[diff]))
        while True:
            nxt = lab[lab]
            if np.array_equal(nxt, lab):
                break
            lab = nxt
        keep = diff  # edges already inside one component never matter again
        u, v = u[keep], v[keep]
    sizes = np.bincount(lab.ravel(), minlength=n)
    comp = sizes[lab].reshape(H, W)
    labels = np.where(valid, np.where(comp > max_px, KEPT, SPECKLE), INVALID).astype(np.uint8)
    return labels, int(np.count_nonzero(labels == SPECKLE))


@dataclass(frozen=True)
class FitResult:
    status: str
    source: str
    coefficients: Optional[Tuple[float, float, float]]
    frame_fit: Optional[Tuple[float, float, float]]
    residual: Optional[float]
    n_valid: int
    n_speckle: int
    n_completed: int


def _relative_spread(r: np.ndarray) -> float:
    """(max − min) / max(|min|, |max|) of Δ_rel (float32 values in float64: exact); 0 for an all-zero range."""
    lo, hi = float(r.min()), float(r.max())
    mag = max(abs(lo), abs(hi))
    return (hi - lo) / mag if mag > 0.0 else 0.0


def _scaled_ok(A: np.ndarray, rcond: float) -> bool:
    diag = np.diag(A)
    if not np.all(diag > 0.0) or not np.all(np.isfinite(A)):
        return False
    Dm = 1.0 / np.sqrt(diag)
    lam = np.linalg.eigvalsh(A * Dm[:, None] * Dm[None, :])
    return bool(lam[0] > rcond * lam[-1])


def _weighted_fit(X: np.ndarray, y: np.ndarray, w: Optional[np.ndarray], rcond: float) -> Optional[np.ndarray]:
    """Least squares on the explicit design matrix X (n × p) with weights w; None when (numerically) singular."""
    Xw = X if w is None else X * w[:, None]
    if not _scaled_ok(X.T @ Xw, rcond):
        return None
    sw = np.ones_like(y) if w is None else np.sqrt(w)
    sol, *_ = np.linalg.lstsq(X * sw[:, None], y * sw, rcond=None)
    return sol if np.all(np.isfinite(sol)) else None


class DepthCompletionReference:
    """Numpy twin of nova._core.perception.DepthCompletion (same statuses, fallbacks and smoothing)."""

    def __init__(self, fx, baseline_m, epsilon=1e-6, min_depth_m=0.3, max_depth_m=20.0, min_valid_px=200,
                 speckle_max_px=40, speckle_max_diff_m=0.3, robust="huber", huber_delta_px=1.0, robust_iterations=3,
                 robust_max_px=20000, smoothing_alpha=0.1, singular_rcond=1e-12, min_relative_spread=1e-4,
                 flat_tolerance=1e-2):
        self.fB = float(fx) * float(baseline_m)
        self.eps = epsilon
        self.lo, self.hi = min_depth_m, max_depth_m
        self.min_valid_px = min_valid_px
        self.speckle = (speckle_max_px, speckle_max_diff_m)
        self.robust, self.delta, self.iters = robust, huber_delta_px, robust_iterations
        self.robust_max_px = robust_max_px
        self.alpha = smoothing_alpha
        self.rcond = singular_rcond
        self.min_spread = min_relative_spread
        self.flat_tol = flat_tolerance
        self.theta: Optional[np.ndarray] = None

    def complete(self, stereo_depth, rel_disparity) -> Tuple[np.ndarray, FitResult]:
        stereo = np.asarray(stereo_depth, dtype=np.float32)
        rel = np.asarray(rel_disparity, dtype=np.float32)
        labels, n_speckle = speckle_labels(stereo, self.speckle[0], self.speckle[1], self.lo, self.hi)
        mask = (labels == KEPT) & np.isfinite(rel)
        r = rel[mask].astype(np.float64)
        y = (self.fB / (stereo[mask].astype(np.float64) + self.eps)).astype(np.float32).astype(np.float64)
        n = r.size
        status, source, frame_fit, new = "too_few_pixels", None, None, None
        if n >= self.min_valid_px and not _relative_spread(r) >= self.min_spread:
            status = "rank_deficient"
        elif n >= self.min_valid_px:
            s = r[0]
            u = r - s
            X = np.stack([u * u, u, np.ones_like(u)], axis=1)
            w = None
            p = _weighted_fit(X, y, w, self.rcond)
            Xf, yf = X, y
            if p is not None and self.robust == "huber" and self.iters > 0:
                stride = -(-n // self.robust_max_px)  # IRLS on the fit pixels among every stride-th image pixel
                sub = np.flatnonzero(mask.ravel()) % stride == 0
                Xf, yf, us = X[sub], y[sub], u[sub]
                for _ in range(self.iters):
                    res = np.abs(yf - ((p[0] * us + p[1]) * us + p[2]))
                    with np.errstate(divide="ignore"):
                        w = np.where(res <= self.delta, 1.0, self.delta / res)
                    p = _weighted_fit(Xf, yf, w, self.rcond)
                    if p is None:
                        break
            umin, umax = u.min(), u.max()
            max_drop = self.flat_tol * y.mean()

            def increasing(q):  # a, b of a·u² + b·u + c; the slope is linear in u, so its minimum is at an end
                return min(2 * q[0] * umin + q[1], 2 * q[0] * umax + q[1]) * (umax - umin) >= -max_drop

            if p is not None:
                frame_fit = self._unshift(p, s)
            if p is not None and increasing(p):
                status, source, new = "ok", "fit", self._unshift(p, s)
            else:  # a singular quadratic (two Δ_rel levels) or a decreasing one: the linear fit, same weights
                status = "non_monotonic" if p is not None else "singular"
                lin = _weighted_fit(Xf[:, 1:], yf, w, self.rcond)
                if lin is not None and increasing((0.0, lin[0])):
                    source, new = "linear_fallback", self._unshift(np.array([0.0, lin[0], lin[1]]), s)
        if new is not None:
            self.theta = new if self.theta is None else (1 - self.alpha) * self.theta + self.alpha * new
        elif source is None:
            source = "last_good" if self.theta is not None else "none"
        if self.theta is None:
            return np.zeros(stereo.shape, np.float32), FitResult(status, source, None, frame_fit, None, n,
                                                                 n_speckle, 0)
        a, b, c = self.theta
        residual = float(np.sqrt(np.mean((y - ((a * r + b) * r + c)) ** 2))) if n else 0.0
        rr = rel.astype(np.float64)
        with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
            disp = (a * rr + b) * rr + c
            ok = (disp > 0) & np.isfinite(disp)
            out = np.where(ok, np.clip(self.fB / (disp + self.eps), self.lo, self.hi), 0.0).astype(np.float32)
        return out, FitResult(status, source, (float(a), float(b), float(c)), frame_fit, residual, n, n_speckle,
                              int(np.count_nonzero(ok)))

    @staticmethod
    def _unshift(p, s) -> np.ndarray:
        a, b, c = p
        return np.array([a, b - 2 * a * s, (a * s - b) * s + c])


def quat_to_matrix(q) -> np.ndarray:
    """Rotation matrix of a [w, x, y, z] quaternion (normalised first)."""
    return rotation_matrix(np.asarray(q, dtype=np.float64) / np.linalg.norm(q))


@dataclass(frozen=True)
class CollisionResult:
    pixels: np.ndarray    # (n, 2) x, y
    depth_m: np.ndarray   # (n,)
    ttc_s: np.ndarray     # (n,)
    points_C: np.ndarray  # (n, 3)
    points_B: np.ndarray
    points_T: np.ndarray
    mode: str
    corridor: str


def collision_points(depth, v_C, fx, fy, cx, cy, q_BC, t_BC, q_TB, p_T, grid_cols=17, grid_rows=17, cell_px=0, k=10,
                     robot_qx_m=0.4, robot_qy_m=0.2, corridor="optical_axis", min_speed_mps=0.3, min_depth_m=0.3,
                     max_depth_m=20.0) -> CollisionResult:
    """TTC T = D / (v_C · R) per pixel, per-cell minimum, corridor filter, top-K, back-projection C → B → T."""
    d = np.asarray(depth, dtype=np.float64)
    H, W = d.shape
    v = np.asarray(v_C, dtype=np.float64)
    valid = valid_depth(d, min_depth_m, max_depth_m)
    by_depth = bool(np.linalg.norm(v) < min_speed_mps)
    ccx, ccy, used = cx, cy, "optical_axis"
    if corridor == "velocity" and not by_depth and v[2] > 0:
        with np.errstate(over="ignore"):
            ccx, ccy, used = cx + fx * v[0] / v[2], cy + fy * v[1] / v[2], "velocity"
    if by_depth:
        key = np.where(valid, d, np.inf)
    else:
        xn = (np.arange(W) - cx) / fx
        yn = (np.arange(H) - cy) / fy
        rays = np.stack(np.broadcast_arrays(xn[None, :], yn[:, None], np.ones((1, 1))), axis=-1)
        rays /= np.linalg.norm(rays, axis=-1, keepdims=True)
        closing = rays @ v
        threat = valid & (closing > 0)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            key = np.where(threat, d / np.where(threat, closing, 1.0), np.inf)
    if cell_px > 0:
        xe = np.minimum(np.arange(-(-W // cell_px) + 1) * cell_px, W)
        ye = np.minimum(np.arange(-(-H // cell_px) + 1) * cell_px, H)
    else:
        xe = np.arange(grid_cols + 1) * W // grid_cols
        ye = np.arange(grid_rows + 1) * H // grid_rows
    cand = []  # (key, cell index, x, y)
    for gr in range(len(ye) - 1):
        for gc in range(len(xe) - 1):
            block = key[ye[gr]:ye[gr + 1], xe[gc]:xe[gc + 1]]
            i = int(np.argmin(block))
            kv = block.flat[i]
            if not np.isfinite(kv):
                continue
            y = ye[gr] + i // block.shape[1]
            x = xe[gc] + i % block.shape[1]
            D = d[y, x]
            if abs(x - ccx) <= 0.5 * robot_qx_m * fx / D and abs(y - ccy) <= 0.5 * robot_qy_m * fy / D:
                cand.append((kv, gr * (len(xe) - 1) + gc, x, y))
    cand.sort(key=lambda c: (c[0], c[1]))
    cand = cand[:k]
    px = np.array([[c[2], c[3]] for c in cand], dtype=np.int64).reshape(-1, 2)
    z = d[px[:, 1], px[:, 0]] if len(cand) else np.zeros(0)
    pC = np.stack([(px[:, 0] - cx) * z / fx, (px[:, 1] - cy) * z / fy, z], axis=1).reshape(-1, 3)
    pB = pC @ quat_to_matrix(q_BC).T + np.asarray(t_BC, dtype=np.float64)
    pT = np.asarray(p_T, dtype=np.float64) + pB @ quat_to_matrix(q_TB).T
    ttc = np.full(len(cand), np.inf) if by_depth else np.array([c[0] for c in cand], dtype=np.float64)
    return CollisionResult(px, z, ttc, pC, pB, pT, "depth" if by_depth else "ttc", used)
