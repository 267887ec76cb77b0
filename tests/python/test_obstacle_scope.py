"""The TTC selector's scope (issue 24): the plan corridor, and the target and the ground left out before the top-K;
the obstacle stage's path through the static world; the completed depth kept for obstacles."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from nova._core import geometry as g
from nova._core import perception as P
from nova.config import NovaConfig
from nova.pipeline.camera import CameraGeometry
from nova.pipeline.messages import PlannedPath
from nova.pipeline.native import NativeKernels
from nova.pipeline.obstacles import Obstacles
from nova.rotations import rotation_matrix

K = g.PinholeIntrinsics(fx=160.0, fy=170.0, cx=79.5, cy=61.0, width=160, height=120)
E = g.CameraExtrinsics()
Q_TB = g.quat_exp([0.05, -0.1, 0.7])
P_T = np.array([-6.0, 1.0, 2.0])


def scene(rng):
    y, x = np.mgrid[0:K.height, 0:K.width]
    d = 2.0 + 3.0 * rng.random() + 0.02 * x + 0.03 * y + rng.uniform(0, 0.5, (K.height, K.width))
    for _ in range(4):
        y0, x0 = rng.integers(0, K.height - 10), rng.integers(0, K.width - 10)
        d[y0:y0 + 20, x0:x0 + 15] = rng.uniform(0.5, 3.0)
    d[rng.random(d.shape) < 0.05] = 0.0
    return d.astype(np.float32)


def distance_to_polyline(p, path):
    best = np.linalg.norm(p - path[0])
    for a, b in zip(path[:-1], path[1:]):
        ab = b - a
        s = np.clip(np.dot(p - a, ab) / max(np.dot(ab, ab), 1e-300), 0.0, 1.0)
        best = min(best, np.linalg.norm(p - (a + s * ab)))
    return best


def selector(corridor="optical_axis", k=30):
    return P.CollisionPointSelector(K, E, P.CollisionSettings(k=k, corridor=corridor, robot_qx_m=3.0,
                                                              robot_qy_m=2.0))


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), v=st.tuples(st.floats(-3, 3), st.floats(-3, 3), st.floats(0.5, 3)))
def test_an_empty_scope_selects_what_select_does(seed, v):
    depth = scene(np.random.default_rng(seed))
    a = selector().select(depth, v, Q_TB, P_T)
    b = selector().select_in_scope(depth, v, Q_TB, P_T)
    np.testing.assert_array_equal(a.pixels, b.pixels)
    np.testing.assert_array_equal(a.points_T, b.points_T)
    assert b.n_excluded_px == 0


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), radius=st.floats(0.5, 4.0), zmin=st.floats(-1.0, 3.0),
       box=st.tuples(st.integers(0, 100), st.integers(0, 80), st.integers(5, 60), st.integers(5, 40)))
def test_excluded_pixels_never_come_out(seed, radius, zmin, box):
    rng = np.random.default_rng(seed)
    depth = scene(rng)
    x0, y0, w, h = box
    v = np.array([0.3, -0.2, 2.0])
    out = selector().select_in_scope(depth, v, Q_TB, P_T, exclude_radius_m=radius, min_z_T=zmin,
                                     exclude_box=(x0, y0, x0 + w, y0 + h))
    px = out.pixels
    inside = (px[:, 0] >= x0) & (px[:, 0] < x0 + w) & (px[:, 1] >= y0) & (px[:, 1] < y0 + h)
    # In the target's box the exclusion reaches 2 radius from T's origin.
    assert np.all(np.linalg.norm(out.points_T[inside], axis=1) >= 2 * radius - 1e-9)
    if len(out):
        assert np.all(np.linalg.norm(out.points_T, axis=1) >= radius - 1e-9)
        assert np.all(out.points_T[:, 2] > zmin - 1e-9)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), r=st.floats(0.3, 3.0),
       bend=st.tuples(st.floats(-3, 3), st.floats(-2, 2)))
def test_the_plan_corridor_keeps_only_points_near_the_path(seed, r, bend):
    depth = scene(np.random.default_rng(seed))
    # A path from the drone along its camera's axis (T), bent sideways and vertically.
    axis_T = rotation_matrix(np.asarray(Q_TB)) @ (np.asarray(g.camera_to_body(E, [0.0, 0.0, 1.0]))
                                                  - np.asarray(g.camera_to_body(E, [0.0, 0.0, 0.0])))
    side = np.cross(axis_T, [0.0, 0.0, 1.0])
    path = np.array([P_T + s * axis_T + (s / 6.0) * (bend[0] * side + np.array([0, 0, bend[1]]))
                     for s in np.linspace(0.0, 6.0, 7)])
    out = selector("plan").select_in_scope(depth, [0.1, 0.0, 2.0], Q_TB, P_T, path_T=path, path_radius_m=r)
    assert out.corridor == "plan"
    for p in out.points_T:
        assert distance_to_polyline(p, path) <= r + 1e-9
    # Without a path the plan corridor is the optical axis's.
    assert selector("plan").select_in_scope(depth, [0.1, 0.0, 2.0], Q_TB, P_T).corridor == "optical_axis"


@pytest.mark.parametrize("kwargs, what", [
    ({"path_T": np.zeros((3, 2))}, "path_T"),
    ({"path_T": np.array([[0.0, np.nan, 0.0]])}, "path_T"),
    ({"path_radius_m": -1.0}, "path_radius_m"),
    ({"exclude_radius_m": float("inf")}, "exclude_radius_m"),
    ({"min_z_T": float("nan")}, "min_z_T"),
    ({"min_z_per_depth2": -1.0}, "min_z_per_depth2"),
    ({"min_z_per_depth2": float("inf")}, "min_z_per_depth2"),
])
def test_bad_scopes_are_refused(kwargs, what):
    depth = np.full((K.height, K.width), 4.0, np.float32)
    with pytest.raises(ValueError, match=what):
        selector().select_in_scope(depth, [0.0, 0.0, 1.0], Q_TB, P_T, **kwargs)


def test_the_obstacle_stage_moves_the_plan_into_the_static_world():
    cfg = NovaConfig(perception={"obstacles": {"corridor": "plan"}})
    ob = Obstacles(cfg.pipeline, CameraGeometry(cfg), 0.3, 10, plan_radius_m=2.0, plan_max_age_s=0.5)
    w = np.array([-10.0, 0.0, 0.0])
    v_W = np.array([10.0, 0.0, 0.0])
    assert ob.scope(1.0, w, v_W, 0.04, None).path_T is None  # no plan yet
    p = np.array([[-6.0, 0.0, 2.0]] * 11)  # hovering 6 m behind the target while the world streams by at w
    ob.plan(PlannedPath(t=0.9, p_T=p, dt_s=0.2))
    s = ob.scope(1.0, w, v_W, 0.04, -1.0, target_box=(80.0, 60.0, 20.0, 40.0))
    tau = 0.9 + 0.2 * np.arange(11) - 1.0
    np.testing.assert_allclose(s.path_T, p - np.outer(tau, w) + v_W * 0.04)
    assert s.path_T[-1, 0] == pytest.approx(-6.0 + 10.0 * 1.9 + 0.4)  # the world the drone flies through
    assert s.path_radius_m == 2.0 and s.exclude_radius_m == cfg.pipeline.target_exclusion_m
    assert s.min_z_T == pytest.approx(-1.0 + cfg.pipeline.ground_margin_m)
    m = cfg.pipeline.odometry_exclude_margin
    assert s.exclude_box == pytest.approx((80 - (0.5 + m) * 20, 60 - (0.5 + m) * 40, 80 + (0.5 + m) * 20,
                                           60 + (0.5 + m) * 40))
    assert ob.scope(1.5, w, v_W, 0.04, None).path_T is None  # a plan older than plan_max_age_s
    ob.plan(None)
    assert ob.scope(1.0, w, v_W, 0.04, None).path_T is None
    seed_cfg = NovaConfig(pipeline={"image_corridor_exclusions": False})
    seed = Obstacles(seed_cfg.pipeline, CameraGeometry(seed_cfg), 0.3, 10)
    assert seed.scope(1.0, w, v_W, 0.04, None) is None  # the seed's corridors, as the seed: no scope
    image = Obstacles(NovaConfig().pipeline, CameraGeometry(cfg), 0.3, 10)
    assert image.scope(1.0, w, v_W, 0.04, None).path_T is None  # the default: the exclusions alone


def test_the_seed_corridor_with_exclusions_leaves_the_target_out_before_the_top_k():
    """pipeline.image_corridor_exclusions: the optical-axis corridor's selector gets the exclusions (no path), so
    the target's own pixels cannot fill the top-K; what lies beyond the target's sphere is selected as before."""
    on = NovaConfig()  # the default
    off = NovaConfig(pipeline={"image_corridor_exclusions": False})
    assert on.pipeline.image_corridor_exclusions
    assert off.perception.obstacles.corridor == "optical_axis"
    w, v_W = np.zeros(3), np.array([5.0, 0.0, 0.0])
    assert Obstacles(off.pipeline, CameraGeometry(off), 0.3, 10).scope(1.0, w, v_W, 0.04, -1.0) is None
    s = Obstacles(on.pipeline, CameraGeometry(on), 0.3, 10).scope(1.0, w, v_W, 0.04, -1.0, (320.0, 240.0, 40.0, 80.0))
    assert s.path_T is None and s.exclude_radius_m == on.pipeline.target_exclusion_m
    assert s.min_z_T == pytest.approx(-1.0 + on.pipeline.ground_margin_m) and s.exclude_box is not None
    sphere = Obstacles(on.pipeline, CameraGeometry(on), 0.3, 10).scope(1.0, w, v_W, 0.04, -1.0)  # no box
    kern = NativeKernels(on)
    h, wd = on.camera.height, on.camera.width
    p_T, q = np.array([-6.0, 0.0, 0.0]), np.array([1.0, 0.0, 0.0, 0.0])  # level, 6 m behind the target
    v_C = CameraGeometry(on).velocity_C(v_W, q)
    at_target = np.full((h, wd), 6.0, np.float32)  # the whole corridor on the target's sphere
    assert len(kern.obstacle_points(at_target, v_C, p_T, q)) > 0
    assert len(kern.obstacle_points(at_target, v_C, p_T, q, sphere)) == 0
    wall = np.full((h, wd), 3.0, np.float32)  # 3 m ahead: 3 m from the target, outside its 2.5 m sphere
    a, b = kern.obstacle_points(wall, v_C, p_T, q), kern.obstacle_points(wall, v_C, p_T, q, sphere)
    assert len(a) > 0
    np.testing.assert_array_equal(a, b)
    # Inside the target's box (grown), within twice the sphere's radius: the target's too (the ATV under it).
    assert len(kern.obstacle_points(wall, v_C, p_T, q, s)) == 0


def test_the_ground_threshold_grows_with_the_stereo_error_along_the_ray():
    """pipeline.ground_margin_sigmas = k: a pixel is ground below ground + margin + k D² σ_disp |r_z| / (f_x B). The
    camera pitched 30° down looks at the ground: a point 0.1 m above the level threshold at D ≈ 6 m (where 3 σ_D
    along the ray is 0.14 m) is ground with k = 3 and an obstacle with k = 0; 0.4 m above, it is an obstacle either
    way; nearer (D² smaller) the threshold falls back toward the level one."""
    geo = CameraGeometry(NovaConfig())
    q = np.array([np.cos(np.radians(15.0)), 0.0, np.sin(np.radians(15.0)), 0.0])  # 30° nose down (FLU)
    R_TC = rotation_matrix(q) @ geo.R_BC
    ray = R_TC @ np.array([0.0, 0.0, 1.0])  # the optical axis per metre of depth
    assert ray[2] == pytest.approx(-0.5, abs=1e-9)
    p_T = np.array([-8.0, 0.0, 3.0])
    c_z = p_T[2] + (rotation_matrix(q) @ geo.t_BC)[2]
    ground_z = -1.0
    counts = {}
    for k in (0.0, 3.0):
        cfg = NovaConfig(pipeline={"image_corridor_exclusions": True, "ground_margin_sigmas": k,
                                   "target_exclusion_m": 0.0})
        ob = Obstacles(cfg.pipeline, CameraGeometry(cfg), 0.3, 10)
        s = ob.scope(1.0, np.zeros(3), np.array([5.0, 0.0, 0.0]), 0.0, ground_z)
        c = 3.0 * 0.08 / (cfg.camera.fx * cfg.camera.baseline_m)
        assert s.min_z_per_depth2 == pytest.approx(c if k else 0.0)
        level = ground_z + cfg.pipeline.ground_margin_m
        kern = NativeKernels(cfg)
        v_C = np.array([0.0, 0.0, 5.0])
        for above in (0.1, 0.4):
            D = (c_z - (level + above)) / 0.5  # the optical axis reaches level + above at depth D
            growth = 3.0 * D * D * 0.08 / (cfg.camera.fx * cfg.camera.baseline_m) * 0.5
            assert (growth > 0.13) if above == 0.1 else (growth < 0.15)  # 3 σ_D along the ray at D
            # A plane at level + above: every pixel's point at that height (0 where its ray does not reach it).
            yy, xx = np.mgrid[0:cfg.camera.height, 0:cfg.camera.width]
            rays = np.stack([(xx - cfg.camera.cx) / cfg.camera.fx, (yy - cfg.camera.cy) / cfg.camera.fy,
                             np.ones_like(xx, dtype=float)], axis=-1) @ R_TC.T
            with np.errstate(divide="ignore"):
                depth = np.where(rays[..., 2] < -0.05, (level + above - c_z) / rays[..., 2], 0.0).astype(np.float32)
            assert depth[int(cfg.camera.cy), int(cfg.camera.cx)] == pytest.approx(D, rel=1e-2)
            counts[k, above] = len(kern.obstacle_points(depth, v_C, p_T, q, s))
    assert counts[0.0, 0.1] > 0 and counts[3.0, 0.1] == 0
    assert counts[0.0, 0.4] > 0 and counts[3.0, 0.4] > 0


def test_obstacles_keep_completed_depth_only_where_the_fit_interpolates():
    cfg = NovaConfig()
    kern = NativeKernels(cfg)
    h, w = cfg.camera.height, cfg.camera.width
    yy = np.mgrid[0:h, 0:w][0].astype(np.float32)
    true = 4.0 + 10.0 * yy / h  # 4 m at the top row to 14 m at the bottom
    rel = (1.0 / true).astype(np.float32)
    stereo = true.copy()
    stereo[:, : w // 2] = 0.0  # the left half has no stereo
    rel[: h // 4, :] = 0.01  # the top quarter: sky (no stereo; the mono network's disparity far below the fit's)
    stereo[: h // 4, :] = 0.0
    completed = kern.complete_depth(stereo, rel)
    fit = kern.last_fit
    assert fit.has_coefficients and fit.rel_min > 0.01
    assert np.count_nonzero(completed[: h // 4]) > 0  # the polynomial did fill the sky (extrapolating)
    kept = kern.interpolated_depth(stereo, completed, rel)
    assert np.all(kept[: h // 4, : w // 2] == 0.0)  # filled and extrapolated: dropped
    assert np.all(kept[: h // 4, :] == 0.0)
    np.testing.assert_array_equal(kept[h // 4:, w // 2:], completed[h // 4:, w // 2:])  # stereo pixels: kept
    np.testing.assert_array_equal(kept[h // 4:, : w // 2], completed[h // 4:, : w // 2])  # interpolated: kept
    assert kern.interpolated_depth(stereo, stereo, None) is stereo
