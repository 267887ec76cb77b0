"""Argument checks shared by nova.runtime's settings and models: errors name the field and what was expected."""

from __future__ import annotations

import math

__all__ = ["finite_number", "positive_fields"]


def finite_number(x, name: str) -> float:
    """x as a float; TypeError for a non-number (bool included), ValueError for NaN / ±inf."""
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        raise TypeError(f"{name} must be a number, got {type(x).__name__}")
    v = float(x)
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {v}")
    return v


def positive_fields(obj, names) -> None:
    """Each named attribute of obj is a finite number > 0 (errors say ``Class.field``)."""
    for name in names:
        label = f"{type(obj).__name__}.{name}"
        if finite_number(getattr(obj, name), label) <= 0:
            raise ValueError(f"{label} must be > 0, got {getattr(obj, name)}")
