"""The campaign table of the README's "Mission results": per mission, over the seeds of a campaign directory.

    for S in 0 1 2 3; do nova sim --all --fast --seed $S --duration 30 --out camp/s$S; done
    python -m nova.sim.campaign camp
    python -m nova.sim.campaign camp --readme README.md --section campaign-30s

reads ``camp/s*/<mission>/metrics.json`` and prints one Markdown row per mission (detection min / median,
collisions summed, the smallest clearance and distance, the longest loss, identity switches, the range of peak
effort, of the drone's top speed and of the real-time factor) and, below the table, every run that misses one of
the issue's goals (0 collisions, distance ≥ d_safe − 0.5, detection ≥ 95 %, no identity switch).

With ``--readme FILE --section NAME`` the same block (with the command that made it) replaces the text between
``<!-- campaign NAME -->`` and ``<!-- /campaign NAME -->`` in FILE, so the README's result tables are generated
from the run outputs and cannot drift from what was measured.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import statistics
import sys
from pathlib import Path
from typing import Dict, List, Optional, Sequence, Tuple

__all__ = ["GOALS", "PAPER_TABLE_I", "goal_misses", "goal_rates_table", "load_campaign", "replace_section",
           "summary_table", "velocity_table", "wilson_interval"]

# The seed paper's Table I (NOVA, Saviolo & Loianno, arXiv 2506.18689; ../shared/PAPER.md): one real flight per
# mission. Only the quantities NOVA measures the same way; this table's acceleration column is the gravity-free
# ‖a_W‖ (accel_mps2_max; runs before issue 20 stored it as effort_mps2_max), not the paper's control effort (the
# specific force, gravity included: nova paper table1 compares that one).
PAPER_TABLE_I = {
    "urban-maze": {"d_safe_m": 6.0, "detection_pct": 98.6, "distance_m_min": 6.2, "speed_kmh_max": 14.0},
    "forest-trail": {"d_safe_m": 8.0, "detection_pct": 94.5, "distance_m_min": 8.4, "speed_kmh_max": 53.3},
    "building-transition": {"d_safe_m": 8.0, "detection_pct": 96.2, "distance_m_min": 8.9, "speed_kmh_max": 37.6},
    "elevated-tracking": {"d_safe_m": 8.0, "detection_pct": 93.1, "distance_m_min": 8.8, "speed_kmh_max": 27.5},
}


def load_campaign(root: Path) -> Dict[str, Dict[str, dict]]:
    """{mission: {seed dir name: metrics}} from ROOT/<seed dir>/<mission>/metrics.json."""
    root = Path(root)
    if not root.is_dir():
        raise ValueError(f"campaign directory {str(root)!r} does not exist")
    runs: Dict[str, Dict[str, dict]] = {}
    for path in sorted(root.glob("*/*/metrics.json")):
        runs.setdefault(path.parent.name, {})[path.parent.parent.name] = json.loads(path.read_text())
    if not runs:
        raise ValueError(f"no */<mission>/metrics.json under {str(root)!r}")
    return runs


GOALS = {
    "collision-free": lambda m: m["collisions"] == 0,
    "distance ≥ d_safe − 0.5": lambda m: m["distance_m_min"] >= m["d_safe_m"] - 0.5,
    "detection ≥ 95 %": lambda m: m["detection_rate"] >= 0.95,
    "no identity switch": lambda m: m["identity_switches"] == 0,
}
"""The issue's goals: name → whether a run's metrics meet it (NaN fails)."""


def goal_misses(m: dict) -> List[str]:
    """The issue's goals a run misses."""
    text = {
        "collision-free": lambda: f"{m['collisions']} collision(s), min clearance {m['min_clearance_m']:.2f} m",
        "distance ≥ d_safe − 0.5": lambda: f"distance min {m['distance_m_min']:.4f} m < d_safe − 0.5",
        "detection ≥ 95 %": lambda: f"detection {100 * m['detection_rate']:.2f} % < 95 %",
        "no identity switch": lambda: f"{m['identity_switches']} identity switch(es)",
    }
    return [text[name]() for name, met in GOALS.items() if not met(m)]


