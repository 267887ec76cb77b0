"""The obstacle points the NMPC received during a whole mission, relative to the drone, at a fixed interval.

    python scripts/obstacle_trace.py --scenario urban-maze --seed 306 --config plan.yaml --from 25 --to 40

Each line: time, the drone's speed over the ground, its distance to the target, its true height and its estimated
height above the ground estimate (under the target), the NMPC's largest CBF slack, the number of points (and how many
the plan gate left out) and the first four (m, T axes, relative to the drone's estimated position). Fast mode. A
diagnosis aid for issues 23 and 24 (docs/simulation.md, "Plan corridor and plan gate").
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Optional, Sequence

import numpy as np
import yaml

from nova.config import NovaConfig
from nova.sim.postmortem import FlightRecorder
from nova.sim.runner import make_mission_world, run_mission
from nova.sim.world import MISSIONS


def main(argv: Optional[Sequence[str]] = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--scenario", required=True, choices=sorted(MISSIONS))
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--config", type=Path, default=None)
    p.add_argument("--from", dest="t0", type=float, default=0.0, help="first time printed (s)")
    p.add_argument("--to", dest="t1", type=float, default=60.0, help="last time printed; the run ends there (s)")
    p.add_argument("--every", type=float, default=1.0, help="interval between lines (s)")
    a = p.parse_args(argv)
    if not (0 <= a.t0 < a.t1 and a.every > 0):
        p.error("need 0 <= --from < --to and --every > 0")
    cfg = NovaConfig(**(yaml.safe_load(a.config.read_text()) or {})) if a.config else NovaConfig()
    world, cfg = make_mission_world(a.scenario, a.seed, render=False, config=cfg)
    rec = FlightRecorder()
    run_mission(world, seed=a.seed, config=cfg, recorder=rec, duration_s=a.t1 + 0.1)
    next_t = a.t0
    for k in rec.control:
        if k["t"] + 1e-9 < next_t or k["t"] > a.t1:
            continue
        next_t += a.every
        n = k["nmpc"]
        if n is None:
            print(f"t {k['t']:6.2f} {k.get('mode', '')}")
            continue
        rel = np.asarray(n["obstacles_T"]).reshape(-1, 3) - np.asarray(n["p_T"])
        gz = n.get("ground_z_T")
        above = "   –" if gz is None else f"{float(n['p_T'][2]) - float(gz):4.1f}"
        print(f"t {k['t']:6.2f}  speed {np.linalg.norm(k['v_W']):5.1f} m/s  to the target {np.linalg.norm(n['p_T']):5.2f}"
              f" m  height {float(k['p_W'][2]):4.1f} (est. above ground {above}) m  slack {n['max_slack']:7.1f}"
              f"  points {len(rel):2d} (gated {n.get('gated', 0)}) {np.round(rel[:4], 1).tolist()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
