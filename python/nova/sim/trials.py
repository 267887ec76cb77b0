"""One obstacle at a time: a straight 260 m forest trail with a single trunk or branch where the forest's margins are
thinnest, flown by the whole stack (issue 24).

    python -m nova.sim.trials tree --seed 0 --out trial_tree
    python -m nova.sim.trials branch --z 4.5 --seed 0 --out trial_branch
    python -m nova.sim.trials none --corridor velocity --out trial_empty

Each run prints the metrics that matter here (collisions, the drone centre's smallest distance to an obstacle
surface, the speed when abreast of the obstacle) and, when the drone came closer than the CBF radius, writes the
post-mortem into ``--out``. The tests in tests/python/test_sim_obstacle_pass.py fly the same worlds.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, List, Optional, Sequence

import numpy as np

from nova.config import CameraConfig, ExtrinsicsConfig, NovaConfig, parse_overrides
from nova.sim.config import SimConfig
from nova.sim.runner import MissionResult, run_mission
from nova.sim.world import World
from nova.sim.world.missions import BARK, TARGET_Z_REF, Mission
from nova.sim.world.path import Trajectory, curvature_path
from nova.sim.world.primitives import PrimitiveBuilder

__all__ = ["TRAIL_M", "OBSTACLE_S_M", "TrialResult", "trail_world", "tree_beside", "branch_across", "fly_past"]

TRAIL_M = 260.0
OBSTACLE_S_M = 120.0
"""Along the trail: the target has been at full speed for ≈ 50 m there."""
D_SAFE_M = 8.0


def trail_world(v_max_mps: float, vertical_offset_m: float,
                add_obstacles: Callable[[PrimitiveBuilder], None]) -> World:
    """A straight trail along +x from the origin (the target accelerates at 2.5 m/s² to v_max_mps), in fast mode;
    ``add_obstacles(builder)`` places what the drone must pass."""
    if not v_max_mps > 0:
        raise ValueError(f"v_max_mps must be > 0, got {v_max_mps}")
    xy, hd, kap = curvature_path((0.0, 0.0), 0.0, [(TRAIL_M, 0.0)], smooth_m=20.0)
    traj = Trajectory(xy, hd, kap, v_max=v_max_mps, a_lat=2.5, a_long=2.5, z_ref=TARGET_Z_REF)
    b = PrimitiveBuilder()
    add_obstacles(b)
    mission = Mission("forest-trail", D_SAFE_M, vertical_offset_m, traj, b.build(),
                      ground_rgba=(0.3, 0.36, 0.2, 1.0))
    return World(mission, 0, False, CameraConfig(), ExtrinsicsConfig())


def tree_beside(gap_m: float = 1.5, radius_m: float = 0.3) -> Callable[[PrimitiveBuilder], None]:
    """A 14 m trunk at OBSTACLE_S_M whose surface stands gap_m to the left of the trail's centre line."""
    def add(b: PrimitiveBuilder) -> None:
        b.cylinder(OBSTACLE_S_M, gap_m + radius_m, radius_m, 0.0, 14.0, BARK, category="tree")
    return add


def branch_across(z_m: float, trunk_y_m: float = 4.0, tip_y_m: float = -0.5) -> Callable[[PrimitiveBuilder], None]:
    """A 0.14 m thick branch at height z_m from a trunk trunk_y_m to the left, reaching tip_y_m (past the centre
    line when negative)."""
    if not trunk_y_m > tip_y_m:
        raise ValueError(f"the trunk ({trunk_y_m} m) must lie left of the branch's tip ({tip_y_m} m)")

    def add(b: PrimitiveBuilder) -> None:
        b.cylinder(OBSTACLE_S_M, trunk_y_m + 0.3, 0.3, 0.0, 12.0, BARK, category="tree")
        length = trunk_y_m - tip_y_m
        b.box((OBSTACLE_S_M, 0.5 * (trunk_y_m + tip_y_m), z_m), (0.5 * length, 0.07, 0.07), -0.5 * np.pi, BARK,
              category="branch", thin=True)
    return add


CORNER_S_M = 30.0
"""The corner trial's turn starts here (a left turn of radius CORNER_R_M, then 40 m north)."""
CORNER_R_M = 5.0


