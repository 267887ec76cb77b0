"""`nova campaign run`: a Monte-Carlo campaign of simulated missions (Ray tasks or a process pool), then its table."""

from __future__ import annotations

import argparse
import csv
import json
import os
import sys
from pathlib import Path

__all__ = ["add_parser", "run"]

SCENARIOS = ("urban-maze", "forest-trail", "building-transition", "elevated-tracking")


def add_parser(subparsers) -> argparse.ArgumentParser:
    from nova.campaigns.faults import FAULTS
    from nova.sim.config import PlantConfig

    p = subparsers.add_parser("campaign", help="Monte-Carlo campaigns of simulated missions, with faults")
    sub = p.add_subparsers(dest="campaign_cmd", required=True, metavar="ACTION")
    r = sub.add_parser("run", help="fly a mission over seeds (resumable) and write the campaign table",
                       description="One run per seed, each writing OUT/s<seed>/<scenario>/ as `nova sim` does; "
                                   "finished runs are skipped. Then OUT/summary.md (the campaign table and each "
                                   "goal's failure rate with its Wilson 95 %% interval) and OUT/runs.csv.")
    r.add_argument("--scenario", required=True, choices=SCENARIOS + ("all",), help="mission to fly (all: the four)")
    r.add_argument("--seeds", required=True, metavar="A-B", help="seeds: A-B (inclusive), A or A,B,…")
    r.add_argument("--fast", action="store_true", help="no rendering: geometry-only depth and segmentation")
    r.add_argument("--duration", type=float, default=None, metavar="SECONDS",
                   help="simulated seconds (default: the mission's length)")
    r.add_argument("--config", default=None, help="YAML configuration of the stack")
    r.add_argument("--plant", choices=tuple(PlantConfig.PROFILES), default=None, metavar="PROFILE",
                   help="plant profile: " + ", ".join(PlantConfig.PROFILES) + " (default: nominal)")
    r.add_argument("--sensing", default="ideal", metavar="PROFILE|FILE",
                   help="the simulated sensors, as nova sim --sensing (default: ideal)")
    r.add_argument("--sim-ukf", action="append", default=[], metavar="KEY=VALUE",
                   help="an entry of the simulator's tuned UKF noise changed, as nova sim --sim-ukf (repeatable)")
    r.add_argument("--faults", default="", metavar="SPEC",
                   help="faults NAME[:key=value…],… (docs/simulation.md, \"Campaigns and faults\"): "
                        + ", ".join(FAULTS))
    r.add_argument("--out", required=True, metavar="DIR", help="campaign directory")
    r.add_argument("--workers", type=int, default=2, help="parallel runs (default 2)")
    r.add_argument("--backend", choices=("ray", "local"), default="ray",
                   help="ray: one Ray task per run (needs the [campaign] extra); local: a process pool")
    r.add_argument("--ray-address", default=None, metavar="ADDRESS",
                   help="an existing Ray cluster (default: start a local Ray, shut it down at the end)")
    r.set_defaults(func=run)
    return p


def _check_campaign_file(out: Path, params: dict) -> None:
    """OUT/campaign.json holds the parameters a campaign directory was started with; resuming it with others
    would mix two campaigns in one table."""
    path = out / "campaign.json"
    if path.is_file():
        old = json.loads(path.read_text())
        diff = {k: (old.get(k), v) for k, v in params.items() if old.get(k) != v}
        if diff:
            what = ", ".join(f"{k}: {a!r} there, {b!r} now" for k, (a, b) in diff.items())
            raise ValueError(f"{out} holds a campaign with other parameters ({what}); use another --out")
    out.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(params, indent=2) + "\n")


DISTRIBUTIONS = (("distance_m_min", "distance min (m)"), ("min_clearance_m", "clearance min (m)"),
                 ("lost_target_s", "target lost (s)"))
"""The metrics whose distributions OUT/distributions.png shows, one panel each."""


