"""Model files shipped inside the wheel (NOVA's own weights; see MODEL_CARD.md beside them)."""

import os

__all__ = ["DEFAULT_DEPTH", "DEFAULT_DETECTOR", "DEFAULT_DETECTOR_FULL_FRAME", "MODELS_DIR"]

MODELS_DIR = os.path.dirname(os.path.abspath(__file__))
DEFAULT_DETECTOR = os.path.join(MODELS_DIR, "nova_det_320x256.onnx")
"""NOVA's detector (classes person, vehicle) at the zoom crop's 320×256 input."""
DEFAULT_DETECTOR_FULL_FRAME = os.path.join(MODELS_DIR, "nova_det_320x256_640x480.onnx")
"""The same weights exported at 640×480 (whole-frame runs, e.g. the first box)."""
DEFAULT_DEPTH = os.path.join(MODELS_DIR, "nova_depth_160x120.onnx")
"""NOVA's relative-disparity network (160×120 input, `nova depth train`; MODEL_CARD.md)."""
