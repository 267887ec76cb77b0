"""TTC collision points: native against the numpy reference, geometric invariants, frames, errors."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from nova._core import geometry as g
from nova._core import perception as P
from nova.perception import reference as R

K = g.PinholeIntrinsics(fx=160.0, fy=170.0, cx=79.5, cy=61.0, width=160, height=120)
E = g.CameraExtrinsics()
Q_TB = g.quat_exp([0.05, -0.1, 0.7])
P_T = np.array([-6.0, 1.0, 2.0])


def ref(depth, v_C, s=None, q_TB=Q_TB, p_T=P_T, K=K):
    s = s or P.CollisionSettings()
    return R.collision_points(depth, v_C, K.fx, K.fy, K.cx, K.cy, E.q_BC, E.t_BC, q_TB, p_T, s.grid_cols, s.grid_rows,
                              s.cell_px, s.k, s.robot_qx_m, s.robot_qy_m, s.corridor, s.min_speed_mps, s.min_depth_m,
                              s.max_depth_m)


def assert_same(native, r):
    assert native.mode == r.mode and native.corridor == r.corridor
    np.testing.assert_array_equal(native.pixels, r.pixels)
    np.testing.assert_allclose(native.ttc_s, r.ttc_s, rtol=1e-10)
    for a, b in ((native.points_C, r.points_C), (native.points_B, r.points_B), (native.points_T, r.points_T)):
        np.testing.assert_allclose(a, b, rtol=1e-10, atol=1e-10)


def scene(rng):
    y, x = np.mgrid[0:K.height, 0:K.width]
    d = 2.0 + 3.0 * rng.random() + 0.02 * x + 0.03 * y + rng.uniform(0, 0.5, (K.height, K.width))
    for _ in range(3):  # a few nearer objects
        y0, x0 = rng.integers(0, K.height - 10), rng.integers(0, K.width - 10)
        d[y0:y0 + 20, x0:x0 + 15] = rng.uniform(0.5, 3.0)
    m = rng.random(d.shape)
    d[m < 0.05] = 0.0
    d[(m >= 0.05) & (m < 0.07)] = np.nan
    return d.astype(np.float32)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), v=st.tuples(st.floats(-3, 3), st.floats(-3, 3), st.floats(-3, 3)),
       corridor=st.sampled_from(["optical_axis", "velocity"]), k=st.integers(0, 30),
       grid=st.sampled_from([(17, 17, 0), (5, 3, 0), (1, 1, 0), (17, 17, 16), (17, 17, 7)]),
       q=st.sampled_from([0.4, 2.0, 40.0]))
def test_matches_reference(seed, v, corridor, k, grid, q):
    depth = scene(np.random.default_rng(seed))
    s = P.CollisionSettings(grid_cols=grid[0], grid_rows=grid[1], cell_px=grid[2], k=k, corridor=corridor,
                            robot_qx_m=q, robot_qy_m=q / 2)
    assert_same(P.collision_points(depth, v, K, E, Q_TB, P_T, s), ref(depth, v, s))


def test_properties_of_the_selection():
    rng = np.random.default_rng(1)
    depth = scene(rng)
    s = P.CollisionSettings(k=10, robot_qx_m=4.0, robot_qy_m=3.0)
    v = np.array([0.2, -0.1, 1.5])
    out = P.collision_points(depth, v, K, E, Q_TB, P_T, s)
    assert 0 < len(out) <= 10 and out.mode == "ttc"
    assert np.all(np.diff(out.ttc_s) >= 0)
    x, y = out.pixels[:, 0], out.pixels[:, 1]
    z = out.depth_m
    assert np.all(np.abs(x - K.cx) <= 0.5 * s.robot_qx_m * K.fx / z + 1e-9)
    assert np.all(np.abs(y - K.cy) <= 0.5 * s.robot_qy_m * K.fy / z + 1e-9)
    # TTC is the seed's D / (v_C · R) at each returned pixel.
    rays = np.stack([(x - K.cx) / K.fx, (y - K.cy) / K.fy, np.ones_like(z)], axis=1)
    rays /= np.linalg.norm(rays, axis=1, keepdims=True)
    np.testing.assert_allclose(out.ttc_s, z / (rays @ v), rtol=1e-12)
    # Frames through nova.geometry.
    np.testing.assert_allclose(out.points_C, g.back_project(K, out.pixels.astype(float), z), atol=1e-12)
    np.testing.assert_allclose(out.points_B, g.camera_to_body(E, out.points_C), atol=1e-12)
    np.testing.assert_allclose(out.points_T, P_T + g.quat_rotate(Q_TB, out.points_B), atol=1e-12)
    # Each point is its cell's minimum TTC: no pixel of the whole map beats the first one.
    all_rays = np.stack(np.broadcast_arrays(((np.arange(K.width) - K.cx) / K.fx)[None, :],
                                            ((np.arange(K.height) - K.cy) / K.fy)[:, None], 1.0), axis=-1)
    closing = (all_rays / np.linalg.norm(all_rays, axis=-1, keepdims=True)) @ v
    with np.errstate(invalid="ignore", divide="ignore"):
        ttc = np.where((closing > 0) & R.valid_depth(depth, 0.3, 20.0), depth / closing, np.inf)
    assert out.ttc_s[0] >= ttc.min() - 1e-12


def test_wall_ahead_gives_analytic_ttc():
    depth = np.full((K.height, K.width), 4.0, np.float32)
    out = P.collision_points(depth, [0.0, 0.0, 2.0], K, E, [1, 0, 0, 0], [0, 0, 0])
    assert out.mode == "ttc" and len(out) >= 1
    # Nearest-to-axis pixel of a fronto-parallel wall: TTC = D |r̃| / v_z ≈ 2 s.
    assert out.ttc_s[0] == pytest.approx(2.0, rel=1e-3)
    # Moving away: nothing threatens.
    away = P.collision_points(depth, [0.0, 0.0, -2.0], K, E, [1, 0, 0, 0], [0, 0, 0])
    assert len(away) == 0 and away.n_cells == 0


def test_hovering_ranks_by_depth():
    rng = np.random.default_rng(2)
    depth = np.full((K.height, K.width), 6.0, np.float32)
    depth[50:70, 70:90] = 1.0  # a pillar right in front
    out = P.collision_points(depth, [0.05, 0.0, 0.0], K, E, Q_TB, P_T, P.CollisionSettings(min_speed_mps=0.3))
    assert out.mode == "depth" and len(out) > 0
    assert np.all(np.isinf(out.ttc_s))
    assert out.depth_m[0] == pytest.approx(1.0)
    assert np.all(np.diff(out.depth_m) >= 0)
    assert_same(out, ref(depth, [0.05, 0.0, 0.0]))
    # Exactly zero velocity also works (no division by zero).
    assert P.collision_points(depth, [0, 0, 0], K, E, Q_TB, P_T).mode == "depth"
    del rng


def test_velocity_corridor_follows_the_focus_of_expansion():
    depth = np.full((K.height, K.width), 5.0, np.float32)
    v = np.array([1.0, 0.0, 2.0])  # FOE at cx + fx / 2 = 159.5: the right border
    s_axis = P.CollisionSettings(corridor="optical_axis", k=50)
    s_vel = P.CollisionSettings(corridor="velocity", k=50)
    axis = P.collision_points(depth, v, K, E, Q_TB, P_T, s_axis)
    vel = P.collision_points(depth, v, K, E, Q_TB, P_T, s_vel)
    assert vel.corridor == "velocity" and vel.corridor_centre_px[0] == pytest.approx(K.cx + K.fx * 0.5)
    assert axis.corridor == "optical_axis"
    if len(vel):
        assert np.all(vel.pixels[:, 0] > K.cx)
    if len(axis):
        assert np.all(np.abs(axis.pixels[:, 0] - K.cx) <= 0.5 * 0.4 * K.fx / 5.0)
    # Moving backwards: no focus of expansion ahead, the optical-axis corridor is used.
    assert P.collision_points(depth, [1.0, 0, -0.5], K, E, Q_TB, P_T, s_vel).corridor == "optical_axis"


def test_selector_reuses_its_buffers_and_agrees_with_the_function():
    sel = P.CollisionPointSelector(K, E, P.CollisionSettings(k=5))
    assert (sel.grid_cols, sel.grid_rows) == (17, 17)
    rng = np.random.default_rng(3)
    for _ in range(3):
        depth = scene(rng)
        v = rng.uniform(-2, 2, 3)
        assert_same(sel.select(depth, v, Q_TB, P_T), ref(depth, v, P.CollisionSettings(k=5)))


@pytest.mark.parametrize(
    "call, exc",
    [
        (lambda d: P.collision_points(d[:, :-1], [0, 0, 1], K, E, Q_TB, P_T), ValueError),
        (lambda d: P.collision_points(d, [0, 0, np.nan], K, E, Q_TB, P_T), ValueError),
        (lambda d: P.collision_points(d, [0, 0], K, E, Q_TB, P_T), ValueError),
        (lambda d: P.collision_points(d, [0, 0, 1], K, E, [0, 0, 0, 0], P_T), ValueError),
        (lambda d: P.collision_points(d, [0, 0, 1], K, E, Q_TB, [np.inf, 0, 0]), ValueError),
        (lambda d: P.collision_points(d.astype(complex), [0, 0, 1], K, E, Q_TB, P_T), TypeError),
        (lambda d: P.collision_points(d, "abc", K, E, Q_TB, P_T), TypeError),
        (lambda d: P.collision_points(d, [0, 0, 1], "K", E, Q_TB, P_T), TypeError),
        (lambda d: P.CollisionSettings(grid_cols=0), ValueError),
        (lambda d: P.CollisionSettings(corridor="sideways"), ValueError),
        (lambda d: P.CollisionPointSelector(K, E, P.CollisionSettings(grid_cols=500)), ValueError),
    ],
)
def test_bad_input_raises_clear_errors(call, exc):
    depth = np.full((K.height, K.width), 3.0, np.float32)
    with pytest.raises(exc):
        call(depth)


def test_non_contiguous_and_float64_maps_are_converted():
    depth = scene(np.random.default_rng(4))
    v = [0.3, 0.2, 1.0]
    expected = ref(depth, v)
    assert_same(P.collision_points(depth.astype(np.float64), v, K, E, Q_TB, P_T), expected)
    assert_same(P.collision_points(np.asfortranarray(depth), v, K, E, Q_TB, P_T), expected)
    assert math.isfinite(P.collision_points(depth, v, K, E, Q_TB, P_T).n_cells)


@pytest.mark.parametrize("name", ["all_invalid", "all_nan", "constant", "one_valid_pixel", "inf", "near_limit"])
@pytest.mark.parametrize("v", [(0.0, 0.0, 2.0), (0.0, 0.0, 0.0), (2.0, -1.0, 0.5)])
def test_matches_reference_on_adversarial_maps(name, v):
    shape = (K.height, K.width)
    depth = {
        "all_invalid": np.zeros(shape, np.float32),
        "all_nan": np.full(shape, np.nan, np.float32),
        "constant": np.full(shape, 3.0, np.float32),
        "one_valid_pixel": np.where(np.arange(K.width)[None, :] + 0 * np.arange(K.height)[:, None] == 80, 2.0,
                                    0.0).astype(np.float32),
        "inf": np.full(shape, np.inf, np.float32),
        "near_limit": np.full(shape, 0.3, np.float32),
    }[name]
    out = P.collision_points(depth, v, K, E, Q_TB, P_T)
    assert_same(out, ref(depth, v))
    assert np.all(np.isfinite(out.points_T))
