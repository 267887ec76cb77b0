"""Target paths: piecewise curvature, smoothed to a continuous curvature, and a curvature-limited speed profile."""

from __future__ import annotations

from dataclasses import dataclass
from typing import List, Sequence, Tuple

import numpy as np

__all__ = ["TargetState", "Trajectory", "curvature_path"]

STEP_M = 0.25  # arc-length resolution of every path


@dataclass(frozen=True)
class TargetState:
    """The target at one time, world frame W (ENU). Reference point: centre of its bounding volume."""

    p_W: np.ndarray  # (3,) m
    v_W: np.ndarray  # (3,) m/s
    a_W: np.ndarray  # (3,) m/s²
    yaw: float  # rad, heading of the vehicle (x forward)


def curvature_path(start_xy: Sequence[float], heading0: float, segments: Sequence[Tuple[float, float]],
                   smooth_m: float = 8.0) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Integrate piecewise-constant curvature segments [(length m, curvature 1/m), ...] into a planar path.

    The curvature is box-filtered over `smooth_m` (which keeps each turn's total angle) so it is continuous:
    turns become clothoid-like. Returns xy (N, 2), heading (N,), curvature (N,) sampled every STEP_M.
    """
    kappa: List[np.ndarray] = []
    for length, k in segments:
        n = max(int(round(length / STEP_M)), 1)
        kappa.append(np.full(n, float(k)))
    kap = np.concatenate(kappa)
    w = max(int(round(smooth_m / STEP_M)), 1)
    if w > 1:
        pad = np.concatenate([np.zeros(w), kap, np.zeros(w)])
        kap = np.convolve(pad, np.ones(w) / w, mode="same")[w:-w]
    heading = heading0 + np.concatenate([[0.0], np.cumsum(kap[:-1] * STEP_M)])
    xy = np.empty((kap.shape[0], 2))
    xy[0] = start_xy
    step = np.stack([np.cos(heading[:-1] + 0.5 * kap[:-1] * STEP_M), np.sin(heading[:-1] + 0.5 * kap[:-1] * STEP_M)],
                    axis=1) * STEP_M
    xy[1:] = xy[0] + np.cumsum(step, axis=0)
    return xy, heading, kap


class Trajectory:
    """The target moving along a planar path with a smooth, curvature-limited speed profile.

    v(s) = min(v_max, sqrt(a_lat / |κ(s)|)), then limited by forward (|a| ≤ a_long) and backward passes, starting
    and ending at rest, then smoothed by a moving average over `smooth_s` seconds of travel. The target waits
    `wait_s` at the start (the drone takes off) and stops at the end.
    """

    def __init__(self, xy: np.ndarray, heading: np.ndarray, kappa: np.ndarray, *, v_max: float, a_lat: float,
                 a_long: float, z_ref: float, wait_s: float = 4.0, v_profile=None) -> None:
        self.xy, self.heading, self.kappa = xy, heading, kappa
        self.z_ref = float(z_ref)
        self.wait_s = float(wait_s)
        n = xy.shape[0]
        self.s = np.arange(n) * STEP_M
        v = np.full(n, float(v_max))
        if v_profile is not None:
            v = np.minimum(v, v_profile(self.s))
        with np.errstate(divide="ignore"):
            v = np.minimum(v, np.sqrt(a_lat / np.maximum(np.abs(kappa), 1e-9)))
        v[0] = 0.0
        v[-1] = 0.0
        for i in range(1, n):  # forward: acceleration limit
            v[i] = min(v[i], np.sqrt(v[i - 1] ** 2 + 2 * a_long * STEP_M))
        for i in range(n - 2, -1, -1):  # backward: braking limit
            v[i] = min(v[i], np.sqrt(v[i + 1] ** 2 + 2 * a_long * STEP_M))
        # Smooth (keeps the limits up to the filter's small overshoot) and keep both ends at rest.
        w = 9
        vs = np.convolve(np.pad(v, w, mode="edge"), np.ones(2 * w + 1) / (2 * w + 1), mode="same")[w:-w]
        v = np.minimum(v, vs)
        v[0] = v[-1] = 0.0
        self.v = v
        vm = 0.5 * (v[1:] + v[:-1])
        dt = STEP_M / np.maximum(vm, 1e-3)
        self.t = self.wait_s + np.concatenate([[0.0], np.cumsum(dt)])
        a = np.zeros(n)
        a[1:-1] = (v[2:] ** 2 - v[:-2] ** 2) / (4 * STEP_M)  # dv/dt = v dv/ds
        self.a_long = a
        self.duration_s = float(self.t[-1])
        self.length_m = float(self.s[-1])

    @property
    def v_max_reached(self) -> float:
        return float(self.v.max())

    def state(self, t: float) -> TargetState:
        t = float(t)
        if not np.isfinite(t):
            raise ValueError(f"time must be finite, got {t}")
        s = float(np.interp(t, self.t, self.s))
        v = float(np.interp(t, self.t, self.v)) if self.wait_s <= t <= self.duration_s else 0.0
        a_l = float(np.interp(t, self.t, self.a_long)) if self.wait_s <= t <= self.duration_s else 0.0
        x = np.interp(s, self.s, self.xy[:, 0])
        y = np.interp(s, self.s, self.xy[:, 1])
        yaw = float(np.interp(s, self.s, self.heading))
        k = float(np.interp(s, self.s, self.kappa))
        tan = np.array([np.cos(yaw), np.sin(yaw), 0.0])
        nor = np.array([-np.sin(yaw), np.cos(yaw), 0.0])
        return TargetState(np.array([x, y, self.z_ref]), v * tan, a_l * tan + v * v * k * nor,
                           float(np.arctan2(np.sin(yaw), np.cos(yaw))))
