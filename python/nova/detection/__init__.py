"""Detector interface (what the zoom crop is fed to), the simulated detector and the ONNX (YOLO-layout) one."""

from nova.detection.base import Detection, Detector, validate_crop
from nova.detection.factory import neural_detector
from nova.detection.simulated import SimulatedDetector, SimulatedDetectorSettings
from nova.detection.yolo_onnx import OnnxDetector

__all__ = ["Detection", "Detector", "OnnxDetector", "neural_detector", "SimulatedDetector", "SimulatedDetectorSettings", "validate_crop"]
