"""`nova bench kernels`: the native perception kernels against their numpy references on 640×480 inputs.

The scene is synthetic but shaped like a D455 frame: a ground plane, a back wall, a box-shaped target of
120×240 px, a thin pole in front of it, 5 % holes and 1 % speckles; the relative disparity is a distorted, noisy
monotonic function of the true inverse depth (what a monocular network gives). Times are medians over many calls in
one process, Python call overhead and argument conversion included.
"""

from __future__ import annotations

import argparse
import json
import statistics
from typing import Dict

import numpy as np

from nova.bench import timeit_us

NAME = "kernels"
HELP = "time the perception kernels (histogram depth, depth completion, collision points) against numpy"

WIDTH, HEIGHT = 640, 480
TARGET_BOX = (330.0, 250.0, 120.0, 240.0)  # (cx, cy, w, h) px


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--repeats", type=int, default=300, help="timed calls of each native kernel")
    parser.add_argument("--numpy-repeats", type=int, default=15, help="timed calls of each numpy reference")
    parser.add_argument("--seed", type=int, default=0)


def scene(seed: int = 0):
    """(stereo depth (H, W) float32 m, relative disparity (H, W) float32, true depth) of a synthetic frame."""
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:HEIGHT, 0:WIDTH].astype(np.float64)
    fy, cy = 430.9, 246.9
    depth = np.full((HEIGHT, WIDTH), 12.0)                    # back wall
    below = y > cy + 5
    depth[below] = np.minimum(12.0, 1.2 * fy / (y[below] - cy))  # ground plane, camera 1.2 m high
    cx_, cy_, w, h = TARGET_BOX
    tgt = (np.abs(x - cx_) < w / 2) & (np.abs(y - cy_) < h / 2)
    depth[tgt] = 6.0 + 0.002 * (x[tgt] - cx_)                 # slightly slanted target
    depth[(np.abs(x - 300) < 3) & (y > 80)] = 3.0             # thin pole in front
    true = depth.copy()
    stereo = depth * (1.0 + 0.01 * rng.standard_normal(depth.shape))
    stereo[rng.random(depth.shape) < 0.05] = 0.0              # holes
    spk = rng.random(depth.shape) < 0.01
    stereo[spk] = rng.uniform(0.5, 15.0, spk.sum())           # speckles
    inv = 1.0 / true
    rel = 0.8 * inv + 0.5 * inv**2 + 0.01 + 0.002 * rng.standard_normal(inv.shape)
    return stereo.astype(np.float32), rel.astype(np.float32), true.astype(np.float32)


def measure(repeats: int = 300, numpy_repeats: int = 15, seed: int = 0) -> Dict[str, Dict[str, float]]:
    from nova._core import perception as P
    from nova.config import NovaConfig
    from nova.perception import camera_models, collision_selector_from_config, depth_completion_from_config
    from nova.perception import reference as R

    cfg = NovaConfig()  # its defaults are the kernels' own (the numpy references use the same)
    stereo, rel, true = scene(seed)
    K, E = camera_models(cfg)
    q_TB, p_T, v_C = np.array([1.0, 0, 0, 0]), np.array([-8.0, 0.0, 1.5]), np.array([0.3, 0.1, 2.0])

    def median(fn, n):
        return statistics.median(timeit_us(fn, repeats=n, warmup=min(10, n)))

    out: Dict[str, Dict[str, float]] = {}
    out["histogram_depth"] = {
        "native_us": median(lambda: P.histogram_depth(stereo, TARGET_BOX), repeats),
        "numpy_us": median(lambda: R.histogram_depth(stereo, TARGET_BOX), max(numpy_repeats, 50)),
    }
    dc = depth_completion_from_config(cfg.perception, cfg.camera)
    ref = R.DepthCompletionReference(K.fx, cfg.camera.baseline_m)
    out["depth_completion"] = {
        "native_us": median(lambda: dc.complete(stereo, rel), repeats),
        "numpy_us": median(lambda: ref.complete(stereo, rel), numpy_repeats),
    }
    sel = collision_selector_from_config(cfg)
    out["collision_points"] = {
        "native_us": median(lambda: sel.select(true, v_C, q_TB, p_T), repeats),
        "numpy_us": median(lambda: R.collision_points(true, v_C, K.fx, K.fy, K.cx, K.cy, E.q_BC, E.t_BC, q_TB, p_T),
                           numpy_repeats),
    }
    return out


def run(args: argparse.Namespace) -> int:
    res = measure(args.repeats, args.numpy_repeats, args.seed)
    if args.json:
        print(json.dumps(res, indent=2))
        return 0
    print(f"perception kernels, {WIDTH}x{HEIGHT}, box {int(TARGET_BOX[2])}x{int(TARGET_BOX[3])} px (median µs)")
    print(f"{'kernel':<18} {'native_us':>10} {'numpy_us':>11} {'ratio':>8}")
    for name, r in res.items():
        print(f"{name:<18} {r['native_us']:>10.1f} {r['numpy_us']:>11.1f} {r['numpy_us'] / r['native_us']:>7.1f}x")
    return 0
