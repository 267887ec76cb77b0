"""The hold behaviour, while the estimate is stale (mode "hold") or the NMPC returned its fallback (mode
"fallback"): hover thrust with vertical-speed damping and, where the drone's own velocity over the ground is known,
a bounded brake to rest; level attitude otherwise.

The velocities are the world-velocity filter's (IMU + depth odometry: the drone's own motion, observed without the
target), not the target-relative UKF's, whose velocity is unobserved without vision and drifted by metres per
second within seconds of a loss (a hold damped on it climbed away at 4 m/s: docs/simulation.md, "Safe
behaviour")."""

from __future__ import annotations

import math
from typing import Optional

import numpy as np

from nova.config import PipelineConfig
from nova.config.control import VehicleConfig
from nova.pipeline.messages import Command
from nova.rotations import quat_mul, rotation_matrix, rotvec_between, thrust_axis_tilt, yaw

__all__ = ["GRAVITY_MPS2", "Hold"]

GRAVITY_MPS2 = 9.81


class Hold:
    """Level attitude, hover thrust with vertical-speed damping (``pipeline`` settings hold_*)."""

    def __init__(self, settings: PipelineConfig, vehicle: VehicleConfig) -> None:
        self.settings = settings
        self.hover_N = vehicle.mass_kg * GRAVITY_MPS2
        self.max_N = 4 * vehicle.k_tau * vehicle.u_max ** 2
        self.mass_kg = vehicle.mass_kg

    def command(self, t: float, v_W: np.ndarray, q_TB: np.ndarray, mode: str,
                p_T_last_update: Optional[np.ndarray], hover_N: Optional[float] = None,
                v_W_horizontal_std: float = math.inf, brake: bool = True) -> Command:
        """The command at t (s) for the drone's velocity over the ground v_W (m/s, T axes: the world-velocity
        filter's) and attitude q_TB. v_W[2] damps the vertical speed; with ``brake`` the horizontal part is braked
        (``hold_brake_accel_mps2``) while ``v_W_horizontal_std`` (m/s, the filter's) is at most
        ``hold_brake_std_max_mps``, else the attitude is held level. In "hold" the yaw turns toward the
        target's bearing at the last accepted measurement (ψ = atan2(−p_y, −p_x) of p_T_last_update), not the
        estimator's prediction, which drifts without vision; otherwise it keeps the current yaw. ``hover_N``: the
        estimated hover thrust (model newtons, the controller's hover-thrust estimate; None: the model's m g)."""
        a_xy = self._brake(v_W, v_W_horizontal_std) if brake else np.zeros(2)
        thrust = self._thrust(float(v_W[2]), q_TB, hover_N)
        rates = self._attitude_rates(q_TB, p_T_last_update if mode == "hold" else None, a_xy)
        return Command(t, thrust, thrust / self.max_N, rates, armed=True, mode=mode)

    def _brake(self, v_W: np.ndarray, std: float) -> np.ndarray:
        """The horizontal acceleration (m/s², T) that brings v_W to rest: −k v, at most hold_brake_accel_mps2;
        zero when braking is off or v_W is not known well enough."""
        s = self.settings
        if s.hold_brake_accel_mps2 <= 0 or not std <= s.hold_brake_std_max_mps:
            return np.zeros(2)
        v = np.asarray(v_W[:2], dtype=float)
        if not np.all(np.isfinite(v)):
            return np.zeros(2)
        a = -s.hold_brake_gain * v
        n = math.hypot(a[0], a[1])
        if n > s.hold_brake_accel_mps2:
            a *= s.hold_brake_accel_mps2 / n
        return a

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

    def _attitude_rates(self, q_TB: np.ndarray, p_bearing: Optional[np.ndarray], a_xy: np.ndarray) -> np.ndarray:
        """rates = k · rotation vector (in B) from q to q_des: the yaw toward the bearing of p_bearing
        (rate-limited through the clipped yaw error, when given and enabled; the current yaw otherwise), tilted
        so that the thrust axis is along (a_x, a_y, g) (level for a = 0)."""
        s = self.settings
        psi = yaw(q_TB)
        p = p_bearing
        if s.hold_yaw_to_last_bearing and p is not None and math.hypot(p[0], p[1]) > 0.5:
            k = s.hold_attitude_gain
            err = math.remainder(math.atan2(-p[1], -p[0]) - psi, 2 * math.pi)
            psi += float(np.clip(err, -s.hold_max_yaw_rate / k, s.hold_max_yaw_rate / k))
        q_des = np.array([math.cos(psi / 2), 0.0, 0.0, math.sin(psi / 2)])
        if a_xy[0] != 0.0 or a_xy[1] != 0.0:  # the thrust axis onto (a, g), after the yaw (T axes)
            q_des = quat_mul(thrust_axis_tilt(a_xy, GRAVITY_MPS2), q_des)
        return s.hold_attitude_gain * rotvec_between(q_TB, q_des)
