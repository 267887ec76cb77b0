"""The goal's bearing with ``control.reference.goal = "trail"``: where the target's trail leaves the d_safe
circle, so a drone following the target around a corner flies around it (docs/control.md, "Goal on the target's
trail"). The seed's goal (``"line_of_sight"``) has no bearing: the NMPC's goal lies on the line of sight."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

import numpy as np

from nova.config.control import ReferenceConfig
from nova.estimation.trail import TargetTrail

__all__ = ["GoalBearing", "TrailGoal"]


@dataclass(frozen=True)
class GoalBearing:
    bearing_T: Optional[np.ndarray]
    """Unit horizontal bearing of the goal from the target (T); None: the line of sight."""
    angle_rad: float
    """Its angle from the line of sight (rad, rate-limited)."""


class TrailGoal:
    """The target's trail (:class:`nova.estimation.TargetTrail`) and the goal's bearing on it."""

    def __init__(self, reference: ReferenceConfig, d_safe_m: float, use_world_velocity: bool = True) -> None:
        self.rc = reference
        self.d_safe_m = d_safe_m
        self.enabled = reference.goal == "trail" and use_world_velocity
        self.trail = TargetTrail(reference.trail_spacing_m, reference.trail_max_age_s)
        self.angle_rad = 0.0
        self.velocity_std_mps = math.nan
        """The v_W std the last :meth:`bearing` gated on (m/s; trail_std_direction)."""
        self._t: Optional[float] = None

    def observe(self, t: float, p_T: np.ndarray, v_W: np.ndarray, recent: bool) -> None:
        """Every control tick (also while holding): the trail integrates v_W (m/s); it takes a point only with a
        recent measurement."""
        if self.rc.goal == "trail":
            self.trail.update(t, p_T, v_W, locked=recent)

    def bearing(self, t: float, p_T: np.ndarray, t_odometry_applied: Optional[float],
                v_W_horizontal_std: float, t_horizontal_applied: Optional[float] = math.inf,
                v_W_cov_xy: Optional[np.ndarray] = None) -> GoalBearing:
        """The line of sight turned by an angle that follows, at most ``trail_turn_rate_deg_s``, the angle to where
        the trail leaves the d_safe circle (clamped to ``trail_max_angle_deg``), or 0 while the trail is shorter
        than d_safe, the depth odometry has not corrected v_W (last at t_odometry_applied) for
        ``trail_max_odometry_age_s``, or (when ``trail_max_horizontal_age_s`` is set) has not placed it horizontally (last at
        t_horizontal_applied, None: never) for that long, or the world-velocity filter's horizontal
        std exceeds ``trail_max_velocity_std_mps`` (the trail is then dead reckoning on the IMU alone). With
        ``trail_angle_sigmas`` k > 0 the trail's angle counts only beyond atan(k σ_v a / d_safe), a the crossing's
        age (0 within it): a trail the drone cannot tell from the line of sight is not followed. With
        ``trail_std_direction`` "across" and ``v_W_cov_xy`` (the filter's 2 × 2 horizontal covariance) both gates
        read the std across the trail's bearing instead of ``v_W_horizontal_std``."""
        rc = self.rc
        if not self.enabled or math.hypot(p_T[0], p_T[1]) < 1e-6:
            return GoalBearing(None, self.angle_rad)
        los = math.atan2(p_T[1], p_T[0])
        want = 0.0
        crossing = self.trail.crossing(self.d_safe_m)
        std = v_W_horizontal_std
        if rc.trail_std_direction == "across" and v_W_cov_xy is not None and crossing is not None:
            n = np.array([-crossing[0][1], crossing[0][0]])  # across the trail's bearing
            std = math.sqrt(max(0.0, float(n @ np.asarray(v_W_cov_xy, dtype=float) @ n)))
        self.velocity_std_mps = std
        fresh = t_odometry_applied is not None and t - t_odometry_applied <= rc.trail_max_odometry_age_s \
            and std <= rc.trail_max_velocity_std_mps \
            and (rc.trail_max_horizontal_age_s is None
                 or (t_horizontal_applied is not None and t - t_horizontal_applied <= rc.trail_max_horizontal_age_s))
        if crossing is not None and fresh:
            b, t_cross = crossing
            lim = math.radians(rc.trail_max_angle_deg)
            want = math.remainder(math.atan2(b[1], b[0]) - los, 2 * math.pi)
            if rc.trail_angle_sigmas > 0:
                noise = math.atan2(rc.trail_angle_sigmas * std * max(0.0, t - t_cross),
                                   self.d_safe_m)
                want = want if abs(want) > noise else 0.0
            want = min(max(want, -lim), lim)
        dt = 0.0 if self._t is None else max(0.0, t - self._t)
        step = math.radians(rc.trail_turn_rate_deg_s) * dt
        self.angle_rad = min(max(want, self.angle_rad - step), self.angle_rad + step)
        self._t = t
        return GoalBearing(np.array([math.cos(los + self.angle_rad), math.sin(los + self.angle_rad)]),
                           self.angle_rad)
