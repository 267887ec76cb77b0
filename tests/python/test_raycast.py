"""Native ray caster, clearance grid and stereo kernel (nova._core.sim) against the numpy reference."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from nova._core import sim
from nova.sim.world import make_world
from nova.sim.world.bench import _follow
from nova.sim.world.primitives import (ClearanceIndex, PrimitiveBuilder, cast_rays, first_hits, pair_rays,
                                       screen_rects)
from nova.sim.world.stereo import StereoModel

FX, FY, CX, CY, W, H = 325.2, 430.9, 323.1, 246.9, 640, 480


def random_prims(rng, n=60, spread=25.0):
    b = PrimitiveBuilder()
    for i in range(n):
        x, y = rng.uniform(-spread, spread, 2)
        if i % 2:
            z0 = rng.uniform(0, 2)
            b.cylinder(x, y, rng.uniform(0.1, 1.5), z0, z0 + rng.uniform(0.5, 8), (1, 1, 1, 1), category="c")
        else:
            b.box((x, y, rng.uniform(0.2, 4)), tuple(rng.uniform(0.1, 3, 3)), rng.uniform(-4, 4), (1, 1, 1, 1),
                  category="b")
    p = b.build()
    return p.subset(np.argsort(p.kind, kind="stable"))


def native_scene(p, **kw):
    return sim.Scene(p.kind, p.centre, p.half, p.yaw, **kw)


def random_pose(rng):
    p = np.array([*rng.uniform(-20, 20, 2), rng.uniform(0.3, 12)])
    yaw, pitch, roll = rng.uniform(-np.pi, np.pi), rng.uniform(-0.8, 0.8), rng.uniform(-0.3, 0.3)
    cz, sz, cp, sp, cr, sr = np.cos(yaw), np.sin(yaw), np.cos(pitch), np.sin(pitch), np.cos(roll), np.sin(roll)
    R_WB = (np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]]) @ np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
            @ np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]]))
    R_BC = np.array([[0.0, 0, 1], [-1, 0, 0], [0, -1, 0]])  # optical z forward = body x
    return p, R_WB @ R_BC


def numpy_cast(p, p_WC, R_WC, xs, ys, idx, rects, mask=None, ground=True):
    gx, gy = np.meshgrid(xs, ys)
    D = np.stack([(gx.ravel() - CX) / FX, (gy.ravel() - CY) / FY, np.ones(gx.size)], axis=1) @ R_WC.T
    ray, prim = pair_rays(rects, xs, ys)
    if mask is not None:
        keep = mask[ray]
        ray, prim = ray[keep], prim[keep]
    tt = cast_rays(p_WC, D, p.subset(idx), ray, prim)
    with np.errstate(divide="ignore", invalid="ignore"):
        tg = np.where((D[:, 2] < -1e-9) & (p_WC[2] > 0), -p_WC[2] / D[:, 2], np.inf)
    z, hit = first_hits(gx.size, ray, prim, tt, tg if ground else None)
    return z, (np.where(hit >= 0, idx[np.maximum(hit, 0)], -1) if idx.size else hit)


@pytest.mark.parametrize("seed", range(4))
def test_cast_and_visible_match_numpy_on_random_scenes(seed):
    rng = np.random.default_rng(seed)
    p = random_prims(rng)
    scene = native_scene(p)
    xs = np.arange(80) * 8 + 3.5
    ys = np.arange(60) * 8 + 3.5
    n_hits = 0
    for _ in range(6):
        p_WC, R_WC = random_pose(rng)
        # Culling and screen rectangles.
        idx, rects, dist = scene.visible(p_WC, R_WC, FX, FY, CX, CY, W, H, 45.0)
        d = np.hypot(p.centre[:, 0] - p_WC[0], p.centre[:, 1] - p_WC[1]) - p.radius_xy
        near = np.nonzero(d < 45.0)[0]
        r_np, vis = screen_rects(p.corners()[near], p_WC, R_WC, FX, FY, CX, CY, W, H)
        np.testing.assert_array_equal(idx, near[vis])
        np.testing.assert_allclose(rects, r_np[vis], rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(dist, d[near[vis]], rtol=1e-12)
        # Nearest hits, with the ground.
        z, hit = scene.cast(p_WC, R_WC, FX, FY, CX, CY, xs, ys, idx, rects)
        z_np, hit_np = numpy_cast(p, p_WC, R_WC, xs, ys, idx, rects)
        np.testing.assert_array_equal(hit.ravel(), hit_np)
        np.testing.assert_allclose(z.ravel(), z_np, rtol=1e-9)
        n_hits += int((hit >= 0).sum())
        # A mask, no ground, full-resolution window.
        wx, wy = np.arange(200.0, 330.0), np.arange(150.0, 260.0)
        mask = rng.uniform(size=wx.size * wy.size) < 0.5
        z, hit = scene.cast(p_WC, R_WC, FX, FY, CX, CY, wx, wy, idx, rects, mask, False)
        z_np, hit_np = numpy_cast(p, p_WC, R_WC, wx, wy, idx, rects, mask, False)
        np.testing.assert_array_equal(hit.ravel(), hit_np)
        np.testing.assert_allclose(z.ravel(), z_np, rtol=1e-9)
        assert np.all(hit.ravel()[~mask] == -1)
    assert n_hits > 200  # the scenes are actually seen


def test_clearance_matches_reference_and_brute_force():
    rng = np.random.default_rng(11)
    p = random_prims(rng, 80, 40.0)
    scene = native_scene(p)
    ref = ClearanceIndex(p)
    for q in np.concatenate([rng.uniform([-60, -60, 0], [60, 60, 10], (400, 3)), p.centre[:20]]):
        brute = p.distance(q).min()
        assert scene.clearance(q) == pytest.approx(brute, abs=1e-12)
        assert scene.clearance(q) == pytest.approx(ref(q), abs=1e-12)
    np.testing.assert_allclose(scene.distance(p.centre[3]), p.distance(p.centre[3]), atol=1e-12)
    assert len(scene) == len(p)
    assert sim.Scene(np.zeros(0, int), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0)).clearance([0, 0, 0]) == np.inf


@pytest.mark.parametrize("stride", [1, 2, 8])
def test_stereo_kernel_matches_numpy_bit_for_bit(stride):
    rng = np.random.default_rng(stride)
    h, w = 60, 80
    a = StereoModel(FX, 0.095, 0.3, 20.0, H, W, seed=3)
    b = StereoModel(FX, 0.095, 0.3, 20.0, H, W, seed=3)
    b._native = False
    for _ in range(5):
        z = rng.uniform(0.1, 25.0, (h, w)).astype(np.float32)
        z[:, 30:40] = rng.uniform(1.0, 3.0)  # a foreground band: occlusion shadows
        z[rng.uniform(size=z.shape) < 0.05] = np.inf
        lt = rng.uniform(size=z.shape) < 0.3
        thin = np.where(rng.uniform(size=z.shape) < 0.2, 0.2, 0.0).astype(np.float32)
        got = a.apply(z, lt, thin, stride=stride, y0=4, x0=4)
        want = b.apply(z, lt, thin, stride=stride, y0=4, x0=4)
        assert got.dtype == np.float32 and got.shape == (h, w)
        np.testing.assert_array_equal(got, want)
        assert 0.1 < (got == 0).mean() < 0.9


@pytest.mark.parametrize("name", ["urban-maze", "forest-trail", "building-transition", "elevated-tracking"])
def test_world_fast_frames_identical_to_numpy_reference(name):
    a = make_world(name, 0, render=False)
    b = make_world(name, 0, render=False)
    b._native = b.stereo._native = False
    tr = a.mission.trajectory
    for t in np.linspace(tr.wait_s + 1.0, tr.duration_s - 2.0, 4):
        p, q = _follow(a, float(t))
        fa, fb = a.observe(float(t), p, q), b.observe(float(t), p, q)
        np.testing.assert_array_equal(fa.sim_truth.seg, fb.sim_truth.seg)
        np.testing.assert_allclose(fa.sim_truth.depth_m, fb.sim_truth.depth_m, rtol=1e-6)
        np.testing.assert_allclose(fa.depth_m, fb.depth_m, rtol=1e-6)
        assert (fa.sim_truth.seg == 1).sum() > 100
        for x in (p, p + np.array([3.0, -2.0, 0.0])):
            assert a.clearance(x) == pytest.approx(b.clearance(x), abs=1e-12)


def test_bad_inputs_raise_value_or_type_errors():
    p = random_prims(np.random.default_rng(0), 6)
    s = native_scene(p)
    xs = ys = np.arange(4.0)
    args = dict(p_WC=[0, 0, 1.0], R_WC=np.eye(3), fx=FX, fy=FY, cx=CX, cy=CY, xs=xs, ys=ys, idx=[0],
                rects=[[0, 10, 0, 10]])
    s.cast(**args)
    with pytest.raises(ValueError, match="kind"):
        sim.Scene([2], [[0, 0, 0]], [[1, 1, 1]], [0.0])
    with pytest.raises(ValueError, match="half"):
        sim.Scene([1], [[0, 0, 0]], [[1, 0, 1]], [0.0])
    with pytest.raises(ValueError, match="centre"):
        sim.Scene([1], [[0, 0]], [[1, 1, 1]], [0.0])
    with pytest.raises(ValueError, match="non-finite"):
        sim.Scene([1], [[np.nan, 0, 0]], [[1, 1, 1]], [0.0])
    with pytest.raises(TypeError, match="kind"):
        sim.Scene([1.5], [[0, 0, 0]], [[1, 1, 1]], [0.0])
    with pytest.raises(ValueError, match="cell_m"):
        sim.Scene([1], [[0, 0, 0]], [[1, 1, 1]], [0.0], cell_m=0.0)
    bad = [("idx", [99], ValueError, "outside the scene"), ("idx", [0.5], TypeError, "idx"),
           ("rects", [[0, 1, 2]], ValueError, "rects"), ("xs", [3.0, 1.0], ValueError, "increasing"),
           ("p_WC", [0, 0], ValueError, "p_WC"), ("p_WC", [0, np.inf, 0], ValueError, "p_WC"),
           ("R_WC", np.eye(2), ValueError, "R_WC"), ("fx", -1.0, ValueError, "fx"),
           ("xs", "abc", TypeError, "xs"), ("idx", None, TypeError, "idx")]
    for key, val, exc, msg in bad:
        with pytest.raises(exc, match=msg):
            s.cast(**{**args, key: val})
    with pytest.raises(ValueError, match="mask"):
        s.cast(**args, mask=np.ones(3, bool))
    with pytest.raises(TypeError, match="mask"):
        s.cast(**args, mask=np.ones(16))
    with pytest.raises(ValueError, match="p_W"):
        s.clearance([0.0, np.nan, 0.0])
    z = np.ones((4, 4), np.float32)
    kw = dict(stride=1, fx=FX, baseline_m=0.095, z_min=0.3, z_max=20.0, sigma_disparity_px=0.08, hole_base=0.25,
              hole_per_m=0.04, hole_max=0.9, thin_min_px=5.0, shadow_max_px=12)
    with pytest.raises(ValueError, match="thin_m"):
        sim.stereo_apply(z, z > 0, np.ones((3, 4), np.float32), z, z, **kw)
    with pytest.raises(TypeError, match="low_texture"):
        sim.stereo_apply(z, z, z, z, z, **kw)
    with pytest.raises(ValueError, match="stride"):
        sim.stereo_apply(z, z > 0, z, z, z, **{**kw, "stride": 0})


@settings(deadline=None, max_examples=40)
@given(x=st.floats(-1e4, 1e4), y=st.floats(-1e4, 1e4), z=st.floats(-50, 1e3), seed=st.integers(0, 3),
       u0=st.floats(-1e6, 1e6), du=st.floats(0, 1e6))
def test_fuzz_cast_and_clearance_never_nan(x, y, z, seed, u0, du):
    p = random_prims(np.random.default_rng(seed), 10)
    s = native_scene(p)
    _, R_WC = random_pose(np.random.default_rng(seed + 10))
    xs, ys = np.arange(0.0, 640.0, 16.0), np.arange(0.0, 480.0, 16.0)
    rects = np.tile([u0, u0 + du, u0, u0 + du], (len(p), 1))
    depth, hit = s.cast([x, y, z], R_WC, FX, FY, CX, CY, xs, ys, np.arange(len(p)), rects)
    assert not np.isnan(depth).any() and np.all(depth > 0)
    assert set(np.unique(hit)) <= set(range(-1, len(p)))
    c = s.clearance([x, y, z])
    assert np.isfinite(c)
    assert c == pytest.approx(p.distance(np.array([x, y, z])).min(), abs=1e-9)
    idx, rects2, _ = s.visible([x, y, z], R_WC, FX, FY, CX, CY, W, H, 45.0)
    assert np.all(np.isfinite(rects2)) and len(idx) == len(rects2)
