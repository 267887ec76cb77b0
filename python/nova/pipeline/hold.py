"""The hold behaviour: level attitude and hover thrust with vertical-speed damping, while the estimate is stale
(mode "hold") or the NMPC returned its fallback (mode "fallback")."""

from __future__ import annotations

import math
from typing import Optional

import numpy as np

from nova.config import PipelineConfig
from nova.config.control import VehicleConfig
from nova.pipeline.messages import Command
from nova.rotations import rotation_matrix, rotvec_between, yaw

__all__ = ["GRAVITY_MPS2", "Hold"]

GRAVITY_MPS2 = 9.81


class Hold:
    """Level attitude, hover thrust with vertical-speed damping (``pipeline`` settings hold_*)."""

    def __init__(self, settings: PipelineConfig, vehicle: VehicleConfig) -> None:
        self.settings = settings
        self.hover_N = vehicle.mass_kg * GRAVITY_MPS2
        self.max_N = 4 * vehicle.k_tau * vehicle.u_max ** 2
        self.mass_kg = vehicle.mass_kg

    def command(self, t: float, v_T: np.ndarray, q_TB: np.ndarray, mode: str,
                p_T_last_update: Optional[np.ndarray], hover_N: Optional[float] = None) -> Command:
        """The command at t (s) for the estimated vertical speed v_T[2] (m/s) and attitude q_TB. In "hold" the yaw
        turns toward the target's bearing at the last accepted measurement (ψ = atan2(−p_y, −p_x) of
        p_T_last_update), not the estimator's prediction, which drifts without vision (its velocity is unobserved
        then); otherwise it keeps the current yaw. ``hover_N``: the estimated hover thrust (model newtons, the
        controller's hover-thrust estimate; None: the model's m g)."""
        thrust = self._thrust(v_T[2], q_TB, hover_N)
        rates = self._level_rates(q_TB, p_T_last_update if mode == "hold" else None)
        return Command(t, thrust, thrust / self.max_N, rates, armed=True, mode=mode)

    def _thrust(self, v_z: float, q_TB: np.ndarray, hover_N: Optional[float]) -> float:
        s = self.settings
        mass_kg = self.mass_kg if hover_N is None else hover_N / GRAVITY_MPS2
        hover_N = self.hover_N if hover_N is None else hover_N
        tilt_cos = max(0.5, rotation_matrix(q_TB)[2, 2])
        thrust = mass_kg * (GRAVITY_MPS2 - s.hold_vz_gain * v_z) / tilt_cos
        # Without vision the UKF's vertical velocity is unobserved and drifts (up to tens of m/s in long losses):
        # the damping may change the thrust by at most ±hold_thrust_band of hover, never drive a runaway climb.
        band = s.hold_thrust_band
        thrust = float(np.clip(thrust, (1 - band) * hover_N / tilt_cos, (1 + band) * hover_N / tilt_cos))
        return float(np.clip(thrust, 0.2 * hover_N, self.max_N))

    def _level_rates(self, q_TB: np.ndarray, p_bearing: Optional[np.ndarray]) -> np.ndarray:
        """rates = k · rotation vector (in B) from q to the yaw-only q_des (yaw toward the bearing of p_bearing,
        rate-limited through the clipped yaw error, when given and enabled; the current yaw otherwise)."""
        s = self.settings
        psi = yaw(q_TB)
        p = p_bearing
        if s.hold_yaw_to_last_bearing and p is not None and math.hypot(p[0], p[1]) > 0.5:
            k = s.hold_attitude_gain
            err = math.remainder(math.atan2(-p[1], -p[0]) - psi, 2 * math.pi)
            psi += float(np.clip(err, -s.hold_max_yaw_rate / k, s.hold_max_yaw_rate / k))
        q_des = np.array([math.cos(psi / 2), 0.0, 0.0, math.sin(psi / 2)])
        return s.hold_attitude_gain * rotvec_between(q_TB, q_des)
