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
* the command is a = −k (|v̂| − s*) v̂/|v̂|, at most ``accel_max`` (m/s²): it brakes the speed down to
  s* = max(``stop_speed``, ``sigmas`` · σ), σ the estimate's std along v̂, and no further. Below s* the estimate
  does not say which way the drone moves, and braking on it would drive the drone, not stop it. (A gate on the
  filter's largest std instead, at 1 m/s, left the drone coasting at 6.4 m/s in one clean-clone CI run of the
  SITL test where that std was just above it: in a street the walls place v_W across and not along, so the largest
  std is the one along the street.)

Pure logic on the caller's clock; it allocates nothing per call beyond two small arrays.
"""

from __future__ import annotations

import math
from typing import Optional, Sequence

import numpy as np

from nova.rotations import rotation_matrix
from nova.runtime._checks import finite_vector
from nova.runtime.thrust import GRAVITY_MPS2

__all__ = ["Brake", "descent_thrust_scale"]


class Brake:
    """See the module docstring. ``accel_max`` ≤ 0 turns the brake off (:meth:`command` returns zero)."""

    def __init__(self, accel_max: float, gain: float = 1.0, sigmas: float = 2.0, stop_speed: float = 0.3,
                 dead_reckoning_s: float = 4.0) -> None:
        for name, value in (("accel_max", accel_max), ("gain", gain), ("sigmas", sigmas),
                            ("stop_speed", stop_speed), ("dead_reckoning_s", dead_reckoning_s)):
            if not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ValueError(f"{name} must be a finite number, got {value!r}")
        if gain <= 0 or sigmas < 0 or stop_speed < 0 or dead_reckoning_s < 0:
            raise ValueError(f"gain must be > 0, sigmas, stop_speed and dead_reckoning_s ≥ 0; got gain {gain}, "
                             f"sigmas {sigmas}, stop_speed {stop_speed}, dead_reckoning_s {dead_reckoning_s}")
        self.accel_max = float(accel_max)
        self.gain = float(gain)
        self.sigmas = float(sigmas)
        self.stop_speed = float(stop_speed)
        self.dead_reckoning_s = float(dead_reckoning_s)
        self.reset()

    def reset(self) -> None:
        """No estimate: the brake holds level until the next :meth:`observe`."""
        self._v: Optional[np.ndarray] = None
        self._P: Optional[np.ndarray] = None  # None: the covariance is not known
        self._t_obs = -math.inf
        self._t = -math.inf

    @property
    def velocity(self) -> Optional[np.ndarray]:
        """v̂ (m/s, horizontal, the pipeline's T = W axes) as of the last call; None without an estimate."""
        return None if self._v is None else self._v.copy()

    @property
    def std(self) -> float:
        """σ: the last estimate's std along v̂ (m/s; inf without an estimate or its covariance)."""
        if self._v is None or self._P is None:
            return math.inf
        n = math.hypot(self._v[0], self._v[1])
        d = self._v / n if n > 0 else np.array([1.0, 0.0])
        var = float(d @ self._P @ d)
        return math.sqrt(var) if var >= 0 else math.inf

    def observe(self, t: float, v_xy: Sequence[float], P_xy) -> None:
        """The pipeline's horizontal velocity over the ground at t (s; its filter predicted it on IMU samples up to
        now) and that estimate's covariance: its 2 × 2 horizontal block (m²/s²), or one std (m/s) for every
        direction; inf: not known. A non-finite velocity is ignored."""
        try:
            v = np.asarray(v_xy, dtype=float).reshape(-1)[:2]
            P = np.asarray(P_xy, dtype=float)
            P = np.eye(2) * float(P) ** 2 if P.ndim == 0 and math.isfinite(float(P)) else P.reshape(-1)
        except (TypeError, ValueError):
            return
        if v.shape != (2,) or not np.all(np.isfinite(v)):
            return
        self._v = v.copy()
        self._P = P.reshape(2, 2).copy() if P.size == 4 and np.all(np.isfinite(P)) else None
        self._t_obs = self._t = float(t)

    def command(self, t: float, q_WB: Optional[Sequence[float]]) -> np.ndarray:
        """The horizontal acceleration (m/s², W axes) the hold should fly at t (s). ``q_WB`` is the flight
        controller's latest attitude [w, x, y, z] (the pipeline's q_TB; None: unknown), whose acceleration at hover
        thrust carries the estimate forward from the last call."""
        if self._v is None or self.accel_max <= 0:
            return np.zeros(2)
        t = float(t)
        if q_WB is not None and t > self._t:
            q = finite_vector(q_WB, 4, "q_WB")
            z_B = rotation_matrix(q / np.linalg.norm(q))[:, 2]
            if z_B[2] > 0.2:  # beyond 78° of tilt the hover-thrust model says nothing useful
                self._v = self._v + (t - self._t) * GRAVITY_MPS2 * z_B[:2] / z_B[2]
        self._t = max(self._t, t)
        if t - self._t_obs > self.dead_reckoning_s:
            return np.zeros(2)
        speed = math.hypot(self._v[0], self._v[1])
        s_star = max(self.stop_speed, self.sigmas * self.std)
        if not speed > s_star:  # also when σ is not known (inf)
            return np.zeros(2)
        n = min(self.accel_max, self.gain * (speed - s_star))
        return -n * self._v / speed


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
