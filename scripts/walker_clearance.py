"""A crossing decoy's mission, its clearance split in two (docs/simulation.md, "Whole missions with a degraded
motor, a crossing decoy"): the drone's smallest distance to the walking mannequin and to the static scene (surface
to the drone's body), and when, for a mission flown with the campaigns' ``decoy-crossing`` fault until 6 s after
its onset.

    python scripts/walker_clearance.py building-transition 42 [--config F]
"""

from __future__ import annotations

import argparse

import numpy as np

from nova.campaigns.faults import activate, crossing_walks, parse_faults
from nova.config import load_config
from nova.sim.config import SimConfig
from nova.sim.runner import make_mission_world, run_mission
from nova.sim.world import mission_duration_s


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("scenario")
    p.add_argument("seed", type=int)
    p.add_argument("--config", default=None, help="YAML configuration of the stack")
    a = p.parse_args()
    faults = parse_faults("decoy-crossing")
    world, config = make_mission_world(
        a.scenario, seed=a.seed, render=False, render_rgb=False, config=load_config(a.config),
        walking_decoys=lambda m: crossing_walks(activate(faults, a.seed, mission_duration_s(m)), m))
    onset = activate(faults, a.seed, world.default_duration_s)[0].onset_s
    r = run_mission(world, seed=a.seed, duration_s=onset + 6.0, config=config)
    radius = SimConfig().plant.drone_radius_m
    t, p_W, v_W = (np.asarray(r.log[k]) for k in ("t", "p_W", "v_W"))
    prims, walk = world._walkers[-1]
    walker = np.array([prims.distance(p - np.array([*walk.offset(tt), 0.0])).min() for tt, p in zip(t, p_W)]) - radius
    static = np.array([world._clear_scene.clearance(p) for p in p_W]) - radius
    i, j = int(walker.argmin()), int(static.argmin())
    print(f"onset {onset:.2f} s")
    print(f"walker: {walker[i]:.2f} m at onset {t[i] - onset:+.2f} s, drone at {np.linalg.norm(v_W[i]):.1f} m/s")
    print(f"static scene: {static[j]:.2f} m at onset {t[j] - onset:+.2f} s")
    print(f"metrics.json min_clearance_m: {r.metrics['min_clearance_m']:.2f} m")


if __name__ == "__main__":
    main()
