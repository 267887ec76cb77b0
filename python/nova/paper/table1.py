"""`nova paper table1`: the four whole missions on each seed, NOVA's median and range beside the paper's Table I.

    nova paper table1 --seeds 0,1,2 --fast --out paper_t1

The missions are flown exactly as ``nova sim --scenario NAME --seed S [--fast]`` flies them (same runner, world,
stack configuration and simulator settings), so a cell's per-seed values are those runs' metrics.json fields;
docs/paper.md defines each column and says where it differs from the paper's.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, Dict, List, Mapping, Optional, Sequence

from nova.paper.data import TABLE_I, TABLE_I_COLUMNS, TABLE_I_SOURCE
from nova.paper.tables import Run, fly, markdown_table, summarise

__all__ = ["MISSIONS", "goals", "run_table1", "table1_markdown"]

MISSIONS = ("urban-maze", "forest-trail", "building-transition", "elevated-tracking")
"""Table I's row order (NOVA's scenario names)."""

DISTANCE_BAND_M = (8.2, 10.0)
"""The paper's mean distances over the four missions (Table I; the issue's goal band)."""


def run_table1(seeds: Sequence[int], run: Run, missions: Sequence[str] = MISSIONS) -> Dict[str, Dict[int, dict]]:
    """{mission: {seed: metrics}}: each mission flown on each seed (``run.out``: DIR/s<seed>/<mission>/, the
    layout ``python -m nova.sim.campaign DIR`` reads)."""
    from nova.config import load_config
    from nova.sim.runner import make_mission_world

    bad = [m for m in missions if m not in MISSIONS]
    if bad:
        raise ValueError(f"unknown mission(s) {', '.join(bad)}; Table I has {', '.join(MISSIONS)}")
    config = run.config if run.config is not None else load_config(None)
    runs: Dict[str, Dict[int, dict]] = {m: {} for m in missions}
    for seed in seeds:
        for name in missions:
            world, mission_config = make_mission_world(name, seed=seed, render=not run.fast, config=config,
                                                       render_rgb=run.render_rgb)
            out_dir = None if run.out is None else Path(run.out) / f"s{seed}" / name
            runs[name][seed] = fly(world, mission_config, seed, run, f"{name} seed {seed}", out_dir)
    return runs


def goals(runs: Mapping[str, Mapping[int, Mapping[str, float]]]) -> Dict[str, Dict[str, Any]]:
    """Issue 20's goals per mission, over all seeds: {mission: {goal: {"met": runs meeting it, "runs": n, "worst":
    the worst run's value}}}. NaN (not measured) fails."""
    lo_band, hi_band = DISTANCE_BAND_M
    out: Dict[str, Dict[str, Any]] = {}
    for mission, by_seed in runs.items():
        ref = TABLE_I[mission]
        ms = list(by_seed.values())
        d_safe = ms[0]["d_safe_m"]
        # (name, the run's value, whether it meets the goal, the worst of the values); NaN compares False
        checks = (
            ("collision-free", lambda m: m["collisions"], lambda v: v == 0, max),
            (f"distance min ≥ d_safe {d_safe:g} m", lambda m: m["distance_m_min"], lambda v: v >= d_safe, min),
            (f"distance mean in {lo_band}–{hi_band} m", lambda m: m["distance_m_mean"],
             lambda v: lo_band <= v <= hi_band, lambda vs: max(vs, key=lambda v: max(lo_band - v, v - hi_band))),
            (f"detections ≥ paper's {ref['detection_pct']} %", lambda m: 100.0 * m["target_detection_rate"],
             lambda v: v >= ref["detection_pct"], min),
            (f"pitch max ≤ paper's {ref['pitch_deg_max']}°", lambda m: m["pitch_deg_max"],
             lambda v: v <= ref["pitch_deg_max"], max),
        )
        out[mission] = {}
        for name, value, ok, worst in checks:
            vals = [float(value(m)) for m in ms]
            fin = [v for v in vals if math.isfinite(v)]
            out[mission][name] = {"met": sum(1 for v in vals if ok(v)), "runs": len(vals),
                                  "worst": worst(fin) if len(fin) == len(vals) else None}  # None: a run without it
    return out


def table1_json(runs: Mapping[str, Mapping[int, dict]], command: str) -> Dict[str, Any]:
    """The machine-readable table: per mission and column the per-seed values, median and range, and the paper's."""
    return {"table": "I", "command": command, "source": TABLE_I_SOURCE,
            "columns": [{"key": c.key, "header": c.header, "metrics_field": c.field, "scale": c.scale}
                        for c in TABLE_I_COLUMNS],
            "missions": summarise(runs, TABLE_I_COLUMNS, TABLE_I), "goals": goals(runs)}


def table1_markdown(data: Mapping[str, Any]) -> str:
    """The Markdown table (two rows per mission: NOVA's, the paper's) and the goals below it."""
    missions = data["missions"]
    text = markdown_table(missions, TABLE_I_COLUMNS, ["mission"], {m: [m] for m in missions},
                          "paper, one real flight")
    lines: List[str] = ["", f"Paper: {data['source']}. Goals (issue 20), runs meeting each:"]
    for mission, g in data["goals"].items():
        lines.append(f"- {mission}: " + "; ".join(
            f"{name}: {v['met']}/{v['runs']} (worst " + ("n/a" if v["worst"] is None else f"{v['worst']:.2f}") + ")"
            for name, v in g.items()))
    return text + "\n".join(lines) + "\n"


def write_outputs(out: Optional[Path], data: Mapping[str, Any], markdown: str, stem: str) -> None:
    """DIR/<stem>.json and DIR/<stem>.md."""
    if out is None:
        return
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / f"{stem}.json").write_text(json.dumps(data, indent=2) + "\n")
    (out / f"{stem}.md").write_text(markdown)
