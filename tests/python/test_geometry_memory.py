"""The geometry memory (issue 23, ``pipeline.geometry_memory``): what the drone saw near its plan is handed to the
NMPC after it left the view, moved with the drone's own motion estimate, with a std that grows with its age, and
dropped when it can no longer be placed."""

from __future__ import annotations

import numpy as np
import pytest

from nova.config import GeometryMemoryConfig, NovaConfig
from nova.pipeline.camera import CameraGeometry
from nova.pipeline.messages import PlannedPath
from nova.pipeline.obstacles import GeometryMemory, Obstacles, distance_to_path

CFG = NovaConfig()
CAM = CameraGeometry(CFG)
LEVEL = np.array([1.0, 0.0, 0.0, 0.0])
W, H = CFG.camera.width, CFG.camera.height


def _memory(**changes) -> GeometryMemory:
    return GeometryMemory(GeometryMemoryConfig(**changes), CAM, cbf_radius_m=1.0)


def _seen(mem: GeometryMemory, pts, t: float, p_T, w_T=np.zeros(3), v_std=0.0) -> None:
    mem.advance(t, np.asarray(w_T, dtype=float), v_std)
    mem.insert(np.asarray(pts, dtype=float), np.asarray(p_T, dtype=float))


def test_distance_to_a_polyline_and_to_a_single_point():
    path = np.array([[0.0, 0.0, 0.0], [10.0, 0.0, 0.0], [10.0, 10.0, 0.0]])
    pts = np.array([[5.0, 2.0, 0.0], [-3.0, 4.0, 0.0], [12.0, 5.0, 0.0], [10.0, 0.0, 1.0]])
    np.testing.assert_allclose(distance_to_path(pts, path), [2.0, 5.0, 2.0, 1.0])
    np.testing.assert_allclose(distance_to_path(pts, path[:1]), np.linalg.norm(pts, axis=1))
    with pytest.raises(ValueError, match="at least one point"):
        distance_to_path(pts, np.zeros((0, 3)))


def test_a_static_point_moves_at_w_and_its_std_grows_with_its_age():
    mem = _memory()
    w = np.array([-3.0, 0.0, 0.0])  # the drone flies +x at 3 m/s past a static world (target at rest)
    _seen(mem, [[-2.0, 1.5, 0.5]], 0.0, [-6.0, 0.0, 0.0])
    mem.advance(0.5, w, 0.2)
    np.testing.assert_allclose(mem.points_T, [[-3.5, 1.5, 0.5]])
    np.testing.assert_allclose(mem.std_m, [0.1])
    np.testing.assert_allclose(mem.age_s, [0.5])


@pytest.mark.parametrize("v_std, age, reason", [(0.5, 2.1, "std"), (0.01, 4.1, "age")])
def test_a_point_is_dropped_once_it_cannot_be_placed_or_is_too_old(v_std, age, reason):
    mem = _memory()  # max_position_std_m 1.0, max_age_s 4.0
    _seen(mem, [[-2.0, 1.5, 0.5]], 0.0, [-6.0, 0.0, 0.0])
    _seen(mem, [], age - 0.2, [-6.0, 0.0, 0.0], v_std=v_std)
    assert len(mem) == 1
    _seen(mem, [], age, [-6.0, 0.0, 0.0], v_std=v_std)
    assert len(mem) == 0 and mem.dropped[reason] == 1


def test_points_beyond_the_range_are_neither_stored_nor_kept():
    mem = _memory(max_range_m=10.0)
    _seen(mem, [[0.0, 0.0, 0.0], [-20.0, 0.0, 0.0]], 0.0, [-6.0, 0.0, 0.0])
    assert len(mem) == 1
    _seen(mem, [], 1.0, [-17.0, 0.0, 0.0])  # the drone flew away from it
    assert len(mem) == 0 and mem.dropped["range"] == 1


def test_the_newest_point_of_a_voxel_is_kept_and_the_frames_that_saw_it_are_counted():
    mem = _memory(voxel_m=0.25)
    _seen(mem, [[-2.02, 1.51, 0.5]], 0.0, [-6.0, 0.0, 0.0])
    _seen(mem, [[-2.01, 1.52, 0.5], [0.0, -3.0, 1.0]], 0.033, [-6.0, 0.0, 0.0])
    order = np.argsort(mem.points_T[:, 0])
    np.testing.assert_allclose(mem.points_T[order], [[-2.01, 1.52, 0.5], [0.0, -3.0, 1.0]])
    assert mem.hits[order].tolist() == [2, 1]
    # A static point keeps its voxel while the world moves in T: the third sighting, 1 m further, counts 3.
    w = np.array([-1.0, 0.0, 0.0])
    _seen(mem, [[-3.01, 1.52, 0.5]], 1.033, [-6.0, 0.0, 0.0], w_T=w)
    assert sorted(mem.hits.tolist()) == [1, 3]


