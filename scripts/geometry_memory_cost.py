"""The geometry memory's cost per frame (docs/control.md, "Geometry memory"): the native cell pass and the numpy
memory's steps on a 640 × 480 depth frame of uniform 2–14 m noise (272 cells within 15 m), a memory of a few hundred
points, a plan of 11 nodes. Means over 250 frames after 50 of warm-up, in ms.

    PYTHONPATH=python python scripts/geometry_memory_cost.py
"""

from __future__ import annotations

import time

import numpy as np

from nova.config import GeometryMemoryConfig, NovaConfig
from nova.pipeline.camera import CameraGeometry
from nova.pipeline.messages import ObstacleScope
from nova.pipeline.native import NativeKernels
from nova.pipeline.obstacles import GeometryMemory


def main() -> None:
    cfg = NovaConfig()
    cam = CameraGeometry(cfg)
    mem = GeometryMemory(GeometryMemoryConfig(enabled=True), cam, cfg.control.nmpc.cbf_radius_m)
    rng = np.random.default_rng(0)
    depth = rng.uniform(2.0, 14.0, (cfg.camera.height, cfg.camera.width)).astype(np.float32)
    q, p = np.array([1.0, 0.0, 0.0, 0.0]), np.array([-6.0, 0.0, 0.0])
    kernels = NativeKernels(cfg)
    scope = ObstacleScope(path_T=None, path_radius_m=0.0, exclude_radius_m=2.5, min_z_T=-1.0)
    path = np.vstack([p, p + np.outer(np.arange(11) * 0.2, [5.0, 0.0, 0.0])])
    steps = ("cells (native)", "advance", "seen-through", "insert", "hand-over")
    total = dict.fromkeys(steps, 0.0)
    n_cells = 0
    for i in range(300):
        t = [time.perf_counter()]
        cells = kernels.geometry_points(depth, p, q, scope)
        t.append(time.perf_counter())
        mem.advance(i / 30.0, np.array([-0.5, 0.0, 0.0]), 0.05)
        t.append(time.perf_counter())
        mem.carve(depth, q, p, np.zeros(3))
        t.append(time.perf_counter())
        mem.insert(cells + rng.normal(0.0, 0.05, cells.shape), p)
        t.append(time.perf_counter())
        mem.select(path, 6, np.zeros((0, 3)))
        t.append(time.perf_counter())
        if i >= 50:
            for k, a, b in zip(steps, t[:-1], t[1:]):
                total[k] += (b - a) / 250.0
            n_cells = len(cells)
    print(f"{n_cells} cells per frame, {len(mem)} points remembered; ms per frame:")
    for k in steps:
        print(f"  {k:<15} {1e3 * total[k]:.2f}")
    print(f"  {'total':<15} {1e3 * sum(total.values()):.2f}")


if __name__ == "__main__":
    main()
