"""Argument checks shared by nova.runtime's settings and models: errors name the field and what was expected."""

from __future__ import annotations

import math

import numpy as np

__all__ = ["finite_number", "finite_vector", "positive_fields"]


def finite_number(x, name: str) -> float:
    """x as a float; TypeError for a non-number (bool included), ValueError for NaN / ±inf."""
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        raise TypeError(f"{name} must be a number, got {type(x).__name__}")
    v = float(x)
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {v}")
    return v


def finite_vector(x, n: int, name: str, unit: str = "") -> np.ndarray:
    """x as n floats; ValueError naming ``name`` for anything else (another length, NaN / ±inf, not numbers)."""
    try:
        a = np.asarray(x, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        a = np.zeros(0)
    if a.shape != (n,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be {n} finite numbers{f' ({unit})' if unit else ''}, got {x!r}")
    return a


def positive_fields(obj, names) -> None:
    """Each named attribute of obj is a finite number > 0 (errors say ``Class.field``)."""
    for name in names:
        label = f"{type(obj).__name__}.{name}"
        if finite_number(getattr(obj, name), label) <= 0:
            raise ValueError(f"{label} must be > 0, got {getattr(obj, name)}")
