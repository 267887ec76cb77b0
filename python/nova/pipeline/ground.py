"""The ground's height under the target, from the bottom edge of its box (the target stands on the ground)."""

from __future__ import annotations

from typing import Optional

import numpy as np

from nova.pipeline.camera import CameraGeometry
from nova.pipeline.messages import Box
from nova.rotations import rotation_matrix

__all__ = ["GroundEstimate"]


class GroundEstimate:
    """z of the ground in T (m): the box's bottom-centre pixel back-projected at the target's depth, averaged over
    the accepted boxes whose bottom is not cut by the crop (z ← 0.8 z + 0.2 z_box)."""

    def __init__(self, camera: CameraGeometry) -> None:
        self.camera = camera
        self.z_T: Optional[float] = None

    def update(self, box: Box, depth_m: float, q_TB: np.ndarray, p_T: np.ndarray) -> None:
        """An accepted box at depth depth_m (m) seen with attitude q_TB, which put the drone at p_T (m, T)."""
        p_B = self.camera.point_B(box[0], box[1] + box[3] / 2, depth_m)
        z = float(p_T[2] + (rotation_matrix(q_TB) @ p_B)[2])
        self.z_T = z if self.z_T is None else 0.8 * self.z_T + 0.2 * z