def wilson_interval(failures: int, n: int, z: float = 1.959963984540054) -> Tuple[float, float]:
    """The Wilson score interval (default 95 %) of a rate observed as ``failures`` of ``n`` runs."""
    if not (isinstance(n, int) and n >= 1 and isinstance(failures, int) and 0 <= failures <= n):
        raise ValueError(f"need integers 0 ≤ failures ≤ n and n ≥ 1, got failures={failures!r}, n={n!r}")
    p = failures / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z / (1 + z * z / n) * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return max(0.0, centre - half), min(1.0, centre + half)


def goal_rates_table(runs: Dict[str, Dict[str, dict]]) -> str:
    """Per mission and goal: the runs that miss it, the failure rate and its Wilson 95 % interval."""
    lines = ["| mission | goal | failures / runs | failure rate % | Wilson 95 % interval % |",
             "|---|---|---:|---:|---|"]
    for mission, by_seed in runs.items():
        ms = list(by_seed.values())
        for name, met in GOALS.items():
            k = sum(1 for m in ms if not met(m))
            lo, hi = wilson_interval(k, len(ms))
            lines.append(f"| {mission} | {name} | {k} / {len(ms)} | {100 * k / len(ms):.1f} "
                         f"| {100 * lo:.1f}–{100 * hi:.1f} |")
    return "\n".join(lines) + "\n"


def summary_table(runs: Dict[str, Dict[str, dict]], paper: bool = False) -> str:
    """One row per mission over its seeds, the goal misses below; ``paper``: the seed paper's Table I row (one
    real flight) under each mission it reports, in the columns measured alike."""
    lines = ["| mission | d_safe | detection % (min / median) | collisions (sum) | min clearance m | distance min m "
             "| lost s (max) | ID switches | accel max m/s² (no g) | top speed km/h | RTF |",
             "|---|---:|---|---:|---:|---:|---:|---:|---|---|---:|"]
    misses = []
    for mission, by_seed in runs.items():
        ms = list(by_seed.values())
        det = [100 * m["detection_rate"] for m in ms]
        # the gravity-free figure: accel_mps2_max, or effort_mps2_max in runs before issue 20 (which had no accel)
        eff = [m["accel_mps2_max"] if "accel_mps2_max" in m else m["effort_mps2_max"] for m in ms]
        rtf = [m["realtime_factor"] for m in ms]
        top = [m.get("speed_kmh_max", float("nan")) for m in ms]
        lines.append(
            f"| {mission} | {ms[0]['d_safe_m']:g} | {min(det):.1f} / {statistics.median(det):.1f} "
            f"| {sum(m['collisions'] for m in ms)} | {min(m['min_clearance_m'] for m in ms):.2f} "
            f"| {min(m['distance_m_min'] for m in ms):.2f} | {max(m['lost_target_s'] for m in ms):.1f} "
            f"| {sum(m['identity_switches'] for m in ms)} | {min(eff):.1f}–{max(eff):.1f} "
            f"| {min(top):.1f}–{max(top):.1f} | {min(rtf):.1f}–{max(rtf):.1f} |")
        ref = PAPER_TABLE_I.get(mission) if paper else None
        if ref is not None:
            lines.append(f"| ↳ paper, Table I (one real flight) | {ref['d_safe_m']:g} | {ref['detection_pct']:.1f} "
                         f"| — | — | {ref['distance_m_min']:.2f} | — | — | — | {ref['speed_kmh_max']:.1f} | — |")
        misses += [f"{mission} {seed}: {'; '.join(goal_misses(m))}" for seed, m in by_seed.items() if goal_misses(m)]
    n = sum(len(v) for v in runs.values())
    lines.append("")
    lines.append(f"{n - len(misses)} of {n} runs meet every goal" + (":" if misses else "."))
    lines += [f"- {x}" for x in misses]
    return "\n".join(lines) + "\n"


