"""`nova bench world`: cost of observing the simulated world (fast ray casting vs MuJoCo rendering) per frame.

A thin entry point to :mod:`nova.sim.world.bench` (needs the `sim` extra).
"""

from __future__ import annotations

import argparse
import json

NAME = "world"
HELP = "ms per simulated camera frame per mission: native fast mode and MuJoCo rendering (needs .[sim])"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--frames", type=int, default=60, help="frames per scenario (default 60)")
    parser.add_argument("--no-render", action="store_true", help="fast mode only")
    parser.add_argument("--numpy", action="store_true", help="fast mode through the numpy reference")


def run(args: argparse.Namespace) -> int:
    if args.frames < 1:
        raise ValueError(f"--frames must be >= 1, got {args.frames}")
    from nova.sim.world import bench as world_bench

    if not args.json:
        argv = ["--frames", str(args.frames)] + (["--no-render"] if args.no_render else [])
        return world_bench.main(argv + (["--numpy"] if args.numpy else []))
    import os

    from nova.sim.world import SCENARIOS

    os.environ.setdefault("MUJOCO_GL", "egl")
    render = not args.no_render
    if render:
        from nova.sim.world.render import egl_available

        render = egl_available()[0]
    rows = world_bench.bench(SCENARIOS, args.frames, render, 1.0, True, args.numpy)
    print(json.dumps({r["scenario"]: {k: v for k, v in r.items() if k != "scenario"} for r in rows}, indent=2))
    return 0