def write_distributions(out: Path, runs: dict, title: str) -> Path:
    """OUT/distributions.png: per metric of :data:`DISTRIBUTIONS`, every run as a dot per mission (seeds jittered
    vertically), with d_safe and the zero clearance (below it: a collision) marked. Needs matplotlib (the sim
    extra)."""
    import matplotlib
    import numpy as np

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    missions = sorted(runs)
    fig, axes = plt.subplots(1, len(DISTRIBUTIONS), figsize=(4.2 * len(DISTRIBUTIONS), 0.6 + 0.55 * len(missions)),
                             squeeze=False)
    rng = np.random.default_rng(0)  # the vertical jitter only
    for ax, (key, label) in zip(axes[0], DISTRIBUTIONS):
        for row, mission in enumerate(missions):
            vals = np.array([float(m[key]) for m in runs[mission].values() if m.get(key) is not None], dtype=float)
            ax.plot(vals, row + rng.uniform(-0.18, 0.18, vals.size), "o", ms=4, alpha=0.7)
            if key == "distance_m_min":
                d_safe = [float(m["d_safe_m"]) for m in runs[mission].values() if "d_safe_m" in m]
                if d_safe:
                    ax.plot([d_safe[0]] * 2, [row - 0.35, row + 0.35], "k--", lw=1)
        if key == "min_clearance_m":
            ax.axvline(0.0, color="tab:red", lw=1)  # below: a collision
        ax.set_yticks(range(len(missions)), missions if ax is axes[0][0] else [""] * len(missions))
        ax.set_ylim(-0.6, len(missions) - 0.4)
        ax.set_xlabel(label)
        ax.grid(alpha=0.3)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    path = out / "distributions.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def write_outputs(out: Path, command: str) -> str:
    """OUT/summary.md (table + goal rates), OUT/runs.csv (every run's metrics) and OUT/distributions.png (when
    matplotlib is installed); returns the summary."""
    from nova.sim.campaign import goal_misses, goal_rates_table, load_campaign, summary_table

    runs = load_campaign(out)
    n = sum(len(v) for v in runs.values())
    text = (f"Generated by `{command}` from {n} runs:\n\n{summary_table(runs)}\n{goal_rates_table(runs)}")
    failed = [(mission, seed) for mission, by_seed in runs.items() for seed, m in by_seed.items() if goal_misses(m)]
    if failed:
        text += "\nFly a failed run again alone:\n" + "".join(
            f"- `{json.loads((out / seed / mission / 'campaign_run.json').read_text())['command']}`\n"
            for mission, seed in failed if (out / seed / mission / "campaign_run.json").is_file())
    (out / "summary.md").write_text(text)
    rows = [{"mission": mission, "seed_dir": seed, **m} for mission, by_seed in runs.items()
            for seed, m in by_seed.items()]
    with open(out / "runs.csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    try:
        write_distributions(out, runs, command)
    except ImportError:  # matplotlib is the sim extra's; the table and the summary do not need it
        pass
    return text


def _command(args: argparse.Namespace) -> str:
    """The command line of a campaign (its backend and workers left out: they do not change the results)."""
    parts = ["nova campaign run", f"--scenario {args.scenario}", f"--seeds {args.seeds}"]
    parts += ["--fast"] if args.fast else []
    parts += [f"--duration {args.duration:g}"] if args.duration is not None else []
    parts += [f"--config {args.config}"] if args.config else []
    parts += [f"--plant {args.plant}"] if args.plant else []
    parts += [f"--sensing {args.sensing}"] if args.sensing != "ideal" else []
    parts += [f"--sim-ukf {item}" for item in args.sim_ukf]
    parts += [f"--faults {args.faults}"] if args.faults else []
    return " ".join(parts + [f"--out {args.out}"])


def run(args: argparse.Namespace) -> int:
    from nova.campaigns.faults import parse_faults
    from nova.campaigns.runs import RunSpec, parse_seeds, run_campaign

    os.environ.setdefault("MUJOCO_GL", "egl")
    if args.duration is not None and not args.duration > 0:
        raise ValueError(f"--duration must be > 0 s, got {args.duration}")
    seeds = parse_seeds(args.seeds)
    parse_faults(args.faults)
    scenarios = SCENARIOS if args.scenario == "all" else (args.scenario,)
    out = Path(args.out)
    params = {"fast": args.fast, "duration_s": args.duration, "config": args.config, "plant": args.plant,
              "faults": args.faults}
    if args.sensing != "ideal":  # (campaign.json files from before the sensing profiles stay resumable)
        params["sensing"] = args.sensing
    if args.sim_ukf:  # (and those from before --sim-ukf)
        params["sim_ukf"] = list(args.sim_ukf)
    from nova.sim.cli import sensing_config
    from nova.sim.config import SimConfig, parse_sim_ukf_noise

    sensing_config(args.sensing)  # a bad profile or file fails here, not in every run
    SimConfig(ukf_noise=parse_sim_ukf_noise(args.sim_ukf))  # and a bad --sim-ukf
    _check_campaign_file(out, params)
    specs = [RunSpec(scenario=name, seed=s, out=str(out), fast=args.fast, duration_s=args.duration,
                     config=args.config, plant=args.plant, faults=args.faults, sensing=args.sensing,
                     sim_ukf=tuple(args.sim_ukf))
             for s in seeds for name in scenarios]
    try:
        done = run_campaign(specs, backend=args.backend, workers=args.workers, ray_address=args.ray_address)
    except KeyboardInterrupt:
        print("nova campaign: interrupted; finished runs are kept, run the same command again to resume",
              file=sys.stderr)
        return 130
    errors = [r for r in done["results"] if "error" in r]
    for r in errors:
        print(f"s{r['seed']} {r['scenario']} raised:\n{r['error']}", file=sys.stderr)
    if len(errors) < len(specs):
        print(write_outputs(out, _command(args)), end="")
    return 1 if errors else 0
