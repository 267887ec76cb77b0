"""Issue 24: the whole stack (fast-mode simulator, perception, UKF, NMPC with its CBFs) flies a straight forest
trail at speed past one obstacle placed where the forest's margins are thinnest, and keeps the distance the CBF
promises.

The CBF constrains the drone's centre to stay ``control.nmpc.cbf_radius_m`` from every obstacle point; the
mission's ``min_clearance_m`` subtracts the 0.2 m body, so the assertions add it back.
"""

from __future__ import annotations

import numpy as np
import pytest

from nova.config import CameraConfig, ExtrinsicsConfig, NovaConfig
from nova.sim.config import SimConfig
from nova.sim.runner import run_mission
from nova.sim.world import World
from nova.sim.world.missions import BARK, TARGET_Z_REF, Mission
from nova.sim.world.path import Trajectory, curvature_path
from nova.sim.world.primitives import PrimitiveBuilder

D_SAFE_M = 8.0
PATH_M = 260.0
OBSTACLE_S_M = 120.0  # along the trail: the target has been at full speed for ≈ 50 m there


def _trail_world(v_max_mps: float, vertical_offset_m: float, add_obstacle) -> World:
    """A straight trail along +x from the origin; `add_obstacle(builder)` places what the drone must pass."""
    xy, hd, kap = curvature_path((0.0, 0.0), 0.0, [(PATH_M, 0.0)], smooth_m=20.0)
    traj = Trajectory(xy, hd, kap, v_max=v_max_mps, a_lat=2.5, a_long=2.5, z_ref=TARGET_Z_REF)
    b = PrimitiveBuilder()
    add_obstacle(b)
    mission = Mission("forest-trail", D_SAFE_M, vertical_offset_m, traj, b.build(),
                      ground_rgba=(0.3, 0.36, 0.2, 1.0))
    return World(mission, 0, False, CameraConfig(), ExtrinsicsConfig())


def _fly_past(world: World, seed: int):
    """Fly until the drone is 15 m past the obstacle (or the target has stopped)."""
    def past(t, plant) -> bool:
        return float(plant.state.p_W[0]) > OBSTACLE_S_M + 15.0

    return run_mission(world, seed=seed, duration_s=world.default_duration_s, stop=past)


def _abreast(res, x_m: float):
    """The log row where the drone passes x = x_m."""
    p = np.asarray(res.log["p_W"])
    i = int(np.searchsorted(p[:, 0], x_m))
    assert i < p.shape[0], "the drone never reached the obstacle"
    return i


@pytest.mark.parametrize("seed", [0, 1])
def test_a_tree_beside_the_trail_at_60_kmh_keeps_the_cbf_radius(seed):
    # The trunk's surface 1.5 m from the trail's centre line, on the left: the drone's own tracking error and the
    # NMPC's corner cutting are what could bring it inside the CBF radius.
    radius = 0.3
    world = _trail_world(17.0, 0.0, lambda b: b.cylinder(OBSTACLE_S_M, 1.5 + radius, radius, 0.0, 14.0, BARK,
                                                          category="tree"))
    res = _fly_past(world, seed)
    m = res.metrics
    body = SimConfig().plant.drone_radius_m
    cbf_radius = NovaConfig().control.nmpc.cbf_radius_m
    i = _abreast(res, OBSTACLE_S_M)
    speed = float(np.linalg.norm(np.asarray(res.log["v_W"])[i]))
    assert speed * 3.6 >= 57.0, f"the drone passed the tree at {speed * 3.6:.1f} km/h, not at ≈ 60"
    assert m["collisions"] == 0
    assert m["min_clearance_m"] + body >= cbf_radius, (
        f"centre {m['min_clearance_m'] + body:.2f} m from the trunk, CBF radius {cbf_radius} m")


# Issue 24, open: the TTC selector keeps only points inside the seed's corridor, a Q_x × Q_y = 0.4 × 0.2 m tube
# around the optical axis, and the camera looks down at the target 8 m ahead, so at 4–9 m a branch at the drone's
# height lies outside it. Post-mortem of seed 0 with the branch 0.6 m lower: stereo resolves it from 9.5 m, it is
# outside the corridor from 9.5 m to 1.8 m and first reaches the NMPC at 1.0 m (0.07 s before the pass). Widening the
# tube (2 × 2 m) lost the forest's target; the velocity-centred corridor fed the target's own points as obstacles
# rushing at the drone. Until the selection follows the plan, this test records the failure (strict: it must fail).
@pytest.mark.xfail(strict=True, reason="issue 24: the optical-axis corridor misses a branch at the drone's height")
@pytest.mark.parametrize("seed", [0, 1])
def test_a_branch_over_the_trail_at_the_drones_height_is_avoided(seed):
    # The target is 2.75 m tall; the drone flies 2.5 m above its reference, and its field-of-view climb lifts it to
    # 4.5–4.6 m on this trail (measured without the branch). A branch from a trunk 4 m to the left reaches 0.5 m past
    # the trail's centre line at 4.5 m.
    offset = 2.5
    z = 4.5
    trunk_y, tip_y = 4.0, -0.5

    def branch(b):
        b.cylinder(OBSTACLE_S_M, trunk_y + 0.3, 0.3, 0.0, 12.0, BARK, category="tree")
        length = trunk_y - tip_y
        b.box((OBSTACLE_S_M, 0.5 * (trunk_y + tip_y), z), (0.5 * length, 0.07, 0.07), -0.5 * np.pi, BARK,
              category="branch", thin=True)

    world = _trail_world(15.0, offset, branch)
    res = _fly_past(world, seed)
    m = res.metrics
    body = SimConfig().plant.drone_radius_m
    cbf_radius = NovaConfig().control.nmpc.cbf_radius_m
    i = _abreast(res, OBSTACLE_S_M)
    speed = float(np.linalg.norm(np.asarray(res.log["v_W"])[i]))
    assert speed * 3.6 >= 45.0, f"the drone passed the branch at {speed * 3.6:.1f} km/h"
    assert m["collisions"] == 0
    assert m["min_clearance_m"] + body >= cbf_radius, (
        f"centre {m['min_clearance_m'] + body:.2f} m from the branch, CBF radius {cbf_radius} m")
