"""Walking decoys (``nova.sim.world.DecoyWalk``) and the campaigns' ``decoy-crossing`` fault that places one: the
camera sees it where it is, the clearance counts it where it is, and the fault puts its crossing between the target
and a drone following at d_safe."""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("nova._core")

from nova.campaigns.faults import activate, crossing_walks, parse_faults  # noqa: E402
from nova.sim.world import DecoyWalk, make_world  # noqa: E402
from nova.sim.world.missions import Mission  # noqa: E402

T_CROSS = 6.0


def _yaw_q(yaw):
    return np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])


def _crossing_world(render=False, seed=0, spec="decoy-crossing:onset_frac=0.1/0.1:side=1"):
    """urban-maze with one crossing decoy whose onset is T_CROSS (0.1 × the 60 s run)."""
    faults = parse_faults(spec)
    holder = {}

    def walks(mission: Mission):
        holder["active"] = activate(faults, seed, 60.0)
        return crossing_walks(holder["active"], mission)

    return make_world("urban-maze", seed=seed, render=render, walking_decoys=walks), holder["active"][0]


def _drone_pose(world, t, behind_m):
    st = world.target_state(t)
    heading = np.array([math.cos(st.yaw), math.sin(st.yaw), 0.0])
    p = np.asarray(st.p_W) - behind_m * heading
    p[2] = 1.6
    return p, _yaw_q(st.yaw)


def _label_column(frame, label):
    cols = np.nonzero(frame.sim_truth.seg == label)[1]
    return float(cols.mean()) if cols.size else None


def test_a_decoy_walk_stands_walks_and_stands():
    w = DecoyWalk(start_xy=(1.0, 2.0), v_xy=(0.0, -1.5), t_start=2.0, t_end=4.0)
    assert w.offset(0.0) == (0.0, 0.0) and w.offset(3.0) == (0.0, -1.5) and w.offset(9.0) == (0.0, -3.0)
    with pytest.raises(ValueError, match="ends before it starts"):
        DecoyWalk((0.0, 0.0), (1.0, 0.0), 3.0, 2.0)
    with pytest.raises(ValueError, match="finite"):
        DecoyWalk((0.0, float("nan")), (1.0, 0.0), 0.0, 2.0)
    with pytest.raises(TypeError, match="DecoyWalk"):
        make_world("urban-maze", render=False, walking_decoys=[(1.0, 2.0)])


def test_the_crossing_is_between_the_target_and_a_drone_following_at_d_safe():
    world, active = _crossing_world()
    walk = world.decoy_walks[-1]
    st = world.target_state(T_CROSS)
    heading = np.array([math.cos(st.yaw), math.sin(st.yaw)])
    at_cross = np.asarray(walk.start_xy) + walk.offset(T_CROSS)
    target_xy = np.asarray(st.p_W[:2])
    drone_xy = target_xy - world.d_safe_m * heading
    # on the segment drone → target, at its middle (lead 0.5)
    assert np.allclose(at_cross, 0.5 * (target_xy + drone_xy), atol=1e-9)
    assert np.allclose(active.detail["crossing_xy"], at_cross, atol=1e-3) and active.detail["side"] == 1
    start = np.asarray(walk.start_xy) - at_cross
    assert np.linalg.norm(start) == pytest.approx(4.0) and heading[0] * start[1] - heading[1] * start[0] > 0  # 4 m to the left
    assert walk.t_end - walk.t_start == pytest.approx(2 * 4.0 / 1.5)
    sides = {crossing_walks(activate(parse_faults("decoy-crossing"), s, 60.0),
                            make_world("urban-maze", seed=0, render=False).mission)[0].v_xy[1] > 0
             for s in range(8)}
    assert sides == {True, False}  # side 0: drawn per seed


@pytest.mark.parametrize("render", [False, True])
def test_the_camera_sees_the_decoy_where_it_walks(render):
    world, _ = _crossing_world(render=render)
    label = 1 + len(world.decoy_parts)  # the last decoy is the walker
    p, q = _drone_pose(world, T_CROSS, world.d_safe_m)  # one pose, the decoy's motion alone
    cols = [_label_column(world.observe(t, p, q), label) for t in (T_CROSS - 0.6, T_CROSS, T_CROSS + 0.6)]
    assert None not in cols, cols
    cx = world.camera.cx
    # it starts on the left (smaller u), is in the middle at the crossing, and is on the right after it
    assert cols[0] < cx - 60 and abs(cols[1] - cx) < 40 and cols[2] > cx + 60, cols


def test_the_clearance_counts_the_decoy_where_it_is():
    world, _ = _crossing_world()
    walk = world.decoy_walks[-1]
    at_cross = np.asarray(walk.start_xy) + walk.offset(T_CROSS)
    chest = np.array([at_cross[0], at_cross[1], 1.2])
    assert world.clearance(chest, T_CROSS) < 0  # inside the mannequin when it crosses
    assert world.clearance(chest, walk.t_start) > 1.0  # it was 4 m aside before
    with pytest.raises(ValueError, match="needs the time"):
        world.clearance(chest)
    plain = make_world("urban-maze", seed=0, render=False)
    assert plain.clearance(chest) == plain.clearance(chest, T_CROSS)  # a world without walkers: t is not needed
