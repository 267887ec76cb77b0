"""Detector interface (what the zoom crop is fed to) and the simulated detector used until a neural one lands."""

from nova.detection.base import Detection, Detector, validate_crop
from nova.detection.simulated import SimulatedDetector, SimulatedDetectorSettings

__all__ = ["Detection", "Detector", "SimulatedDetector", "SimulatedDetectorSettings", "validate_crop"]
