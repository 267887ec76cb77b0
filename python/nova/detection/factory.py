"""The detector a configuration asks for (``perception.detector.backend``)."""

from __future__ import annotations

import os
from typing import Any

from nova.config.perception import DetectorConfig

__all__ = ["neural_detector", "SHIPPED_TARGET_CLASSES", "with_detector"]

SHIPPED_TARGET_CLASSES = ("vehicle",)
"""The shipped model's classes that can be NOVA's target (an ATV with its rider is a 'vehicle'; MODEL_CARD.md)."""


def neural_detector(cfg: DetectorConfig) -> Any:
    """The :class:`nova.detection.OnnxDetector` of ``cfg`` (backend 'onnx'): NOVA's shipped model unless
    ``cfg.model_path``, restricted to ``cfg.classes`` ('vehicle' for the shipped model). ValueError for another
    backend, a missing file, or a model whose layout or classes do not fit (OnnxDetector's own checks)."""
    if not isinstance(cfg, DetectorConfig):
        raise TypeError(f"cfg must be a DetectorConfig, got {type(cfg).__name__}")
    if cfg.backend != "onnx":
        raise ValueError(f"perception.detector.backend is {cfg.backend!r}: the simulated detector is built by the "
                         "simulator (it reads the renderer's labels), not here")
    from nova.detection.yolo_onnx import OnnxDetector
    from nova.models import DEFAULT_DETECTOR

    path = DEFAULT_DETECTOR if cfg.model_path is None else os.path.expanduser(cfg.model_path)
    if not os.path.isfile(path):
        raise ValueError(f"perception.detector.model_path {path!r} is not a file")
    classes = cfg.classes
    if classes is None and cfg.model_path is None:
        classes = list(SHIPPED_TARGET_CLASSES)
    return OnnxDetector(path, classes=classes, threads=cfg.threads)


def with_detector(config, spec):
    """The configuration with the detector of a ``--detector`` argument, ``simulated``, ``onnx`` (the shipped
    model) or ``onnx:PATH`` (None: keep the configuration's); ValueError naming the forms otherwise."""
    if spec is None:
        return config
    backend, colon, path = str(spec).partition(":")
    if backend not in ("simulated", "onnx") or (backend == "simulated" and path):
        raise ValueError(f"--detector must be simulated, onnx or onnx:PATH, got {spec!r}")
    if backend == "onnx" and colon and not path:
        raise ValueError(f"--detector onnx:PATH needs a path after the colon, got {spec!r}")
    return config.updated({"perception": {"detector": {"backend": backend, "model_path": path or None}}})
