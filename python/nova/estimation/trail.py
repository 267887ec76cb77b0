"""The target's past path in T, dead-reckoned from the drone's velocity over the ground.

T's origin is the target, so the target's own path is not in the UKF's state. It is recovered from two estimates
the pipeline already has: the drone's position relative to the target, ``p_T``, and the drone's velocity over
the ground, ``v_W`` (T shares W's axes). Integrating ``v_W`` gives the drone's position ``X`` in a frame fixed to
the ground (with an unknown, slowly drifting origin); the target was then at ``c = X − p_T``. A point of the
trail seen at time ``t_i`` lies, in the current T, at ``c_i − c_now``.

The trail is what the target drove through: free of obstacles for the target's width. With
``control.reference.goal = "trail"`` (the default) the pipeline places the NMPC's goal where the trail crosses the
``d_safe`` circle around the target (:meth:`TargetTrail.bearing`) rather than on the line of sight, so a drone following a target around a corner flies around the corner instead of
cutting it toward whatever stands on the inside of the turn (docs/control.md, "Goal on the target's trail").
The error of a trail point grows with its age as the integral of the ``v_W`` error (≈ 0.1–1 m/s RMSE here): at
``d_safe`` behind a target at 6 m/s the point used is about 1 s old.
"""

from __future__ import annotations

import math
from collections import deque
from typing import Deque, Optional, Tuple

import numpy as np

__all__ = ["TargetTrail"]


def _finite_vector(name: str, value, n: int) -> np.ndarray:
    a = np.asarray(value, dtype=float).reshape(-1)
    if a.shape != (n,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be {n} finite numbers, got {value!r}")
    return a


class TargetTrail:
    """Breadcrumbs of the target's path, kept in a ground-fixed frame and read in the current T.

    ``spacing_m``: a new point is kept once the target has moved this far from the last one; ``max_age_s``: points
    older than this are dropped (their dead-reckoning error grows with age); ``max_points`` bounds the memory.
    """

    def __init__(self, spacing_m: float = 0.25, max_age_s: float = 8.0, max_points: int = 400) -> None:
        if not (math.isfinite(spacing_m) and spacing_m > 0):
            raise ValueError(f"spacing_m must be finite and > 0, got {spacing_m!r}")
        if not (math.isfinite(max_age_s) and max_age_s > 0):
            raise ValueError(f"max_age_s must be finite and > 0, got {max_age_s!r}")
        if int(max_points) < 2:
            raise ValueError(f"max_points must be >= 2, got {max_points!r}")
        self.spacing_m = float(spacing_m)
        self.max_age_s = float(max_age_s)
        self._points: Deque[Tuple[float, np.ndarray]] = deque(maxlen=int(max_points))
        self._X = np.zeros(3)  # the drone in the ground-fixed frame (m)
        self._t: Optional[float] = None
        self._c_now: Optional[np.ndarray] = None  # the target, same frame

    def reset(self) -> None:
        """Forget the trail (the target was lost: without measurements ``p_T`` is a prediction)."""
        self._points.clear()
        self._c_now = None

    def __len__(self) -> int:
        return len(self._points)

    def update(self, t: float, p_T, v_W, locked: bool = True) -> None:
        """Advance to time ``t`` (s) with the drone's velocity over the ground ``v_W`` (m/s, T axes) and, when
        ``locked`` (a recent measurement of the target), add the target's position seen from ``p_T`` (m)."""
        t = float(t)
        if not math.isfinite(t):
            raise ValueError(f"t must be finite, got {t!r}")
        p = _finite_vector("p_T", p_T, 3)
        v = _finite_vector("v_W", v_W, 3)
        if self._t is not None:
            if t < self._t:
                raise ValueError(f"t must not go back in time ({t} < {self._t})")
            self._X = self._X + v * (t - self._t)
        self._t = t
        while self._points and t - self._points[0][0] > self.max_age_s:
            self._points.popleft()
        if not locked:
            return
        c = self._X - p
        self._c_now = c
        if not self._points or float(np.linalg.norm((c - self._points[-1][1])[:2])) >= self.spacing_m:
            self._points.append((t, c))

    def points_T(self) -> np.ndarray:
        """The trail in the current T, oldest first ((n, 3), m); empty without a current target position."""
        if self._c_now is None or not self._points:
            return np.zeros((0, 3))
        return np.array([c for _, c in self._points]) - self._c_now

    def bearing(self, radius_m: float) -> Optional[np.ndarray]:
        """Unit horizontal direction (T) from the target to where its trail, walked back from the newest point,
        first leaves the circle of ``radius_m`` (the crossing interpolated between two points); None while the
        whole trail lies inside the circle."""
        c = self.crossing(radius_m)
        return None if c is None else c[0]

    def crossing(self, radius_m: float) -> Optional[Tuple[np.ndarray, float]]:
        """:meth:`bearing` and the time (s) the target passed the crossing, interpolated like the point: the
        crossing's dead-reckoning error is the integral of the ``v_W`` error since then. None as for bearing."""
        if not (math.isfinite(radius_m) and radius_m > 0):
            raise ValueError(f"radius_m must be finite and > 0, got {radius_m!r}")
        pts = self.points_T()
        if len(pts) == 0:
            return None
        r = np.hypot(pts[:, 0], pts[:, 1])
        out = np.nonzero(r >= radius_m)[0]
        if len(out) == 0:
            return None
        j = int(out[-1])  # the newest point outside (walking back from the newest)
        p = pts[j, :2]
        t_cross = self._points[j][0]
        if j + 1 < len(pts):
            a, b = pts[j + 1, :2], p  # a inside, b outside: |a + s (b − a)| = R
            d = b - a
            A, B, C = float(d @ d), 2.0 * float(a @ d), float(a @ a) - radius_m ** 2
            if A > 1e-12:
                s = min(max((-B + math.sqrt(max(0.0, B * B - 4 * A * C))) / (2 * A), 0.0), 1.0)
                p = a + s * d
                t_a = self._points[j + 1][0]
                t_cross = t_a + s * (t_cross - t_a)
        n = float(np.hypot(p[0], p[1]))
        return (p / n, float(t_cross)) if n > 1e-9 else None
