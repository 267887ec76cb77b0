"""`nova paper table2`: the indoor–outdoor repeatability course (:mod:`nova.paper.course`), flown forward and in
reverse once per seed (default seeds 0,1: forward twice, reverse twice, as the paper), each trial beside the
paper's Table II row of the same number.

    nova paper table2 --seeds 0,1 --fast --out paper_t2
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Dict, List, Mapping, Optional, Sequence

from nova.paper.course import DIRECTIONS, LAYOUTS, course_name, course_world
from nova.paper.data import TABLE_II, TABLE_II_COLUMNS, TABLE_II_SOURCE
from nova.paper.tables import Run, fly, markdown_table

__all__ = ["GOALS", "run_table2", "table2_json", "table2_markdown", "table2_summary"]

GOALS = (
    ("relative velocity mean ≤ 0.2 m/s", "rel_speed_mps_mean", lambda v: v <= 0.2),
    ("relative velocity max ≤ 0.5 m/s", "rel_speed_mps_max", lambda v: v <= 0.5),
    ("distance min ≥ 8.6 m", "distance_m_min", lambda v: v >= 8.6),
)
"""Issue 20's Table II goals (the paper's worst trial): name, metrics field, test (NaN fails)."""


def run_table2(seeds: Sequence[int], run: Run, layout: str = LAYOUTS[0]) -> List[Dict[str, Any]]:
    """The trials in the paper's order (every seed forward, then every seed in reverse): [{"trial", "direction",
    "seed", "metrics"}]; ``run.out``: DIR/s<seed>/<course_name(layout, direction)>/."""
    from nova.config import load_config

    if layout not in LAYOUTS:
        raise ValueError(f"--layout must be one of {', '.join(LAYOUTS)}, got {layout!r}")
    config = run.config if run.config is not None else load_config(None)
    trials = []
    for direction in DIRECTIONS:
        for seed in seeds:
            name = course_name(layout, direction)
            world = course_world(direction, seed, render=not run.fast, config=config, layout=layout,
                                 render_rgb=run.render_rgb)
            out_dir = None if run.out is None else Path(run.out) / f"s{seed}" / name
            m = fly(world, config, seed, run, f"{name} seed {seed}", out_dir)
            trials.append({"trial": len(trials) + 1, "direction": direction, "seed": seed, "metrics": m})
    return trials


def table2_json(trials: Sequence[Mapping[str, Any]], command: str, layout: str = LAYOUTS[0]) -> Dict[str, Any]:
    """Per trial: the Table II columns measured on NOVA, the paper's trial beside it (the k-th trial of a direction
    beside the paper's k-th trial of that direction; none past the paper's two per direction), the goals; the
    collisions and detections too, since a trial is only comparable when it tracked."""
    paper_by_dir = {d: [(trial, values) for trial, direction, values in TABLE_II if direction == d]
                    for d in DIRECTIONS}
    seen = {d: 0 for d in DIRECTIONS}
    rows = []
    for t in trials:
        m = t["metrics"]
        k = seen[t["direction"]]
        seen[t["direction"]] += 1
        ref = paper_by_dir[t["direction"]][k] if k < len(paper_by_dir[t["direction"]]) else (None, {})
        rows.append({"trial": t["trial"], "direction": t["direction"], "seed": t["seed"],
                     "nova": {c.key: _finite_or_none(float(m[c.field]) * c.scale) for c in TABLE_II_COLUMNS},
                     "paper": dict(ref[1]), "paper_trial": ref[0],
                     "collisions": int(m["collisions"]), "target_detection_rate": float(m["target_detection_rate"]),
                     "goals": {name: bool(ok(float(m[field]))) for name, field, ok in GOALS}})
    return {"table": "II", "command": command, "source": TABLE_II_SOURCE, "layout": layout,
            "course": course_name(layout, "forward").rsplit("-", 1)[0],
            "columns": [{"key": c.key, "header": c.header, "metrics_field": c.field} for c in TABLE_II_COLUMNS],
            "trials": rows}


def _finite_or_none(v: float) -> Optional[float]:
    return v if math.isfinite(v) else None


def table2_summary(data: Mapping[str, Any]) -> Dict[str, Any]:
    """The trials as :func:`nova.paper.tables.summarise` rows (one seed each), keyed by trial number."""
    def stat(v: Optional[float]) -> Dict[str, Any]:
        return {"median": v, "min": v, "max": v, "values": [v]}

    return {str(r["trial"]): {"seeds": [r["seed"]], "paper": r["paper"],
                              "nova": {k: stat(v) for k, v in r["nova"].items()}} for r in data["trials"]}


def table2_markdown(data: Mapping[str, Any]) -> str:
    """Two rows per trial (NOVA's, the paper's trial beside it) and the goals below."""
    trials = data["trials"]
    summary = table2_summary(data)
    first = {str(r["trial"]): [str(r["trial"]), r["direction"]] for r in trials}
    text = markdown_table(summary, TABLE_II_COLUMNS, ["trial", "direction"], first, "paper")
    lines = text.rstrip("\n").splitlines()[:2]
    body = text.rstrip("\n").splitlines()[2:]
    for i, r in enumerate(trials):  # name the seed and the paper's trial in the source cells
        lines.append(body[2 * i].replace("NOVA, 1 seed", f"NOVA, seed {r['seed']}", 1))
        label = f"paper, trial {r['paper_trial']}" if r["paper_trial"] is not None else "paper (no such trial)"
        lines.append(body[2 * i + 1].replace("| paper |", f"| {label} |", 1))
    out = "\n".join(lines) + "\n\n" + f"Paper: {data['source']}. Goals (issue 20), per trial:\n"
    for r in trials:
        met = "; ".join(f"{name} {'met' if ok else 'MISSED'}" for name, ok in r["goals"].items())
        out += (f"- trial {r['trial']} ({r['direction']}, seed {r['seed']}): {met}; collisions {r['collisions']}, "
                f"detections {100 * r['target_detection_rate']:.1f} %\n")
    return out