def test_only_points_seen_twice_are_handed_over():
    """A cell's nearest pixel is the low tail of its depth noise, somewhere else in every frame; a wall is seen where
    it was."""
    mem = _memory()
    path = np.array([[-6.0, 0.0, 0.0], [-3.0, 0.0, 0.0]])
    _seen(mem, [[-4.0, 0.8, 0.0]], 0.0, path[0])
    assert len(mem.select(path, 6, np.zeros((0, 3)))) == 0
    _seen(mem, [[-4.0, 0.8, 0.0]], 0.033, path[0])
    np.testing.assert_allclose(mem.select(path, 6, np.zeros((0, 3))), [[-4.0, 0.8, 0.0]])


def test_the_points_nearest_the_plan_are_handed_over_spaced_and_moved_toward_the_drone_by_their_std():
    mem = _memory(spacing_m=0.75, select_margin_m=1.0)
    drone = np.array([-8.0, 0.0, 0.0])
    path = np.array([drone, [-4.0, 0.0, 0.0], [0.0, 4.0, 0.0]])  # a left turn
    wall = np.array([[-4.0, 1.0 + 0.5 * i, 0.0] for i in range(4)])  # 1.0–2.5 m beside the turn, each its voxel
    far = np.array([[-4.0, -5.0, 0.0]])  # 5 m from the path: no candidate
    taken = np.array([[-4.0, 1.05, 0.0]])  # a TTC point of this frame there already
    for k in range(2):
        _seen(mem, np.vstack([wall, far]), 0.033 * k, drone)
    got = mem.select(path, 6, taken)
    # 1.0 and 1.5 lie within 0.75 m of the TTC point, 2.5 within 0.75 m of 2.0: one point, 2.0 (0.71·2 m from the
    # path's second leg: a candidate).
    assert len(got) == 1
    np.testing.assert_allclose(got, [[-4.0, 2.0, 0.0]], atol=1e-9)
    # Known only to σ = 0.4 m, it is handed over 0.4 m nearer the drone.
    mem.advance(0.033 + 1.0, np.zeros(3), 0.4)  # 1 s after the last sighting
    got = mem.select(path, 6, taken)
    d = np.array([-4.0, 2.0, 0.0]) - drone
    np.testing.assert_allclose(got[0], np.array([-4.0, 2.0, 0.0]) - 0.4 * d / np.linalg.norm(d), atol=1e-9)
    # the ground (at or below min_z_T) and the target (within the exclusion radius of T's origin) are left out
    assert len(mem.select(path, 6, taken, min_z_T=0.0)) == 0


def _depth(value: float) -> np.ndarray:
    return np.full((H, W), value, dtype=np.float32)


@pytest.mark.parametrize("depth, kept", [(8.0, False), (5.0, True), (0.0, True)])
def test_a_point_the_camera_sees_through_is_dropped(depth, kept):
    """Level drone at (−10, 0, 0) looking along +x (T): a remembered point 5 m ahead on the axis. Depth 8 m there:
    the camera sees past it (it moved, or was placed wrong); 5 m: it is there; no depth: nothing is known."""
    mem = _memory()
    p_T = np.array([-10.0, 0.0, 0.0])
    _seen(mem, [[-5.0 + 0.061, 0.0, 0.0]], 0.0, p_T)
    mem.carve(_depth(depth), LEVEL, p_T, np.zeros(3))
    assert (len(mem) == 1) is kept
    assert mem.dropped["seen_through"] == (0 if kept else 1)


def test_a_point_out_of_view_is_kept_by_the_carving():
    mem = _memory()
    p_T = np.array([-10.0, 0.0, 0.0])
    _seen(mem, [[-10.0, 3.0, 0.0], [-12.0, 0.0, 0.0]], 0.0, p_T)  # beside and behind the drone
    mem.carve(_depth(8.0), LEVEL, p_T, np.zeros(3))
    assert len(mem) == 2


def test_a_velocity_that_is_not_a_number_forgets_everything():
    mem = _memory()
    _seen(mem, [[-2.0, 1.5, 0.5]], 0.0, [-6.0, 0.0, 0.0])
    mem.advance(0.1, np.array([np.nan, 0.0, 0.0]), 0.1)
    assert len(mem) == 0 and mem.t == 0.1
    _seen(mem, [[-2.0, 1.5, 0.5]], 0.2, [-6.0, 0.0, 0.0])
    assert np.all(np.isfinite(mem.points_T))


