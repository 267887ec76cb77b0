"""Monocular relative-disparity interface (for depth completion) and the simulated backend."""

from nova.depth.base import RelativeDisparity
from nova.depth.simulated import SimulatedRelativeDisparity

__all__ = ["RelativeDisparity", "SimulatedRelativeDisparity"]