def corner_world(gap_m: float, v_max_mps: float = 6.0, low_texture: bool = True) -> World:
    """The urban maze's corner, alone: 30 m east, a 90° left turn of radius 5 m, 40 m north, the target at
    v_max_mps (the maze's 6 m/s) and the drone 6 m behind it; a two-high container (12.2 × 2.44 × 5.2 m) fills the
    inside of the turn with its corner gap_m from the target's path at the turn's middle. The camera looks at the
    target, which is round the corner: the container's corner leaves the view before the drone passes it.
    low_texture: the container is grey and plain (stereo matches little on it, as the maze's grey containers); False
    paints it like the maze's coloured ones."""
    if not v_max_mps > 0:
        raise ValueError(f"v_max_mps must be > 0, got {v_max_mps}")
    if not 0 < gap_m < CORNER_R_M:
        raise ValueError(f"gap_m must lie in (0, {CORNER_R_M}) m, got {gap_m}")
    R = CORNER_R_M
    xy, hd, kap = curvature_path((0.0, 0.0), 0.0, [(CORNER_S_M, 0.0), (0.5 * np.pi * R, 1.0 / R), (40.0, 0.0)],
                                 smooth_m=4.0)
    traj = Trajectory(xy, hd, kap, v_max=v_max_mps, a_lat=2.5, a_long=1.5, z_ref=TARGET_Z_REF)
    # The path's point at the turn's middle, and the corner gap_m inside it towards the turn's centre.
    centre = np.array([CORNER_S_M, R])
    d = np.array([np.sqrt(0.5), -np.sqrt(0.5)])
    corner = centre + (R - gap_m) * d
    hx, hy, hz = 6.1, 1.22, 2.6
    b = PrimitiveBuilder()
    b.box((corner[0] - hx, corner[1] + hy, hz), (hx, hy, hz), 0.0, (0.5, 0.5, 0.5, 1.0), category="container",
          low_texture=low_texture)
    mission = Mission("urban-maze", 6.0, 0.0, traj, b.build(), ground_rgba=(0.4, 0.4, 0.4, 1.0))
    return World(mission, 0, False, CameraConfig(), ExtrinsicsConfig())


@dataclass
class TrialResult:
    result: MissionResult
    centre_distance_m: float
    """The drone centre's smallest distance to an obstacle surface (the quantity the CBF constrains)."""
    speed_abreast_mps: float
    """The drone's speed when it passed x = OBSTACLE_S_M."""


def fly_past(world: World, seed: int, config: Optional[NovaConfig] = None, recorder=None,
             sim: SimConfig = SimConfig(), corner: bool = False) -> TrialResult:
    """Fly until the drone is 15 m past the obstacle (or the mission's end); ``corner``: the corner world's turn
    (15 m north of its end)."""
    if corner:
        stop = lambda t, plant: float(plant.state.p_W[1]) > CORNER_R_M + 15.0  # noqa: E731
    else:
        stop = lambda t, plant: float(plant.state.p_W[0]) > OBSTACLE_S_M + 15.0  # noqa: E731
    res = run_mission(world, seed=seed, duration_s=world.default_duration_s, config=config, sim=sim, stop=stop,
                      recorder=recorder)
    p = np.asarray(res.log["p_W"])
    # Abreast: x = OBSTACLE_S_M on the trail; in the corner, halfway through the turn (y = R / 2, monotone there).
    i = int(np.searchsorted(p[:, 1], CORNER_R_M / 2)) if corner else int(np.searchsorted(p[:, 0], OBSTACLE_S_M))
    if i >= p.shape[0]:
        raise RuntimeError(f"the drone never reached the obstacle (it stopped at {np.round(p[-1], 1).tolist()} m)")
    speed = float(np.linalg.norm(np.asarray(res.log["v_W"])[i]))
    return TrialResult(res, res.metrics["min_clearance_m"] + sim.plant.drone_radius_m, speed)


