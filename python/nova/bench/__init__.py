"""Benchmarks behind `nova bench NAME`. Each module here defines NAME, HELP, add_arguments(parser) and run(args)."""

from __future__ import annotations

import importlib
import pkgutil
from types import ModuleType
from typing import Dict


def discover() -> Dict[str, ModuleType]:
    """The benchmark modules of this package, by their NAME."""
    found: Dict[str, ModuleType] = {}
    for info in pkgutil.iter_modules(__path__):
        if info.name.startswith("_"):
            continue
        mod = importlib.import_module(f"{__name__}.{info.name}")
        if hasattr(mod, "NAME") and hasattr(mod, "run"):
            found[mod.NAME] = mod
    return dict(sorted(found.items()))


def timeit_us(fn, repeats: int = 200, warmup: int = 10) -> list:
    """Per-call wall times of `fn()` in µs (after `warmup` untimed calls)."""
    import time

    for _ in range(warmup):
        fn()
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter_ns()
        fn()
        out.append((time.perf_counter_ns() - t0) / 1e3)
    return out
