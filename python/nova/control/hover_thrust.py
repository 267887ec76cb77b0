"""Online hover-thrust estimate (PX4's mc_hover_thrust_estimator, a zero-order Kalman filter; docs/control.md,
"Thrust honesty").

The state is the hover thrust θ: the fraction of the model's full thrust (``4 k_τ u_max²``, the unit the flight
controller takes the command in) that holds the real vehicle in hover. The model says ``θ₀ = m g / T_max``; a
battery that lost 30 % or a heavier payload make the true θ larger. The measurement is the accelerometer's specific
force along the body z axis, which is thrust / mass whatever the vehicle's acceleration:

    f_z = g · c / θ  (+ noise),   H = ∂f_z/∂θ = −g c / θ²,

with c the normalised collective thrust commanded over the last control period. Predict ``P += σ_θ² Δt``
(random walk); fuse only in the air, with the command off its limits and the vertical acceleration
``|(R f_B)_z − g|`` under ``accel_gate_mps2`` (motor lag and the ground's reaction break the model), and only when
the innovation passes a χ² gate. On the ground the measurement is wrong (the ground carries what the motors do
not), so there the estimate only rises, at ``takeoff_ramp_per_s``·θ₀ per second, while the command asks for more
than the estimate (the drone wants to climb and does not): a take-off ramp like PX4's, without which a weak
battery never leaves the ground (the NMPC has no integral action).

Only what a drone has enters: the commanded thrust, the IMU's specific force, the attitude and whether it is
airborne (the controller's height above the ground estimate).
"""

from __future__ import annotations

import math
from typing import Optional, Sequence

import numpy as np

from nova.config.control import HoverThrustConfig
from nova.rotations import rotation_matrix

__all__ = ["HoverThrustEstimator"]

GRAVITY_MPS2 = 9.81


class HoverThrustEstimator:
    """θ̂ (normalised hover thrust) and its variance; :meth:`update` once per control tick."""

    def __init__(self, model_hover: float, settings: HoverThrustConfig = HoverThrustConfig()) -> None:
        if not (isinstance(model_hover, (int, float)) and math.isfinite(model_hover)
                and settings.hover_min <= model_hover <= settings.hover_max):
            raise ValueError(f"model_hover must be the model's hover thrust as a fraction of its full thrust, "
                             f"within [{settings.hover_min}, {settings.hover_max}], got {model_hover!r}")
        self.settings = settings
        self.model_hover = float(model_hover)
        self.reset()

    def reset(self) -> None:
        """Back to the model's hover thrust with the initial uncertainty."""
        self.hover = self.model_hover
        self.var = self.settings.init_std ** 2
        self._t: Optional[float] = None
        self.fused = 0
        self.rejected = 0

    @property
    def std(self) -> float:
        return math.sqrt(self.var)

    @property
    def ratio(self) -> float:
        """θ₀ / θ̂: thrust per commanded model newton over what the model believes (1 = the model is right)."""
        return self.model_hover / self.hover

    def update(self, t: float, thrust_normalized: float, f_B: Optional[Sequence[float]],
               q_TB: Sequence[float], airborne: bool) -> float:
        """One step at t (s): c = the normalised thrust commanded since the previous tick, f_B the latest
        specific force (m/s², B; None: none yet), q_TB the attitude [w, x, y, z]. Returns θ̂."""
        s = self.settings
        dt = 0.0 if self._t is None else max(0.0, float(t) - self._t)
        self._t = float(t)
        self.var += s.process_std ** 2 * dt
        c = float(thrust_normalized)
        if f_B is None or not math.isfinite(c):
            return self.hover
        if not airborne:
            if c > self.hover:  # asks to climb and stays on the ground: the hover thrust is higher than believed
                self.hover = min(s.hover_max, self.hover + s.takeoff_ramp_per_s * self.model_hover * dt)
            return self.hover
        f = np.asarray(f_B, dtype=float)
        if not np.all(np.isfinite(f)) or not s.command_min <= c <= s.command_max:
            return self.hover
        q = np.asarray(q_TB, dtype=float)
        a_z = float(rotation_matrix(q / np.linalg.norm(q))[2] @ f) - GRAVITY_MPS2  # vertical acceleration in T
        if abs(a_z) > s.accel_gate_mps2:
            return self.hover
        self._fuse(float(f[2]), c)
        return self.hover

    def _fuse(self, f_z: float, c: float) -> None:
        s = self.settings
        predicted = GRAVITY_MPS2 * c / self.hover
        H = -GRAVITY_MPS2 * c / self.hover ** 2
        S = H * self.var * H + s.accel_noise_mps2 ** 2
        innovation = f_z - predicted
        if innovation * innovation > s.innovation_gate ** 2 * S:
            self.rejected += 1
            return
        K = self.var * H / S
        self.hover = min(s.hover_max, max(s.hover_min, self.hover + K * innovation))
        self.var = max((1.0 - K * H) * self.var, 1e-12)
        self.fused += 1
