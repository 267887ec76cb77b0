"""`nova paper table1 | table2`: NOVA's numbers beside the seed paper's (issue 20, docs/paper.md)."""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

__all__ = ["add_parser", "run"]


def _common(p: argparse.ArgumentParser, seeds: str) -> None:
    p.add_argument("--seeds", default=seeds, metavar="LIST",
                   help=f"seeds, comma-separated or ranges A-B (default {seeds}); runs are deterministic per seed")
    p.add_argument("--fast", action="store_true", help="the simulator's fast mode (native ray casting, no rendering)")
    p.add_argument("--duration", type=float, default=None, metavar="SECONDS",
                   help="simulated seconds per run (default: the whole mission or course); a short run is labelled "
                        "by its command, not comparable with the paper's whole flights")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the Markdown table")
    p.add_argument("--out", default=None, metavar="DIR",
                   help="write DIR/<table>.{md,json} and each run's outputs (DIR/s<seed>/<run>/metrics.json, …)")
    p.add_argument("--plots", action="store_true",
                   help="with --out: DIR/<table>.png (NOVA beside the paper, per column) and each run's PNG plots "
                        "as `nova sim` writes them")
    p.add_argument("--config", default=None, metavar="FILE", help="YAML configuration of the stack")
    p.add_argument("--no-progress", action="store_true", help="no per-run line on stderr")


def add_parser(subparsers) -> argparse.ArgumentParser:
    from nova.paper.table1 import MISSIONS

    p = subparsers.add_parser("paper", help="the seed paper's tables, NOVA's numbers beside them (docs/paper.md)",
                              description="Fly what the seed paper reports and print NOVA's figures beside the "
                                          "paper's, column by column (docs/paper.md).")
    sub = p.add_subparsers(dest="paper_table", required=True, metavar="TABLE")
    t1 = sub.add_parser("table1", help="Table I: the four whole missions per seed, median and range beside the paper",
                        description="Fly the four missions on each seed as `nova sim` does and print, per mission "
                                    "and column of the paper's Table I, NOVA's median (range over the seeds) above "
                                    "the paper's value.")
    _common(t1, "0,1,2")
    t1.add_argument("--missions", default=",".join(MISSIONS), metavar="LIST",
                    help="a subset of the missions, comma-separated (default: all four)")
    t1.set_defaults(func=run)
    t2 = sub.add_parser("table2", help="Table II: the indoor–outdoor course, forward and in reverse per seed",
                        description="Fly NOVA's indoor–outdoor course (docs/paper.md, \"Table II\"; d_safe 8 m) "
                                    "forward on every seed, then in reverse on every seed, and print each trial's "
                                    "distance mean/min and relative velocity mean/max beside the paper's trial of "
                                    "the same number.")
    _common(t2, "0,1")
    t2.add_argument("--layout", choices=("through", "corner"), default="through",
                    help="the course: straight through the hall (default) or a 90° turn inside it (docs/paper.md)")
    t2.set_defaults(func=run)
    return p


def _command(args: argparse.Namespace) -> str:
    """The command line that reproduces the table (the options that change its numbers)."""
    parts = ["nova", "paper", args.paper_table, "--seeds", args.seeds]
    if args.fast:
        parts.append("--fast")
    if args.duration is not None:
        parts += ["--duration", f"{args.duration:g}"]
    if getattr(args, "missions", None) is not None and args.paper_table == "table1":
        from nova.paper.table1 import MISSIONS

        if tuple(args.missions.split(",")) != MISSIONS:
            parts += ["--missions", args.missions]
    if getattr(args, "layout", "through") != "through":
        parts += ["--layout", args.layout]
    if args.config is not None:
        parts += ["--config", args.config]
    return " ".join(parts)


def run(args: argparse.Namespace) -> int:
    os.environ.setdefault("MUJOCO_GL", "egl")
    from nova.config import load_config
    from nova.paper.tables import Run, parse_seeds

    seeds = parse_seeds(args.seeds)
    out = None if args.out is None else Path(args.out)
    opts = Run(fast=args.fast, duration_s=args.duration, config=load_config(args.config), out=out, plots=args.plots,
               progress=not args.no_progress)
    if args.paper_table == "table1":
        from nova.paper.table1 import run_table1, table1_json, table1_markdown, write_outputs

        missions = [m.strip() for m in args.missions.split(",") if m.strip()]
        if not missions:
            raise ValueError("--missions names no mission")
        data = table1_json(run_table1(seeds, opts, missions), _command(args))
        text = table1_markdown(data)
        write_outputs(out, data, text, "table1")
        if args.plots:
            from nova.paper.data import TABLE_I_COLUMNS
            from nova.paper.tables import plot_beside

            plot_beside(data["missions"], TABLE_I_COLUMNS, out / "table1.png", data["command"])
    elif args.paper_table == "table2":
        from nova.paper.table1 import write_outputs
        from nova.paper.table2 import run_table2, table2_json, table2_markdown, table2_summary

        data = table2_json(run_table2(seeds, opts, args.layout), _command(args), args.layout)
        text = table2_markdown(data)
        write_outputs(out, data, text, "table2")
        if args.plots:
            from nova.paper.data import TABLE_II_COLUMNS
            from nova.paper.tables import plot_beside

            rows = zip(table2_summary(data).items(), data["trials"])
            summary = {f"{k} {r['direction']}": v for (k, v), r in rows}
            plot_beside(summary, TABLE_II_COLUMNS, out / "table2.png", data["command"], nova_label="NOVA (one seed)")
    else:  # pragma: no cover (argparse allows only the tables above)
        raise AssertionError(args.paper_table)
    print(json.dumps(data, indent=2) if args.json else text, end="\n" if args.json else "")
    return 0
