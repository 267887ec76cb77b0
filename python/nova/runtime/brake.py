"""The failsafe hold's brake: the drone's horizontal velocity over the ground brought to rest while the link's hold
flies (docs/runtime.md, "Failsafes").

The link's hold is an attitude setpoint at hover thrust. Held level it leaves the drone on its way: at 6 m/s in the
urban maze that is a wall within a second or two, and the flight controller's Land mode that follows has no
position estimate to brake on (NOVA flies without GPS or optical flow; PX4 then descends level). :class:`Brake`
tilts that setpoint against the velocity the pipeline last knew:

* while IMU samples arrive the pipeline's world-velocity filter keeps predicting v_W on them, and the runtime hands
  every tick's estimate to :meth:`Brake.observe` (closed loop on the filter);
* when they stop (a camera whose stream carries the IMU, as a D455's does), the last estimate is carried forward by
  the acceleration of the flight controller's own attitude at hover thrust, a_xy = g (z_B)_xy / (z_B)_z
  (:meth:`Brake.command` integrates it between calls), for at most ``dead_reckoning_s``; rotor drag, which the
  model does not have, is left out, so the drone stops slightly before the prediction does;
* the command is a = −k v̂, at most ``accel_max`` (m/s²), zero below ``stop_speed`` or when the estimate's std was
  above ``std_max`` (a velocity that is not known would drive the drone, not stop it).

Pure logic on the caller's clock; it allocates nothing per call beyond two small arrays.
"""

from __future__ import annotations

import math
from typing import Optional, Sequence

import numpy as np

from nova.rotations import rotation_matrix

__all__ = ["Brake", "descent_thrust_scale"]

GRAVITY_MPS2 = 9.81


def _finite_vector(v: Sequence[float], n: int, name: str) -> np.ndarray:
    try:
        a = np.asarray(v, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        a = np.zeros(0)
    if a.shape != (n,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be {n} finite numbers, got {v!r}")
    return a


class Brake:
    """See the module docstring. ``accel_max`` ≤ 0 turns the brake off (:meth:`command` returns zero)."""

    def __init__(self, accel_max: float, gain: float = 1.0, std_max: float = 1.0, stop_speed: float = 0.3,
                 dead_reckoning_s: float = 4.0) -> None:
        for name, value in (("accel_max", accel_max), ("gain", gain), ("std_max", std_max),
                            ("stop_speed", stop_speed), ("dead_reckoning_s", dead_reckoning_s)):
            if not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ValueError(f"{name} must be a finite number, got {value!r}")
        if gain <= 0 or std_max <= 0 or stop_speed < 0 or dead_reckoning_s < 0:
            raise ValueError(f"gain and std_max must be > 0, stop_speed and dead_reckoning_s ≥ 0; got gain {gain}, "
                             f"std_max {std_max}, stop_speed {stop_speed}, dead_reckoning_s {dead_reckoning_s}")
        self.accel_max = float(accel_max)
        self.gain = float(gain)
        self.std_max = float(std_max)
        self.stop_speed = float(stop_speed)
        self.dead_reckoning_s = float(dead_reckoning_s)
        self.reset()

    def reset(self) -> None:
        """No estimate: the brake holds level until the next :meth:`observe`."""
        self._v: Optional[np.ndarray] = None
        self._std = math.inf
        self._t_obs = -math.inf
        self._t = -math.inf

    @property
    def velocity(self) -> Optional[np.ndarray]:
        """v̂ (m/s, horizontal, the pipeline's T = W axes) as of the last call; None without an estimate."""
        return None if self._v is None else self._v.copy()

    def observe(self, t: float, v_xy: Sequence[float], std: float) -> None:
        """The pipeline's horizontal velocity over the ground at t (s; its filter predicted it on IMU samples up to
        now) and that estimate's horizontal std (m/s; inf: not known). A non-finite velocity is ignored."""
        try:
            v = np.asarray(v_xy, dtype=float).reshape(-1)[:2]
            s = float(std)
        except (TypeError, ValueError):
            return
        if v.shape != (2,) or not np.all(np.isfinite(v)):
            return
        self._v = v.copy()
        self._std = s if not math.isnan(s) else math.inf
        self._t_obs = self._t = float(t)

    def command(self, t: float, q_WB: Optional[Sequence[float]]) -> np.ndarray:
        """The horizontal acceleration (m/s², W axes) the hold should fly at t (s). ``q_WB`` is the flight
        controller's latest attitude [w, x, y, z] (the pipeline's q_TB; None: unknown), whose acceleration at hover
        thrust carries the estimate forward from the last call."""
        if self._v is None or self.accel_max <= 0:
            return np.zeros(2)
        t = float(t)
        if q_WB is not None and t > self._t:
            q = _finite_vector(q_WB, 4, "q_WB")
            z_B = rotation_matrix(q / np.linalg.norm(q))[:, 2]
            if z_B[2] > 0.2:  # beyond 78° of tilt the hover-thrust model says nothing useful
                self._v = self._v + (t - self._t) * GRAVITY_MPS2 * z_B[:2] / z_B[2]
        self._t = max(self._t, t)
        if not self._std <= self.std_max or t - self._t_obs > self.dead_reckoning_s:
            return np.zeros(2)
        speed = math.hypot(self._v[0], self._v[1])
        if speed < self.stop_speed:
            return np.zeros(2)
        a = -self.gain * self._v
        n = self.gain * speed
        if n > self.accel_max:
            a *= self.accel_max / n
        return a


def descent_thrust_scale(climb_mps: float, climb_age_s: float, descent_speed_mps: float, gain: float = 1.0,
                         band: float = 0.15, max_age_s: float = 1.0) -> float:
    """The hold's thrust scale for NOVA's own descent at ``descent_speed_mps`` (m/s, > 0 down; 0: hold the
    height) on PX4's climb rate (m/s, up; VFR_HUD, from its barometer and IMU) received ``climb_age_s`` ago: the
    vertical acceleration gain · (−descent_speed − climb) as a fraction of g, within ±band. 1 (the height held
    open loop, as the level hold) when the climb rate is unknown or older than ``max_age_s``: without it a thrust
    below hover is a fall that speeds up, not a descent."""
    c, age = float(climb_mps), float(climb_age_s)
    if descent_speed_mps <= 0 or not math.isfinite(c) or not age <= max_age_s:
        return 1.0
    a_z = gain * (-float(descent_speed_mps) - c)
    return 1.0 + max(-band, min(band, a_z / GRAVITY_MPS2))
