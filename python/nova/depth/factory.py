"""The relative-disparity network a configuration asks for (``perception.depth_network``) and the ``--depth``
argument's forms."""

from __future__ import annotations

import os
from typing import Any, Optional

from nova.config.perception import DepthNetworkConfig

__all__ = ["depth_network", "with_depth"]


def depth_network(cfg: DepthNetworkConfig) -> Optional[Any]:
    """The :class:`nova.depth.OnnxRelativeDisparity` of backend 'onnx' (NOVA's shipped network unless
    ``model_path``), None for 'none'; ValueError for 'simulated'
    (the simulator builds its stand-in, it reads the true depth) and for a model that cannot be loaded."""
    if not isinstance(cfg, DepthNetworkConfig):
        raise TypeError(f"cfg must be a DepthNetworkConfig, got {type(cfg).__name__}")
    if cfg.backend == "none":
        return None
    if cfg.backend != "onnx":
        raise ValueError(f"perception.depth_network.backend is {cfg.backend!r}: the simulated network is built by "
                         "the simulator (it reads the true depth), not here")
    from nova.depth.onnx import OnnxRelativeDisparity
    from nova.models import DEFAULT_DEPTH

    path = DEFAULT_DEPTH if cfg.model_path is None else os.path.expanduser(cfg.model_path)
    return OnnxRelativeDisparity(path, mean=cfg.mean, std=cfg.std, threads=cfg.threads)


def with_depth(config, spec):
    """The configuration with the depth network of a ``--depth`` argument: ``simulated``, ``none``, ``onnx`` (NOVA's
    shipped network) or ``onnx:PATH`` (None: keep the configuration's); ValueError naming the forms otherwise."""
    if spec is None:
        return config
    backend, colon, path = str(spec).partition(":")
    forms = "--depth must be simulated, none, onnx or onnx:PATH"
    if backend in ("simulated", "none", "onnx") and not colon:
        update = {"backend": backend, "model_path": None}
    elif backend == "onnx" and path:
        update = {"backend": "onnx", "model_path": path}
    else:
        raise ValueError(f"{forms}, got {spec!r}")
    return config.updated({"perception": {"depth_network": update}})
