"""The detector a configuration asks for (``perception.detector.backend``)."""

from __future__ import annotations

import math
import os
from typing import Any, Optional

from nova.config.perception import DetectorConfig

__all__ = ["neural_detector", "prompt_backend", "prompt_detector", "SHIPPED_TARGET_CLASSES", "with_detector",
           "with_prompt"]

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


def prompt_backend(config) -> str:
    """``perception.prompt.backend`` with 'auto' resolved: 'onnx' (the shipped whole-frame twin) when the crop
    detector is NOVA's shipped network, else 'detector' (the crop detector itself on the whole frame)."""
    p, d = config.perception.prompt, config.perception.detector
    if p.backend != "auto":
        return p.backend
    return "onnx" if d.backend == "onnx" and d.model_path is None else "detector"


def prompt_detector(config) -> Optional[Any]:
    """The prompt's own whole-frame :class:`nova.detection.OnnxDetector` (backend 'onnx': ``prompt.model_path``, or
    NOVA's shipped 640×480 twin of its detector), with the crop detector's classes and threads; None for backend
    'detector' (the pipeline runs its crop detector on the whole frame). ValueError for a missing file or a model
    whose layout or classes do not fit."""
    if prompt_backend(config) == "detector":
        return None
    from nova.detection.yolo_onnx import OnnxDetector
    from nova.models import DEFAULT_DETECTOR_FULL_FRAME

    p, d = config.perception.prompt, config.perception.detector
    path = DEFAULT_DETECTOR_FULL_FRAME if p.model_path is None else os.path.expanduser(p.model_path)
    if not os.path.isfile(path):
        raise ValueError(f"perception.prompt.model_path {path!r} is not a file")
    classes = d.classes
    if classes is None and p.model_path is None and d.model_path is None:
        classes = list(SHIPPED_TARGET_CLASSES)
    return OnnxDetector(path, classes=classes, threads=d.threads)


def with_prompt(config, spec):
    """The configuration with the prompt rule of a ``--prompt`` argument: ``most-confident``, ``index:K`` (0 is the
    most confident box) or ``pixel:X,Y`` (full-image px; the smallest box holding it) (None: keep the
    configuration's); ValueError naming the forms otherwise."""
    if spec is None:
        return config
    kind, colon, arg = str(spec).partition(":")
    forms = "--prompt must be most-confident, index:K or pixel:X,Y"
    if kind == "most-confident" and not colon:
        update = {"choose": "most_confident", "pixel": None}
    elif kind == "index" and arg:
        try:
            k = int(arg)
        except ValueError:
            raise ValueError(f"{forms}: index {arg!r} is not an integer") from None
        if k < 0:
            raise ValueError(f"{forms}: index must be ≥ 0 (0 is the most confident box), got {k}")
        update = {"choose": "index", "index": k, "pixel": None}
    elif kind == "pixel" and arg:
        try:
            xy = [float(v) for v in arg.split(",")]
        except ValueError:
            raise ValueError(f"{forms}: pixel {arg!r} is not two numbers X,Y") from None
        if len(xy) != 2 or not all(math.isfinite(v) for v in xy):
            raise ValueError(f"{forms}: pixel {arg!r} must be two finite numbers X,Y")
        update = {"choose": "pixel", "pixel": xy}
    else:
        raise ValueError(f"{forms}, got {spec!r}")
    return config.updated({"perception": {"prompt": update}})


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
