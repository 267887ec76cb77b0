"""What a PX4 flight controller does with its mode, its armed state and the latest offboard setpoint, on the
simulator's plant: the command (collective thrust in the model's newtons, body rates FLU, armed) of its rate loop.

* disarmed: motors at idle.
* OFFBOARD: a rate setpoint is passed on (FRD → FLU, normalised → N through :class:`~nova.runtime.ThrustModel`);
  an attitude setpoint goes through PX4's attitude P loop (``MC_ROLL_P`` = ``MC_PITCH_P`` = 6.5, ``MC_YAW_P``
  = 2.8: ω = K ∘ rotvec(q⁻¹ q_sp)).
* LAND: level, horizontal speed damped, descending at ``MPC_LAND_SPEED`` (0.7 m/s); disarmed ``COM_DISARM_LAND``
  (2 s) after touching down.
* LOITER (Hold) and every other mode: hover in place (horizontal and vertical speed damped to 0); on the ground,
  zero thrust. PX4's Hold holds a position with its own estimator; here the damping uses the true velocity
  (PX4 has GPS or flow for this; NOVA's pipeline never sees it).
"""

from __future__ import annotations

import math
from typing import Optional, Tuple

import numpy as np

from nova.rotations import rotation_matrix, rotvec_between, yaw
from nova.runtime import frames
from nova.runtime.thrust import ThrustModel

__all__ = ["ATTITUDE_P", "LAND_SPEED_MPS", "Px4FlightModes", "quat_from_matrix"]

ATTITUDE_P = np.array([6.5, 6.5, 2.8])
"""PX4's MC_ROLL_P, MC_PITCH_P, MC_YAW_P (1/s)."""
LAND_SPEED_MPS = 0.7
"""MPC_LAND_SPEED."""
DISARM_LAND_S = 2.0
"""COM_DISARM_LAND."""
_G = 9.81


def quat_from_matrix(R: np.ndarray) -> np.ndarray:
    """Unit [w, x, y, z] of a rotation matrix (Shepperd's method)."""
    m = np.asarray(R, dtype=float)
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    if tr > 0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q = [0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = [(m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s]
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = [(m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s]
    else:
        s = 2.0 * math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = [(m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s]
    q = np.array(q)
    return q / np.linalg.norm(q)


class Px4FlightModes:
    """The flight controller's command for the plant (module docstring). ``thrust``: the model's thrust curve
    (what the companion normalises with); ``mass_kg``: the model's mass (PX4's hover thrust)."""

    def __init__(self, thrust: ThrustModel, mass_kg: float, velocity_gain: float = 1.0,
                 max_tilt_accel_mps2: float = 4.0) -> None:
        self.thrust = thrust
        self.mass_kg = float(mass_kg)
        self.k_v = float(velocity_gain)
        self.a_max = float(max_tilt_accel_mps2)
        self._landed_since: Optional[float] = None

    def command(self, t_s: float, st, mode: str, armed: bool, setpoint) -> Tuple[float, np.ndarray, bool]:
        """(thrust N, body rates FLU rad/s, armed) at time t_s for the plant state ``st`` (p_W, v_W, q_WB,
        on_ground), PX4's mode and armed flag, and the latest ReceivedSetpoint (or None)."""
        if not armed:
            return 0.0, np.zeros(3), False
        if mode == "OFFBOARD" and setpoint is not None:
            thrust_N = self.thrust.newtons(min(1.0, max(0.0, float(setpoint.thrust))))
            if setpoint.body_rates_F is not None:
                return thrust_N, frames.flu_from_frd(setpoint.body_rates_F), True
            if setpoint.q_NF is not None:
                q_sp = frames.q_WB_from_q_NF(setpoint.q_NF)
                return thrust_N, ATTITUDE_P * rotvec_between(st.q_WB, q_sp), True
        if st.on_ground and mode != "OFFBOARD":
            return 0.0, np.zeros(3), True
        vz_ref = -LAND_SPEED_MPS if mode == "LAND" else 0.0
        return self._hover(st, vz_ref)

    def auto_disarm(self, t_s: float, st, mode: str, armed: bool) -> bool:
        """True once a vehicle in LAND has been on the ground for COM_DISARM_LAND."""
        if not (armed and mode == "LAND" and st.on_ground):
            self._landed_since = None
            return False
        if self._landed_since is None:
            self._landed_since = t_s
        return t_s - self._landed_since >= DISARM_LAND_S

    def _hover(self, st, vz_ref: float) -> Tuple[float, np.ndarray, bool]:
        v = np.asarray(st.v_W, dtype=float)
        a = -self.k_v * v[:2]
        n = float(np.linalg.norm(a))
        if n > self.a_max:
            a *= self.a_max / n
        f = np.array([a[0], a[1], _G + 2.0 * (vz_ref - v[2])])
        z_B = f / np.linalg.norm(f)
        psi = yaw(st.q_WB)
        x_c = np.array([math.cos(psi), math.sin(psi), 0.0])
        y_B = np.cross(z_B, x_c)
        y_B /= np.linalg.norm(y_B)
        R = np.column_stack([np.cross(y_B, z_B), y_B, z_B])
        q_sp = quat_from_matrix(R)
        thrust_N = self.mass_kg * float(np.dot(f, rotation_matrix(st.q_WB)[:, 2]))
        return max(0.0, thrust_N), ATTITUDE_P * rotvec_between(st.q_WB, q_sp), True
