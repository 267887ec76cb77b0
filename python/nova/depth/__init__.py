"""Monocular relative-disparity interface (for depth completion), the simulated backend and the ONNX network
backend."""

from nova.depth.base import RelativeDisparity
from nova.depth.factory import depth_network, with_depth
from nova.depth.onnx import OnnxRelativeDisparity
from nova.depth.simulated import SimulatedRelativeDisparity

__all__ = ["OnnxRelativeDisparity", "RelativeDisparity", "SimulatedRelativeDisparity", "depth_network", "with_depth"]