def velocity_table(root: Path) -> str:
    """Per mission: the world-velocity filter's horizontal error and its honesty, from each run's profile.json
    (``diagnostics``: ``v_W_rmse_mps``, ``v_W_horizontal_error_max_mps``, ``v_W_beyond_2std_frac``, the share of
    the logged time its horizontal error passed twice its own horizontal std, at most e⁻² = 13.5 % on average for a
    consistent estimate). Runs without them (made before these diagnostics) are left out."""
    rows: Dict[str, List[dict]] = {}
    for path in sorted(Path(root).glob("*/*/profile.json")):
        d = json.loads(path.read_text()).get("diagnostics", {})
        if "v_W_beyond_2std_frac" in d and "v_W_rmse_mps" in d:
            rows.setdefault(path.parent.name, []).append(d)
    if not rows:
        raise ValueError(f"no */<mission>/profile.json with the world-velocity diagnostics under {str(root)!r}")
    lines = ["| mission | runs | v_W horizontal RMSE m/s (median / max) | horizontal error max m/s (median / max) "
             "| time beyond 2 std % (mean / max) |", "|---|---:|---|---|---|"]
    for mission, ds in rows.items():
        rmse = [math.hypot(*d["v_W_rmse_mps"][:2]) for d in ds]
        emax = [d["v_W_horizontal_error_max_mps"] for d in ds]
        beyond = [100 * d["v_W_beyond_2std_frac"] for d in ds]
        lines.append(f"| {mission} | {len(ds)} | {statistics.median(rmse):.2f} / {max(rmse):.2f} "
                     f"| {statistics.median(emax):.2f} / {max(emax):.2f} "
                     f"| {statistics.fmean(beyond):.1f} / {max(beyond):.1f} |")
    return "\n".join(lines) + "\n"


def replace_section(text: str, section: str, block: str) -> str:
    """TEXT with the lines between ``<!-- campaign SECTION -->`` and ``<!-- /campaign SECTION -->`` set to BLOCK."""
    begin, end = f"<!-- campaign {section} -->", f"<!-- /campaign {section} -->"
    pattern = re.compile(re.escape(begin) + r"\n.*?" + re.escape(end), re.S)
    if len(pattern.findall(text)) != 1:
        raise ValueError(f"expected one {begin} … {end} block, found {len(pattern.findall(text))}")
    return pattern.sub(lambda _: f"{begin}\n{block.rstrip()}\n{end}", text)


def main(argv: Optional[Sequence[str]] = None) -> int:
    p = argparse.ArgumentParser(prog="python -m nova.sim.campaign", description=__doc__.splitlines()[0])
    p.add_argument("root", type=Path, help="campaign directory: ROOT/<seed dir>/<mission>/metrics.json")
    p.add_argument("--readme", type=Path, help="write the table into this Markdown file (with --section)")
    p.add_argument("--section", help="the name of the marked block to replace in --readme")
    p.add_argument("--paper", action="store_true", help="add the seed paper's Table I row under each mission")
    p.add_argument("--rates", action="store_true", help="add each goal's failure rate with its Wilson 95 % interval")
    p.add_argument("--velocity", action="store_true",
                   help="add the world-velocity filter's error and honesty per mission (from profile.json)")
    args = p.parse_args(argv)
    if (args.readme is None) != (args.section is None):
        p.error("--readme and --section go together")
    try:
        runs = load_campaign(args.root)
        table = summary_table(runs, paper=args.paper)
        if args.rates:
            table += "\n" + goal_rates_table(runs)
        if args.velocity:
            table += "\n" + velocity_table(args.root)
        if args.readme is None:
            sys.stdout.write(table)
            return 0
        seeds = sorted({seed for by_seed in runs.values() for seed in by_seed})
        flags = (" --paper" if args.paper else "") + (" --rates" if args.rates else "") \
            + (" --velocity" if args.velocity else "")
        block = (f"Generated by `python -m nova.sim.campaign {args.root} --readme {args.readme} --section "
                 f"{args.section}{flags}` from {sum(len(v) for v in runs.values())} runs (seed directories "
                 f"{', '.join(seeds)}):\n\n{table}")
        args.readme.write_text(replace_section(args.readme.read_text(), args.section, block))
    except (OSError, ValueError) as exc:
        p.error(str(exc))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