def test_a_post_that_left_the_view_still_reaches_the_nmpc_where_it_is():
    """The stage: a post beside the plan is seen in 10 frames while the drone flies at 4 m/s behind a target at
    6 m/s, then leaves the view (the camera follows the target round a corner). 1 s later the NMPC's points still
    hold it where it is in T (it moved at w = v_T − v_W = −6 m/s there), moved σ toward the drone."""
    on = CFG.pipeline.model_copy(update={"geometry_memory": GeometryMemoryConfig(enabled=True)})
    obs = Obstacles(on, CAM, min_speed_mps=0.3, max_points=16, ttc_points=10, cbf_radius_m=1.0)
    assert obs.geometry is not None
    post_W = np.array([12.0, 1.2, 1.0])
    v_W, v_target = np.array([4.0, 0.0, 0.0]), np.array([6.0, 0.0, 0.0])
    w = (v_W - v_target) - v_W
    dt = 1.0 / 30.0
    for k in range(40):
        t = k * dt
        target_W = np.array([8.0, 0.0, 0.0]) + v_target * t
        p_T = np.array([0.0, 0.0, 1.0]) + v_W * t - target_W
        seen = (post_W - target_W)[None] if k < 10 else np.zeros((0, 3))
        obs.remember_geometry(seen, _depth(0.0), t, p_T, LEVEL, w, v_W, 0.1, 0.0, ground_z_T=-1.0)
        tau = 0.2 * np.arange(11)
        plan = p_T + np.outer(tau, v_W - v_target) + np.outer(tau ** 2, [0.0, 0.3, 0.0])
        obs.plan(PlannedPath(t, plan, 0.2))
        obs.update(np.zeros((0, 3)), t, p_T, w, v_W, ground_z_T=-1.0)
    # The last frame (1.3 s) is 1.0 s after the post was last seen; it is handed to the NMPC.
    assert len(obs.geometry_T) == 1
    sigma = 0.1 * (39 - 9) * dt
    target_W = np.array([8.0, 0.0, 0.0]) + v_target * 39 * dt
    err = np.linalg.norm(obs.geometry_T[0] - (post_W - target_W))
    assert err == pytest.approx(sigma, abs=1e-9)  # where it is, moved σ toward the drone
    # off (the default): nothing is remembered
    off = Obstacles(CFG.pipeline, CAM, min_speed_mps=0.3, max_points=16, ttc_points=10)
    assert off.geometry is None
    off.update(np.zeros((0, 3)), 1.3, np.zeros(3), w, v_W)
    assert len(off.points_T) == 0


def test_too_few_nmpc_slots_for_the_memory_are_reported(caplog):
    on = CFG.pipeline.model_copy(update={"geometry_memory": GeometryMemoryConfig(enabled=True)})
    with caplog.at_level("WARNING", logger="nova.pipeline.obstacles"):
        Obstacles(on, CAM, min_speed_mps=0.3, max_points=10, ttc_points=10)
    assert "gets the slots the TTC points leave" in caplog.text


def test_the_memory_input_is_every_cells_nearest_point_without_the_ground_and_the_target():
    """NativeKernels.geometry_points: a wall at 5 m with a post at 3 m in one cell, seen level from (−10, 0, 0):
    one point per cell of the 17 × 17 grid, the post's cell at 3 m; with the ground at the wall's lower part left
    out (min_z_T) the cells that see only ground give none."""
    from nova.pipeline.messages import ObstacleScope
    from nova.pipeline.native import NativeKernels

    kernels = NativeKernels(CFG)
    depth = _depth(5.0)
    depth[90:100, 310:320] = 3.0  # inside one cell (columns 301–338, rows 84–112)
    p_T = np.array([-10.0, 0.0, 0.0])
    every = ObstacleScope(path_T=None, path_radius_m=0.0, exclude_radius_m=0.0, min_z_T=None)
    pts = kernels.geometry_points(depth, p_T, LEVEL, every)
    assert len(pts) == 17 * 17
    ahead = pts[:, 0] - (p_T[0] + 0.061)  # along the optical axis (+x in T), from the camera
    assert np.sum(np.abs(ahead - 3.0) < 1e-6) == 1 and np.sum(np.abs(ahead - 5.0) < 1e-6) == 17 * 17 - 1
    # the lower half of the image (z below the camera's) is "ground" at min_z_T = −0.1: those cells give nothing
    low = ObstacleScope(path_T=None, path_radius_m=0.0, exclude_radius_m=0.0, min_z_T=-0.1)
    kept = kernels.geometry_points(depth, p_T, LEVEL, low)
    assert 0 < len(kept) < len(pts) and np.all(kept[:, 2] > -0.1)
