"""The camera's geometry as the pipeline uses it: pixels + depth ↔ the drone's position in T, velocities into C.

p_C = ((x − cx) z / fx, (y − cy) z / fy, z);  p_B = R_BC p_C + t_BC;  the target at p_B in B puts the drone at
p_T = −R_TB p_B in T.
"""

from __future__ import annotations

from typing import Optional, Tuple

import numpy as np

from nova.config import NovaConfig
from nova.pipeline.messages import Box, Crop
from nova.rotations import rotation_matrix

__all__ = ["CameraGeometry"]


class CameraGeometry:
    """Pinhole intrinsics (px) and the camera → body extrinsics of ``config.camera`` / ``config.extrinsics``."""

    def __init__(self, config: NovaConfig) -> None:
        cam, ext = config.camera, config.extrinsics
        self.fx, self.fy, self.cx, self.cy = cam.fx, cam.fy, cam.cx, cam.cy
        self.baseline_m, self.disparity_std_px = cam.baseline_m, cam.disparity_std_px
        self.image_size = (cam.width, cam.height)
        self.R_BC = rotation_matrix(np.asarray(ext.q_BC, dtype=float))
        self.t_BC = np.asarray(ext.t_BC, dtype=float)

    @property
    def optical_axis_B(self) -> np.ndarray:
        """The optical axis (C's z) in B."""
        return self.R_BC[:, 2].copy()

    def full_frame(self) -> Crop:
        return (0, 0, self.image_size[0], self.image_size[1])

    def point_B(self, x: float, y: float, depth_m: float) -> np.ndarray:
        """The point at pixel (x, y) and z-depth depth_m in B (m)."""
        p_C = np.array([(x - self.cx) * depth_m / self.fx, (y - self.cy) * depth_m / self.fy, depth_m])
        return self.R_BC @ p_C + self.t_BC

    def drone_in_T(self, box: Box, depth_m: float, q_TB: np.ndarray) -> np.ndarray:
        """The drone's position in T from the target's box centre + depth: p_T = −R_TB p_B."""
        return -(rotation_matrix(q_TB) @ self.point_B(box[0], box[1], depth_m))

    def metric_size(self, box: Box, depth_m: float) -> Tuple[float, float]:
        """(w, h) of the box at depth depth_m (m)."""
        return box[2] * depth_m / self.fx, box[3] * depth_m / self.fy

    def pixel_of_target(self, p_T: np.ndarray, q_TB: np.ndarray) -> Optional[Tuple[float, float, float]]:
        """(x, y, z) of the target (T's origin) in the image seen from p_T, q_TB; None if behind the camera."""
        p_B = -(rotation_matrix(q_TB).T @ p_T)
        p_C = self.R_BC.T @ (p_B - self.t_BC)
        if p_C[2] <= 0.1:
            return None
        return (self.fx * p_C[0] / p_C[2] + self.cx, self.fy * p_C[1] / p_C[2] + self.cy, float(p_C[2]))

    def velocity_C(self, v_T: np.ndarray, q_TB: np.ndarray) -> np.ndarray:
        """A velocity in T expressed in C."""
        return self.R_BC.T @ (rotation_matrix(q_TB).T @ v_T)
