"""PX4's frames ↔ NOVA's frames: the one place where NED / FRD meet ENU / FLU.

PX4 (and MAVLink's ``ATTITUDE_QUATERNION`` / ``SET_ATTITUDE_TARGET``) express the attitude as the Hamilton
quaternion ``q_NF`` [w, x, y, z] of the body frame F (FRD: x forward, y right, z down) in the local earth frame N
(NED: x north, y east, z down): ``v_N = q_NF ⊙ v_F``. Body rates are in F.

NOVA (docs/conventions.md) uses the world frame W = ENU (x east, y north, z up), the body frame B = FLU (x forward,
y left, z up) and the target frame T, which shares W's axes (gravity aligned, yaw from the attitude source), so the
attitude the pipeline takes is ``q_TB = q_WB``.

The two fixed rotations between them, each a half turn:

* ``Q_WN`` (NED → ENU): swaps x and y and flips z, a π rotation about (1, 1, 0)/√2 = [0, 1/√2, 1/√2, 0];
* ``Q_FB`` (FLU → FRD): flips y and z, a π rotation about x = [0, 1, 0, 0];

so ``q_WB = Q_WN ⊗ q_NF ⊗ Q_FB`` (mavros' ENU / FLU convention, ROS REP 103). A PX4 yaw ψ_NED (clockwise from north)
is the ENU yaw π/2 − ψ_NED; a PX4 pitch-up (positive about FRD's right axis) is a negative FLU pitch.
"""

from __future__ import annotations

import math

import numpy as np

from nova.rotations import quat_mul

__all__ = [
    "Q_FB",
    "Q_WN",
    "enu_from_ned",
    "frd_from_flu",
    "flu_from_frd",
    "ned_from_enu",
    "q_NF_from_q_WB",
    "q_WB_from_q_NF",
]

_S = math.sqrt(0.5)
Q_WN = np.array([0.0, _S, _S, 0.0])
"""NED → ENU, [w, x, y, z]: v_W = Q_WN ⊙ v_N."""
Q_FB = np.array([0.0, 1.0, 0.0, 0.0])
"""FLU → FRD, [w, x, y, z]: v_F = Q_FB ⊙ v_B."""


def _vector3(v, name: str) -> np.ndarray:
    a = np.asarray(v, dtype=float)
    if a.shape != (3,):
        raise ValueError(f"{name} must be a 3-vector, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite, got {a.tolist()}")
    return a


def _unit_quaternion(q, name: str) -> np.ndarray:
    a = np.asarray(q, dtype=float)
    if a.shape != (4,):
        raise ValueError(f"{name} must be a quaternion [w, x, y, z] of shape (4,), got shape {a.shape}")
    n = float(np.linalg.norm(a))
    if not (math.isfinite(n) and abs(n - 1.0) < 1e-3):
        raise ValueError(f"{name} must be a unit quaternion [w, x, y, z] (norm within 1e-3 of 1), got norm {n:.6g}")
    return a / n


def _positive_w(q: np.ndarray) -> np.ndarray:
    """q or −q (the same rotation), the one with w ≥ 0, so that results compare directly."""
    return -q if q[0] < 0 else q


def q_WB_from_q_NF(q_NF) -> np.ndarray:
    """NOVA's attitude q_WB (= q_TB; ENU ← FLU) from PX4's q_NF (NED ← FRD), normalised, w ≥ 0."""
    q = _unit_quaternion(q_NF, "q_NF")
    return _positive_w(quat_mul(quat_mul(Q_WN, q), Q_FB))


def q_NF_from_q_WB(q_WB) -> np.ndarray:
    """PX4's attitude q_NF (NED ← FRD) from NOVA's q_WB (ENU ← FLU), normalised, w ≥ 0 (both half turns are their
    own inverses up to sign)."""
    q = _unit_quaternion(q_WB, "q_WB")
    return _positive_w(quat_mul(quat_mul(Q_WN, q), Q_FB))


def frd_from_flu(v_B) -> np.ndarray:
    """A body vector (rates rad/s, forces, …) from FLU to FRD: (x, −y, −z)."""
    x, y, z = _vector3(v_B, "v_B")
    return np.array([x, -y, -z])


def flu_from_frd(v_F) -> np.ndarray:
    """A body vector from FRD to FLU: (x, −y, −z)."""
    x, y, z = _vector3(v_F, "v_F")
    return np.array([x, -y, -z])


def enu_from_ned(v_N) -> np.ndarray:
    """A world position or velocity from NED to ENU: (y, x, −z)."""
    n, e, d = _vector3(v_N, "v_N")
    return np.array([e, n, -d])


def ned_from_enu(v_W) -> np.ndarray:
    """A world position or velocity from ENU to NED: (y, x, −z)."""
    e, n, u = _vector3(v_W, "v_W")
    return np.array([n, e, -u])
