"""Sensor data types shared by the onboard stack and the simulator.

Frames follow docs/conventions.md: camera C optical (x right, y down, z forward), body B FLU.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

__all__ = ["CameraFrame", "ImuSample", "SimTruth"]


@dataclass
class SimTruth:
    """Ground truth that only the *simulated* detector / mono-depth backends may read (None onboard)."""

    depth_m: np.ndarray
    """(H, W) float32 true z-depth along the optical axis (m), inf where nothing is hit."""
    seg: np.ndarray
    """(H, W) int32 labels: 0 background/obstacles, 1 target, 2.. decoys."""
    illumination: float = 1.0
    """Scene light level at the camera in [0, 1] (1 daylight, ≈0.15 inside the dark hangar)."""


@dataclass
class CameraFrame:
    """One stereo RGB-D frame."""

    t: float
    """Capture time (s)."""
    rgb: Optional[np.ndarray]
    """(H, W, 3) uint8, or None in the simulator's fast mode."""
    depth_m: np.ndarray
    """(H, W) float32 stereo depth (m), 0 = invalid."""
    sim_truth: Optional[SimTruth] = None
    """Simulator only."""

    @property
    def height(self) -> int:
        return int(self.depth_m.shape[0])

    @property
    def width(self) -> int:
        return int(self.depth_m.shape[1])


@dataclass
class ImuSample:
    """One IMU sample in the FLU body frame."""

    t: float
    """Sample time (s)."""
    accel_B: np.ndarray
    """(3,) specific force (m/s²)."""
    gyro_B: np.ndarray
    """(3,) angular rate (rad/s)."""
