"""The `nova` command line: `nova config …`, `nova frames …`, `nova bench …` (and `nova sim …` once present)."""

from __future__ import annotations

import argparse
import importlib.util
import json
import sys
from typing import List, Optional

import numpy as np

from nova import bench as bench_pkg
from nova.config import ConfigError, NovaConfig, load_config


def _cmd_config(args: argparse.Namespace) -> int:
    if args.config_cmd == "show":
        cfg = load_config(args.file)
        if args.json:
            print(json.dumps(cfg.model_dump(mode="json"), indent=2))
        else:
            print(cfg.to_yaml(), end="")
        return 0
    if args.config_cmd == "check":
        try:
            NovaConfig.from_yaml(args.file)
        except ConfigError as exc:
            print(f"{args.file}: {exc}", file=sys.stderr)
            return 1
        print(f"{args.file}: ok")
        return 0
    raise AssertionError(args.config_cmd)


def _cmd_frames(args: argparse.Namespace) -> int:
    """Walk one pixel + depth through the frame chain C → B → T with the configured camera."""
    from nova._core import geometry as g
    from nova.perception import camera_models

    cfg = load_config(args.config)
    cam = cfg.camera
    K, E = camera_models(cfg)
    x, y = args.pixel
    if not (0 <= x < cam.width and 0 <= y < cam.height):
        raise ValueError(f"pixel ({x}, {y}) lies outside the {cam.width}×{cam.height} image")
    if not args.depth > 0:
        raise ValueError(f"depth must be > 0 m, got {args.depth}")
    q_TB = g.quat_normalize(args.q_TB)
    p_C = g.back_project(K, [x, y], args.depth)
    p_B = g.camera_to_body(E, p_C)
    p_T = g.robot_in_target(q_TB, p_B)
    np.set_printoptions(precision=4, suppress=True)
    print(f"pixel (x, y) = ({x}, {y}) px, depth z = {args.depth} m, q_TB = {q_TB} [w, x, y, z]")
    print(f"target in camera frame  p_C = {p_C} m   (x right, y down, z forward)")
    print(f"target in body frame    p_B = {p_B} m   (FLU)")
    print(f"robot in target frame   p_T = {p_T} m   (gravity aligned, at the target)")
    return 0


def _cmd_bench(args: argparse.Namespace) -> int:
    return args.bench_module.run(args)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="nova", description="NOVA: object-centric target following for quadrotors.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p_cfg = sub.add_parser("config", help="show or validate the stack configuration")
    cfg_sub = p_cfg.add_subparsers(dest="config_cmd", required=True, metavar="ACTION")
    p_show = cfg_sub.add_parser("show", help="print the resolved configuration (defaults, or FILE over them)")
    p_show.add_argument("--file", "-f", default=None, help="YAML file overriding the defaults")
    p_show.add_argument("--json", action="store_true", help="print JSON instead of YAML")
    p_check = cfg_sub.add_parser("check", help="validate a YAML configuration file")
    p_check.add_argument("file", help="YAML file to validate")
    p_cfg.set_defaults(func=_cmd_config)

    p_fr = sub.add_parser("frames", help="back-project a pixel + depth through camera → body → target frames")
    p_fr.add_argument("--pixel", type=float, nargs=2, default=[400.0, 200.0], metavar=("X", "Y"))
    p_fr.add_argument("--depth", type=float, default=8.0, help="depth along the optical axis (m)")
    p_fr.add_argument("--q-TB", dest="q_TB", type=float, nargs=4, default=[1.0, 0.0, 0.0, 0.0],
                      metavar=("W", "X", "Y", "Z"), help="drone attitude in the target frame")
    p_fr.add_argument("--config", default=None, help="YAML configuration file")
    p_fr.set_defaults(func=_cmd_frames)

    p_bench = sub.add_parser("bench", help="benchmarks that report numbers (see `nova bench --help`)")
    bench_sub = p_bench.add_subparsers(dest="bench_name", required=True, metavar="NAME")
    for name, mod in bench_pkg.discover().items():
        p = bench_sub.add_parser(name, help=mod.HELP)
        p.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
        mod.add_arguments(p)
        p.set_defaults(func=_cmd_bench, bench_module=mod)

    if importlib.util.find_spec("nova.sim") and importlib.util.find_spec("nova.sim.cli"):  # `nova sim`
        from nova.sim import cli as sim_cli

        sim_cli.add_parser(sub)
        from nova.sitl import cli as sitl_cli  # `nova sitl` (issue 18)

        sitl_cli.add_parser(sub)
        from nova.campaigns import cli as campaign_cli  # `nova campaign` (issue 21)

        campaign_cli.add_parser(sub)
        from nova.paper import cli as paper_cli  # `nova paper table1 | table2` (issue 20)

        paper_cli.add_parser(sub)
        from nova.paper import ablate_cli  # `nova ablate depth` (issue 20)

        ablate_cli.add_parser(sub)
    from nova.runtime import cli as run_cli  # `nova run` (issue 18)

    run_cli.add_parser(sub)
    run_cli.add_replay_parser(sub)  # `nova replay LOG`
    from nova.detection import cli as detector_cli  # `nova detector dataset | train | eval`

    detector_cli.add_parser(sub)
    from nova.depth import cli as depth_cli  # `nova depth export-dav2`

    depth_cli.add_parser(sub)
    return parser


def main(argv: Optional[List[str]] = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (ConfigError, ValueError, TypeError) as exc:
        print(f"nova: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
