"""
Frames, quaternions ([w, x, y, z], Hamilton) and the pinhole camera.
"""
from __future__ import annotations
import numpy
import numpy.typing
import typing
__all__: list[str] = ['CameraExtrinsics', 'PinholeIntrinsics', 'back_project', 'camera_to_body', 'pitch', 'project', 'quat_conjugate', 'quat_exp', 'quat_log', 'quat_multiply', 'quat_normalize', 'quat_rotate', 'robot_in_target', 'roll', 'yaw', 'yaw_only', 'yaw_quat']
class PinholeIntrinsics:
    """
    Pinhole intrinsics (px) and image size.
    """
    def __init__(self, fx: typing.SupportsFloat | typing.SupportsIndex = 325.2, fy: typing.SupportsFloat | typing.SupportsIndex = 430.9, cx: typing.SupportsFloat | typing.SupportsIndex = 323.1, cy: typing.SupportsFloat | typing.SupportsIndex = 246.9, width: typing.SupportsInt | typing.SupportsIndex = 640, height: typing.SupportsInt | typing.SupportsIndex = 480) -> None:
        ...
    def __repr__(self) -> str:
        ...
    @property
    def cx(self) -> float:
        ...
    @property
    def cy(self) -> float:
        ...
    @property
    def fx(self) -> float:
        ...
    @property
    def fy(self) -> float:
        ...
    @property
    def height(self) -> int:
        ...
    @property
    def width(self) -> int:
        ...
class CameraExtrinsics:
    """
    Camera → body extrinsics: p_B = q_BC ⊙ p_C + t_BC.
    """
    def __init__(self, q_BC: typing.Any = (-0.5, 0.5, -0.5, 0.5), t_BC: typing.Any = (0.061, 0.047, -0.065)) -> None:
        ...
    @property
    def q_BC(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        Rotation camera → body, [w, x, y, z].
        """
    @property
    def t_BC(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        Camera origin in the body frame (m).
        """
def back_project(intrinsics: PinholeIntrinsics, pixels: typing.Any, depth: typing.Any) -> numpy.typing.NDArray[numpy.float64]:
    """
    p_C = ((x − cx) z / fx, (y − cy) z / fy, z) for pixels (2,) or (N, 2) [x, y] px and depth z (m).
    """
def camera_to_body(extrinsics: CameraExtrinsics, p_C: typing.Any) -> numpy.typing.NDArray[numpy.float64]:
    """
    p_B = q_BC ⊙ p_C + t_BC for (3,) or (N, 3) points.
    """
def pitch(q_TB: typing.Any) -> float:
    """
    Pitch (rad, ZYX) of the attitude q_TB.
    """
def project(intrinsics: PinholeIntrinsics, p_C: typing.Any) -> numpy.typing.NDArray[numpy.float64]:
    """
    Pixel [x, y] of camera-frame points (z > 0), (3,) or (N, 3).
    """
def quat_conjugate(q: typing.Any) -> numpy.typing.NDArray[numpy.float64]:
    """
    Inverse rotation of a unit quaternion [w, x, y, z].
    """
def quat_exp(rotvec: typing.Any) -> numpy.typing.NDArray[numpy.float64]:
    """
    Rotation vector (rad) → unit quaternion [w, x, y, z].
    """
def quat_log(q: typing.Any) -> numpy.typing.NDArray[numpy.float64]:
    """
    Unit quaternion [w, x, y, z] → rotation vector (rad), angle in [0, π].
    """
def quat_multiply(a: typing.Any, b: typing.Any) -> numpy.typing.NDArray[numpy.float64]:
    """
    Hamilton product a ⊗ b of [w, x, y, z] quaternions.
    """
def quat_normalize(q: typing.Any) -> numpy.typing.NDArray[numpy.float64]:
    """
    Unit quaternion [w, x, y, z] from any non-zero [w, x, y, z].
    """
def quat_rotate(q_AB: typing.Any, v_B: typing.Any) -> numpy.typing.NDArray[numpy.float64]:
    """
    Rotate B-vectors into A: q_AB ⊙ v_B; v_B of shape (3,) or (N, 3).
    """
def robot_in_target(q_TB: typing.Any, target_B: typing.Any) -> numpy.typing.NDArray[numpy.float64]:
    """
    Robot position in the target frame from the target's position in the body frame: p_T = −(q_TB ⊙ p_B).
    """
def roll(q_TB: typing.Any) -> float:
    """
    Roll (rad, ZYX) of the attitude q_TB.
    """
def yaw(q_TB: typing.Any) -> float:
    """
    Yaw (rad, ZYX) of the attitude q_TB.
    """
def yaw_only(q: typing.Any) -> numpy.typing.NDArray[numpy.float64]:
    """
    The yaw part of q as a yaw-only quaternion.
    """
def yaw_quat(yaw: typing.SupportsFloat | typing.SupportsIndex) -> numpy.typing.NDArray[numpy.float64]:
    """
    Yaw-only quaternion [cos(ψ/2), 0, 0, sin(ψ/2)].
    """
