"""The relative-disparity backend interface (a monocular network onboard, simulated in the simulator)."""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from nova.sensors import CameraFrame

__all__ = ["RelativeDisparity"]


@runtime_checkable
class RelativeDisparity(Protocol):
    def relative_disparity(self, frame: CameraFrame) -> np.ndarray:
        """(H, W) float32 disparity up to an unknown monotone transform (larger = nearer), no holes."""
        ...
