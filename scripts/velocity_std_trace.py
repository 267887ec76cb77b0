"""The world-velocity filter's horizontal std beside its true error, once a second (docs/estimation.md, "The IMU's
own bias prior"), and the std the trail goal's gate read (the larger eigenvalue by default, across the trail's
bearing with trail_std_direction: across) with the goal's angle from the line of sight (docs/control.md, "The gates
that turn the goal"): fast mode, ideal sensing unless --sensing.

    PYTHONPATH=python python scripts/velocity_std_trace.py urban-maze 402 [--config F] [--to 15]
"""

from __future__ import annotations

import argparse

import numpy as np

from nova.config import load_config
from nova.sim.config import SimConfig
from nova.sim.runner import make_mission_world, run_mission
from nova.sim.cli import sensing_config
from nova.sim.postmortem import FlightRecorder


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("scenario")
    p.add_argument("seed", type=int)
    p.add_argument("--config", default=None)
    p.add_argument("--sensing", default="ideal")
    p.add_argument("--to", type=float, default=15.0, help="simulated seconds")
    a = p.parse_args()
    world, cfg = make_mission_world(a.scenario, seed=a.seed, render=False, config=load_config(a.config))
    rec = FlightRecorder()
    res = run_mission(world, seed=a.seed, duration_s=a.to, config=cfg,
                      sim=SimConfig(render=False, sensing=sensing_config(a.sensing)), recorder=rec)
    ticks = [c for c in rec.control if c["nmpc"] is not None]
    t_tick = np.array([c["t"] for c in ticks])
    t, log = np.asarray(res.log["t"]), res.log
    err = np.asarray(log["v_W_est"]) - np.asarray(log["v_W"])
    std = np.asarray(log["v_W_std_est"])
    print("t s   horizontal std m/s   |error| horizontal m/s   error x, y, z m/s   gate's std m/s   goal angle deg")
    for tt in np.arange(1.0, a.to + 1e-9, 1.0):
        i = min(int(np.searchsorted(t, tt)), len(t) - 1)
        e = err[i]
        gate, angle = float("nan"), float("nan")
        if len(t_tick):
            k = min(int(np.searchsorted(t_tick, tt)), len(t_tick) - 1)
            gate, angle = ticks[k]["goal_std"], np.degrees(ticks[k]["nmpc"]["goal_angle_rad"])
        print(f"{t[i]:4.0f}  {std[i]:18.2f}  {np.hypot(e[0], e[1]):22.2f}   {str(np.round(e, 2).tolist()):22s}"
              f"  {gate:14.2f}  {angle:14.1f}")


if __name__ == "__main__":
    main()