def main(argv: Optional[Sequence[str]] = None) -> int:
    p = argparse.ArgumentParser(prog="python -m nova.sim.trials", description=__doc__.split("\n\n")[0])
    p.add_argument("obstacle", choices=("tree", "branch", "none", "corner"))
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--speed-kmh", type=float, default=None, help="target top speed (tree 61.2, else 54)")
    p.add_argument("--offset", type=float, default=None, help="vertical offset of the drone (tree 0, else 2.5 m)")
    p.add_argument("--z", type=float, default=4.5, help="branch height (m)")
    p.add_argument("--gap", type=float, default=None,
                   help="tree: trunk surface beside the trail's centre line (1.5 m); corner: the container's corner "
                        "inside the target's path (2.0 m)")
    p.add_argument("--textured", action="store_true",
                   help="corner: paint the container like the maze's coloured ones (stereo matches on it; the "
                        "default is the grey, low-texture one)")
    p.add_argument("--corridor", choices=("optical_axis", "velocity", "plan"), default=None)
    p.add_argument("--q", type=float, default=None, help="corridor cross-section Q_x = Q_y (m)")
    p.add_argument("--k", type=int, default=None, help="points kept by the TTC selector")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="a configuration value, e.g. pipeline.obstacle_memory_s=0.5 (repeatable)")
    p.add_argument("--out", type=Path, default=None, help="write the post-mortem here when there are events")
    p.add_argument("--trace", action="store_true",
                   help="every 0.5 s: speed, the NMPC's points (count, nearest), its largest slack, the goal's angle "
                        "from the line of sight (the trail goal), the velocity filter's horizontal std and the std the "
                        "trail's gate read (control.reference.trail_std_direction)")
    p.add_argument("--points", action="store_true",
                   help="every control tick whose NMPC got a point: the points (m, T), their height above the ground "
                        "estimate, the largest slack")
    a = p.parse_args(argv)
    if a.seed < 0:
        p.error(f"--seed must be ≥ 0, got {a.seed}")
    if a.speed_kmh is not None and not a.speed_kmh > 0:
        p.error(f"--speed-kmh must be > 0, got {a.speed_kmh}")
    tree = a.obstacle == "tree"
    speed = a.speed_kmh if a.speed_kmh is not None else (61.2 if tree else 54.0)
    offset = a.offset if a.offset is not None else (0.0 if tree else 2.5)
    corner = a.obstacle == "corner"
    gap = a.gap if a.gap is not None else (2.0 if corner else 1.5)
    add = {"tree": tree_beside(gap), "branch": branch_across(a.z), "none": lambda b: None,
           "corner": None}[a.obstacle]
    ob = {}
    if a.corridor is not None:
        ob["corridor"] = a.corridor
    if a.q is not None:
        ob["robot_qx_m"] = ob["robot_qy_m"] = a.q
    if a.k is not None:
        ob["k"] = a.k
    tree_cfg: dict = {"perception": {"obstacles": ob}}
    try:
        config = NovaConfig(**parse_overrides(a.overrides, tree_cfg))
    except (ValueError, TypeError) as e:
        p.error(" ".join(str(e).split()))
    recorder = None
    if a.out is not None or a.trace or a.points:
        from nova.sim.postmortem import FlightRecorder

        recorder = FlightRecorder()
    try:
        world = corner_world(gap, low_texture=not a.textured) if corner else trail_world(speed / 3.6, offset, add)
    except ValueError as e:
        p.error(str(e))
    tr = fly_past(world, a.seed, config, recorder, corner=corner)
    m = tr.result.metrics
    out: List[str] = [f"{k} {m[k]:.3f}" for k in ("collisions", "min_clearance_m", "distance_m_min",
                                                   "speed_kmh_max", "detection_rate")]
    print(json.dumps({"obstacle": a.obstacle, "seed": a.seed, "centre_distance_m": round(tr.centre_distance_m, 3),
                      "speed_abreast_kmh": round(3.6 * tr.speed_abreast_mps, 1),
                      "cbf_radius_m": config.control.nmpc.cbf_radius_m}))
    print(", ".join(out))
    if a.trace:
        _trace(recorder)
    if a.points:
        for line in points_trace(recorder.control):
            print(line)
    if a.out is not None:
        from nova.sim.postmortem import write_postmortem

        for line in write_postmortem(recorder, a.out):
            print(line)
    return 0


def points_trace(control: Sequence[dict]) -> List[str]:
    """One line per control tick whose NMPC received obstacle points (``FlightRecorder.control``): the time, the
    count, the largest CBF slack, and each point in T (m) with its height above the ground estimate (m; "–"
    without one)."""
    lines = []
    for k in control:
        n = k["nmpc"]
        pts = np.zeros((0, 3)) if n is None else np.asarray(n["obstacles_T"], dtype=float).reshape(-1, 3)
        if not len(pts):
            continue
        gz = n.get("ground_z_T")
        above = ["–" if gz is None else f"{z - float(gz):.2f}" for z in pts[:, 2]]
        where = ", ".join(f"({x:.2f}, {y:.2f}, {z:.2f}) up {u}" for (x, y, z), u in zip(pts, above))
        lines.append(f"t {k['t']:6.2f} s  points {len(pts):2d}  max slack {n['max_slack']:8.2f}  {where}")
    return lines


def _trace(recorder) -> None:
    for k in recorder.control[::25]:
        n = k["nmpc"]
        if n is None:
            continue
        rel = np.asarray(n["obstacles_T"]).reshape(-1, 3) - np.asarray(n["p_T"])
        nearest = float(np.linalg.norm(rel, axis=1).min()) if len(rel) else float("inf")
        print(f"t {k['t']:6.2f} s  speed {np.linalg.norm(k['v_W']):5.1f} m/s  points {len(rel):2d}  nearest "
              f"{nearest:6.2f} m  max slack {n['max_slack']:8.2f}  distance to the target {np.linalg.norm(n['p_T']):5.2f} m"
              f"  goal angle {math.degrees(n.get('goal_angle_rad', 0.0)):5.1f}°  v_W std {k.get('v_W_std', math.nan):4.2f} m/s"
              f" (the trail gate's {k.get('goal_std', math.nan):4.2f})")


if __name__ == "__main__":
    sys.exit(main())
