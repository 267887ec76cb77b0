"""Online hover-thrust estimate (PX4's mc_hover_thrust_estimator, a zero-order Kalman filter; docs/control.md,
"Thrust honesty").

The estimate is the hover thrust θ: the fraction of the model's full thrust (``4 k_τ u_max²``, the unit the
flight controller takes the command in) that holds the real vehicle in hover. The model says ``θ₀ = m g / T_max``;
a battery that lost 30 % or a heavier payload make the true θ larger. The measurement is the accelerometer's
specific force along the body z axis, which is thrust / mass whatever the vehicle's acceleration:

    f_z = g · c · φ  (+ noise),   φ = 1/θ,   H = g c,

with c the normalised collective thrust commanded over the last control period. The filter runs on φ, for which
the measurement is linear (PX4 runs on θ and linearises). Predict ``P += σ_φ² Δt`` (random walk); fuse only in
the air, below ``max_speed_mps`` (rotor drag along body z), with the command off its limits and the vertical
acceleration ``|(R f_B)_z − g|`` under ``accel_gate_mps2`` (motor lag and the ground's reaction break the model), and
only when the innovation passes a
χ² gate; a run of rejected innovations raises the variance again (PX4's variance bump). On the ground the
measurement is wrong (the ground carries what the motors do not), so there the estimate only rises, at
``takeoff_ramp_per_s``·θ₀ per second, while the command asks for more than the estimate (the drone wants to climb
and does not): a take-off ramp, since the NMPC has no integral action.

Only what a drone has enters: the commanded thrust, the IMU's specific force, the attitude and whether it is
airborne (the controller's height above the ground estimate).
"""

from __future__ import annotations

import math
from typing import Optional, Sequence

import numpy as np

from nova.config.control import HoverThrustConfig
from nova.control.disturbance import GRAVITY_MPS2
from nova.rotations import rotation_matrix

__all__ = ["HoverThrustEstimator"]

_REJECTIONS_BEFORE_BUMP = 5  # consecutive gated-out fuses (0.1 s at 50 Hz) before the variance is raised


class HoverThrustEstimator:
    """θ̂ (normalised hover thrust) and its uncertainty; :meth:`update` once per control tick.

    The filter runs on φ = 1/θ (the model's full thrust over the real weight, in units of g per full command), for
    which the measurement f_z = g c φ is linear: the Kalman update is exact, with no linearisation about a wrong
    θ̂ (on θ, a first fuse far from the truth shrank the variance so much that every later innovation failed the
    gate: the quad-x flown with the seed's model stuck at 0.30 against 0.49). The settings are in θ (at θ₀)."""

    def __init__(self, model_hover: float, settings: HoverThrustConfig = HoverThrustConfig()) -> None:
        if not (isinstance(model_hover, (int, float)) and math.isfinite(model_hover)
                and settings.hover_min <= model_hover <= settings.hover_max):
            raise ValueError(f"model_hover must be the model's hover thrust as a fraction of its full thrust, "
                             f"within [{settings.hover_min}, {settings.hover_max}], got {model_hover!r}")
        self.settings = settings
        self.model_hover = float(model_hover)
        to_phi = 1.0 / self.model_hover ** 2  # dφ/dθ at θ₀ (its magnitude)
        self._init_var = (settings.init_std * to_phi) ** 2
        self._process_var = (settings.process_std * to_phi) ** 2
        self.reset()

    def reset(self) -> None:
        """Back to the model's hover thrust with the initial uncertainty."""
        self._phi = 1.0 / self.model_hover
        self._var = self._init_var
        self._t: Optional[float] = None
        self._t_f: Optional[float] = None
        self._rejected_in_a_row = 0
        self.fused = 0
        self.rejected = 0

    @property
    def hover(self) -> float:
        """θ̂: the hover thrust as a fraction of the model's full thrust."""
        return 1.0 / self._phi

    @property
    def std(self) -> float:
        """Std of θ̂ (first order: σ_φ θ̂²)."""
        return math.sqrt(self._var) * self.hover ** 2

    @property
    def ratio(self) -> float:
        """θ₀ / θ̂: thrust per commanded model newton over what the model believes (1 = the model is right)."""
        return self.model_hover / self.hover

    def update(self, t: float, thrust_normalized: float, f_B: Optional[Sequence[float]],
               q_TB: Sequence[float], airborne: bool, speed_mps: Optional[float] = None,
               f_B_t: Optional[float] = None) -> float:
        """One step at t (s): c = the normalised thrust commanded since the previous tick, f_B the latest
        specific force (m/s², B; None: none yet), q_TB the attitude [w, x, y, z], speed_mps the estimated speed
        over the ground (None: unknown, not gated), f_B_t the time of f_B's sample (None: a new sample on every
        call). Returns θ̂.

        Each sample is fused at most once: while the IMU is stalled the latest f_B says nothing about the commands
        sent since, and fused again against them it walked θ̂ from 13.6 to 26 N within a second in the runtime's
        SITL (a camera server killed, so the IMU stream stopped too), and the failsafe's hold, open loop on θ̂,
        climbed at 18 m/s."""
        s = self.settings
        if f_B is not None and f_B_t is not None:
            if self._t_f is not None and not float(f_B_t) > self._t_f:
                f_B = None  # the sample fused already (or older): the filter only predicts
            else:
                self._t_f = float(f_B_t)
        dt = 0.0 if self._t is None else max(0.0, float(t) - self._t)
        self._t = float(t)
        self._var += self._process_var * dt
        c = float(thrust_normalized)
        if f_B is None or not math.isfinite(c):
            return self.hover
        if not airborne:
            if c > self.hover:  # asks to climb and stays on the ground: the hover thrust is higher than believed
                theta = self.hover + s.takeoff_ramp_per_s * self.model_hover * min(dt, 0.1)
                self._set_hover(theta)
            return self.hover
        f = np.asarray(f_B, dtype=float)
        if speed_mps is not None and not speed_mps <= s.max_speed_mps:
            return self.hover
        if not np.all(np.isfinite(f)) or not s.command_min <= c <= s.command_max:
            return self.hover
        q = np.asarray(q_TB, dtype=float)
        a_z = float(rotation_matrix(q / np.linalg.norm(q))[2] @ f) - GRAVITY_MPS2  # vertical acceleration in T
        if abs(a_z) > s.accel_gate_mps2:
            return self.hover
        self._fuse(float(f[2]), c)
        return self.hover

    def _set_hover(self, theta: float) -> None:
        s = self.settings
        self._phi = 1.0 / min(s.hover_max, max(s.hover_min, theta))

    def _fuse(self, f_z: float, c: float) -> None:
        """f_z = H φ with H = g c; a run of rejections (the hover thrust changed faster than the random walk, or
        the filter is off) raises the variance back by the initial one, as PX4 bumps its state variance."""
        s = self.settings
        H = GRAVITY_MPS2 * c
        S = H * self._var * H + s.accel_noise_mps2 ** 2
        innovation = f_z - H * self._phi
        if innovation * innovation > s.innovation_gate ** 2 * S:
            self.rejected += 1
            self._rejected_in_a_row += 1
            if self._rejected_in_a_row >= _REJECTIONS_BEFORE_BUMP:
                self._var += self._init_var
                self._rejected_in_a_row = 0
            return
        self._rejected_in_a_row = 0
        K = self._var * H / S
        self._set_hover(1.0 / (self._phi + K * innovation) if self._phi + K * innovation > 0 else s.hover_max)
        self._var = max((1.0 - K * H) * self._var, 1e-12)
        self.fused += 1
