"""numpy quaternion helpers for the Python side ([w, x, y, z], Hamilton, q_AB maps B-vectors into A; see
docs/conventions.md). The native equivalents live in :mod:`nova._core.geometry`; these avoid a binding call in
small per-sample Python paths.

Every function takes one quaternion (4,) or a stack (..., 4). A single quaternion is computed on Python floats (the
same IEEE operations as on numpy scalars, so the same bits, without their overhead); a stack elementwise with the
same expressions. Inputs are converted to float64 first.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["quat_conj", "quat_mul", "rotation_matrix", "rotvec_between", "thrust_axis_tilt", "yaw"]


def _quaternions(q, name: str) -> np.ndarray:
    a = np.asarray(q, dtype=float)
    if a.ndim == 0 or a.shape[-1] != 4:
        raise ValueError(f"{name} must be a quaternion [w, x, y, z] of shape (..., 4), got shape {a.shape}")
    return a


def rotation_matrix(q) -> np.ndarray:
    """R(q) (3×3, or (..., 3, 3) for a stack) of unit quaternions [w, x, y, z]."""
    a = _quaternions(q, "q")
    if a.ndim == 1:
        w, x, y, z = a.tolist()
        return np.array(
            [
                [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
            ]
        )
    w, x, y, z = np.moveaxis(a, -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )


def quat_mul(a, b) -> np.ndarray:
    """Hamilton product a ⊗ b of [w, x, y, z] quaternions (stacks broadcast against each other)."""
    qa, qb = _quaternions(a, "a"), _quaternions(b, "b")
    if qa.ndim == 1 and qb.ndim == 1:
        aw, ax, ay, az = qa.tolist()
        bw, bx, by, bz = qb.tolist()
        return np.array([
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ])
    aw, ax, ay, az = np.moveaxis(qa, -1, 0)
    bw, bx, by, bz = np.moveaxis(qb, -1, 0)
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def quat_conj(q) -> np.ndarray:
    """The conjugate [w, −x, −y, −z] (the inverse of a unit quaternion)."""
    return _quaternions(q, "q") * np.array([1.0, -1.0, -1.0, -1.0])


def yaw(q) -> float:
    """Yaw ψ (rad, about z, ZYX Euler angles) of one unit quaternion [w, x, y, z]."""
    w, x, y, z = _quaternions(q, "q").tolist()
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def rotvec_between(q, q_des) -> np.ndarray:
    """Rotation vector (in q's frame) of q⁻¹ ⊗ q_des, the shortest way round (q and −q are the same rotation)."""
    e = quat_mul(quat_conj(q), q_des)
    if e[0] < 0:
        e = -e
    s = np.linalg.norm(e[1:])
    if s < 1e-12:
        return np.zeros(3)
    return 2.0 * math.atan2(s, e[0]) * e[1:] / s


def thrust_axis_tilt(a_xy, g: float = 9.81) -> np.ndarray:
    """The tilt [w, x, y, z] about the horizontal axis e_z × (a, g) that turns the thrust axis e_z onto (a_x, a_y, g):
    q_tilt ⊗ q_yaw is the attitude at yaw ψ whose collective thrust accelerates the vehicle by (a_x, a_y) while
    holding its height (at thrust m g / cos of the tilt). Identity for a = 0."""
    a = np.asarray(a_xy, dtype=float).reshape(-1)
    if a.shape != (2,) or not np.all(np.isfinite(a)):
        raise ValueError(f"a_xy must be 2 finite numbers (m/s²), got {a_xy!r}")
    if a[0] == 0.0 and a[1] == 0.0:
        return np.array([1.0, 0.0, 0.0, 0.0])
    axis = np.array([-a[1], a[0], 0.0])
    angle = math.atan2(math.hypot(a[0], a[1]), g)
    axis /= np.linalg.norm(axis)
    return np.concatenate([[math.cos(angle / 2)], math.sin(angle / 2) * axis])
