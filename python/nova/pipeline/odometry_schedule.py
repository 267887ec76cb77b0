"""Which frames the depth odometry pairs, and the pair's result into the world-velocity filter.

A pair spans ``odometry_window_s``: frames inside the window are skipped, and the pair's second frame becomes the
next pair's first. A pair also ends early once the drone has moved ``odometry_max_displacement_m`` (after
``odometry_min_window_s``), before frame 0's points leave frame 1's view. The odometry keeps the pair's first frame
itself (``estimate_next``); a frame with no usable pair only becomes the next pair's first (``set_last``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Optional, Protocol, Tuple

import numpy as np

from nova.config import PipelineConfig
from nova.estimation.world_velocity import WorldVelocityFilter
from nova.pipeline.messages import Box, grown_box

__all__ = ["DepthOdometry", "OdometrySchedule", "OdometryStep"]


class DepthOdometry(Protocol):
    """:class:`nova.pipeline.native.NativeOdometry`'s interface."""

    def estimate_next(self, depth1: np.ndarray, q_TB0: np.ndarray, q_TB1: np.ndarray, guess: np.ndarray,
                      exclude0: Optional[Box], exclude1: Optional[Box]) -> Any: ...

    def set_last(self, depth: np.ndarray) -> None: ...


@dataclass(frozen=True)
class OdometryStep:
    """One frame's outcome."""

    status: str = ""
    """"" (inside the window, or no pair), the odometry's status, and the filter's outcome, e.g. "ok/applied"."""
    applied: bool = False
    """The world-velocity filter took the pair."""


class OdometrySchedule:
    """Frame pairs for ``odometry`` (None: none, the world velocity is IMU-only)."""

    HORIZONTAL_MIN_INFORMATION = 1.0
    """A pair places the velocity horizontally when its information there reaches 1/(1 m/s)²."""

    def __init__(self, settings: PipelineConfig, odometry: Optional[DepthOdometry]) -> None:
        self.settings = settings
        self.odometry = odometry
        self._prev_t: Optional[float] = None
        self._prev_shape: Optional[Tuple[int, ...]] = None
        self._prev_exclude: Optional[Box] = None
        self.t_applied: Optional[float] = None
        """The last frame time whose pair the world-velocity filter took (s)."""
        self.t_applied_horizontal: Optional[float] = None
        """The last frame time whose pair placed the drone's velocity horizontally, in at least one direction to
        1 m/s or better (s): what the trail goal needs (a ground plane seen from above observes only the
        vertical)."""

    def step(self, depth_m: np.ndarray, t: float, q_TB1: np.ndarray, target_box: Optional[Box],
             world_velocity: WorldVelocityFilter) -> OdometryStep:
        """The frame at t (its stereo depth, attitude, the target's box to leave out) → the pair's update of
        world_velocity."""
        if self.odometry is None:
            return OdometryStep()
        depth = np.asarray(depth_m)
        t1 = float(t)
        t0 = self._prev_t
        same_shape = self._prev_shape == depth.shape
        if t0 is not None and same_shape and 0.0 <= t1 - t0 < self.settings.odometry_window_s - 1e-6 \
                and not self._moved_enough(t1 - t0, world_velocity.v):
            return OdometryStep()  # inside the window: the pair's first frame (the odometry's last one) stays
        exclude = self._grown(target_box) if target_box is not None else None
        out = OdometryStep()
        q0 = world_velocity.relative_attitude(q_TB1, t0, t1) if t0 is not None else None
        if t0 is not None and q0 is not None and 0.0 < t1 - t0 <= world_velocity.settings.max_pair_dt_s \
                and same_shape:
            guess = world_velocity.displacement_guess(t0, t1)
            res = self.odometry.estimate_next(depth, q0, q_TB1, guess, self._prev_exclude, exclude)
            status = str(res.status)
            if res.usable:
                status += "/" + world_velocity.update_odometry(t0, t1, res.delta_p_T, res.information_T)
            out = OdometryStep(status, status.endswith("/applied"))
            if out.applied:
                self.t_applied = t1
                if world_velocity.last_horizontal_information >= self.HORIZONTAL_MIN_INFORMATION:
                    self.t_applied_horizontal = t1
        else:
            self.odometry.set_last(depth)
        self._prev_t, self._prev_shape, self._prev_exclude = t1, depth.shape, exclude
        return out

    def _moved_enough(self, dt: float, v_W: np.ndarray) -> bool:
        """The pair's expected motion ‖v_W‖ dt reached odometry_max_displacement_m (after odometry_min_window_s)."""
        d = self.settings.odometry_max_displacement_m
        if d is None or dt < self.settings.odometry_min_window_s - 1e-6:
            return False
        return math.sqrt(float(v_W[0]) ** 2 + float(v_W[1]) ** 2 + float(v_W[2]) ** 2) * dt >= d

    def _grown(self, box: Box) -> Box:
        """The target's box grown by odometry_exclude_margin per side (the target moves: not odometry)."""
        return grown_box(box, self.settings.odometry_exclude_margin)
