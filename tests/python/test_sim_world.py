"""The simulated world: deterministic missions, observations, stereo model, clearance, fast vs render agreement."""

import functools

import numpy as np
import pytest

from nova.config import CameraConfig
from nova.sim.world import SCENARIOS, make_world
from nova.sim.world.primitives import PrimitiveBuilder, cast_rays, first_hits, pair_rays
from nova.sim.world.stereo import StereoModel


def qmul(a, b):
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])


def yaw_quat(yaw):
    return np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])


@functools.lru_cache(maxsize=None)
def _fast_world(name, seed):
    return make_world(name, seed, render=False)


def fast_world(name, seed=0):
    return _fast_world(name, seed)


@functools.lru_cache(maxsize=1)
def egl():
    from nova.sim.world.render import egl_available

    return egl_available()


def needs_egl():
    ok, why = egl()
    if not ok:
        pytest.skip(why)


def follow_pose(w, t, height=1.2):
    """A drone pose d_safe behind the target at time t, facing it."""
    st = w.target_state(t)
    back = np.array([np.cos(st.yaw), np.sin(st.yaw), 0.0])
    p = st.p_W - w.d_safe_m * back
    p[2] = st.p_W[2] + height - 1.2 + w.vertical_offset_m
    if w.vertical_offset_m > 0:  # pitch the nose down (+y rotation in FLU) to look at the target
        d = st.p_W - p
        pitch = np.arctan2(-d[2], np.hypot(d[0], d[1]))
        return p, qmul(yaw_quat(st.yaw), np.array([np.cos(pitch / 2), 0.0, np.sin(pitch / 2), 0.0]))
    return p, yaw_quat(st.yaw)


def analytic_box(w, t, p_WB, q_WB):
    """Pixel bounds of the target: its box corners and sampled cylinder rims projected through the pinhole."""
    p_WC, R_WC = w.camera_pose(p_WB, q_WB)
    prims = w.target_primitives(t)
    pts = []
    ang = np.linspace(0, 2 * np.pi, 256, endpoint=False)
    for i in range(len(prims)):
        c, h = prims.centre[i], prims.half[i]
        if prims.kind[i] == 0:
            for z in (c[2] - h[2], c[2] + h[2]):
                pts.append(np.stack([c[0] + h[0] * np.cos(ang), c[1] + h[0] * np.sin(ang), np.full_like(ang, z)], 1))
        else:
            pts.append(prims.subset(np.array([i])).corners()[0])
    pc = (np.concatenate(pts) - p_WC) @ R_WC
    cam = w.camera
    u = cam.fx * pc[:, 0] / pc[:, 2] + cam.cx
    v = cam.fy * pc[:, 1] / pc[:, 2] + cam.cy
    return u.min(), u.max(), v.min(), v.max()


def seg_box(seg, label=1):
    ys, xs = np.nonzero(seg == label)
    assert xs.size > 0, f"label {label} not in the segmentation"
    return xs.min() - 0.5, xs.max() + 0.5, ys.min() - 0.5, ys.max() + 0.5  # pixel edges


# ------------------------------------------------------------------ building
@pytest.mark.parametrize("name", SCENARIOS)
def test_each_scenario_builds_deterministically(name):
    a = fast_world(name, 0)
    b = make_world(name, 0, render=False)
    c = fast_world(name, 1)
    assert np.array_equal(a.obstacles.centre, b.obstacles.centre) and np.array_equal(a.obstacles.half,
                                                                                      b.obstacles.half)
    for t in (0.0, 7.3, 30.0):
        assert np.array_equal(a.target_state(t).p_W, b.target_state(t).p_W)
    assert len(a.obstacles) != len(c.obstacles) or not np.array_equal(a.obstacles.centre, c.obstacles.centre)
    assert a.default_duration_s > 30
    assert a.d_safe_m == {"urban-maze": 6.0}.get(name, 8.0)
    assert a.vertical_offset_m == (6.0 if name == "elevated-tracking" else 0.0)


def test_mission_specifics():
    forest = fast_world("forest-trail")
    tr = forest.mission.trajectory
    assert tr.length_m >= 1000.0
    assert 3.6 * tr.v_max_reached >= 50.0
    assert forest.mission.summary["trees"] >= 2000 and forest.mission.summary["branches"] > 20
    urban = fast_world("urban-maze")
    cats = set(urban.obstacles.category)
    assert {"container", "pole", "wreck"} <= cats
    assert urban.obstacles.low_texture.any()
    hangar = fast_world("building-transition")
    s = hangar.mission.summary
    y_c = hangar.mission.trajectory.xy[0, 1]
    inside = np.array([0.5 * (s["x_in"] + s["x_out"]), hangar.target_path_xy()[:, 1].mean(), 2.0])
    assert hangar.illumination(inside) < 0.2
    assert hangar.illumination(np.array([0.0, y_c, 2.0])) == 1.0
    assert len(hangar.mission.decoys_xy) == 2
    for x, y in hangar.mission.decoys_xy:  # near the exit
        assert 0 < x - s["x_out"] < 15


@pytest.mark.parametrize("seed", [0, 3])
@pytest.mark.parametrize("name", SCENARIOS)
def test_path_leaves_room_for_the_target_and_the_follower(name, seed):
    w = fast_world(name, seed)
    tr = w.mission.trajectory
    xy = tr.xy
    step = int(round(w.d_safe_m / 0.25))
    z_t = tr.z_ref
    z_d = tr.z_ref + w.vertical_offset_m
    worst_t, worst_d = np.inf, np.inf
    for i in range(step, xy.shape[0], 16):
        worst_t = min(worst_t, w.clearance(np.r_[xy[i], z_t]))
        for f in (0.0, 0.5):  # the follower d_safe behind along the chord, and halfway
            p = (1 - f) * xy[i - step] + f * xy[i]
            worst_d = min(worst_d, w.clearance(np.r_[p, z_d]))
    assert worst_t > 1.2, f"target passes {worst_t:.2f} m from an obstacle"
    assert worst_d > 1.0, f"follower chord passes {worst_d:.2f} m from an obstacle"


@pytest.mark.parametrize("name", SCENARIOS)
def test_launch_point_and_lead_in_are_clear(name):
    """The drone takes off d_safe behind the target's start and flies that stretch first: the generators keep it as
    free as the path (issue 24: on 17 of 50 forest seeds a trunk stood within 0.35 m of the launch point, on
    building-transition seed 33 a parked car)."""
    worst = np.inf
    for seed in range(0, 40, 2):
        w = make_world(name, seed)
        p0, yaw0 = w.drone_start()
        ahead = np.array([np.cos(yaw0), np.sin(yaw0), 0.0])
        for s in np.linspace(0.0, w.d_safe_m - 1.0, 8):  # launch point, then the lead-in, 1 m above the ground
            worst = min(worst, float(w.clearance(p0 + s * ahead + np.array([0.0, 0.0, 1.0]))))
    assert worst >= 3.0, f"{name}: an obstacle {worst:.2f} m from the launch point or its lead-in"


@pytest.mark.parametrize("name", SCENARIOS)
def test_speed_profile_is_curvature_limited_and_consistent(name):
    w = fast_world(name)
    tr = w.mission.trajectory
    assert np.all(tr.v >= 0) and tr.v[0] == 0 and tr.v[-1] == 0
    lat = tr.v ** 2 * np.abs(tr.kappa)
    assert lat.max() < 3.2
    assert np.linalg.norm(w.target_state(1.0).v_W) == 0.0  # waits for the drone to take off
    dt = 1e-3
    for t in np.linspace(tr.wait_s + 1.0, tr.duration_s - 2.0, 7):
        a, b = w.target_state(t - dt), w.target_state(t + dt)
        v_fd = (b.p_W - a.p_W) / (2 * dt)
        st = w.target_state(t)
        assert np.allclose(st.v_W, v_fd, atol=0.05 + 0.01 * np.linalg.norm(v_fd))
        assert st.p_W[2] == pytest.approx(1.375)
    end = w.target_state(tr.duration_s + 10)
    assert np.linalg.norm(end.v_W) == 0.0


# ------------------------------------------------------------------ observe
@pytest.mark.parametrize("name", SCENARIOS)
def test_fast_observe_shapes_and_target_box(name):
    w = fast_world(name)
    t = w.mission.trajectory.wait_s + 2.0
    p, q = follow_pose(w, t)
    f = w.observe(t, p, q)
    assert f.rgb is None and f.t == t
    assert f.depth_m.shape == (480, 640) and f.depth_m.dtype == np.float32
    assert f.sim_truth.depth_m.shape == (480, 640) and f.sim_truth.depth_m.dtype == np.float32
    assert f.sim_truth.seg.shape == (480, 640) and f.sim_truth.seg.dtype == np.int32
    assert np.all(np.isfinite(f.depth_m)) and f.depth_m.min() >= 0
    assert f.depth_m.max() <= 20.0 * 1.2
    assert not np.isnan(f.sim_truth.depth_m).any()
    ua = analytic_box(w, t, p, q)
    us = seg_box(f.sim_truth.seg)
    assert np.allclose(us, ua, atol=1.5), (us, ua)
    z_true = np.median(f.sim_truth.depth_m[f.sim_truth.seg == 1])
    assert 0.8 * w.d_safe_m < z_true < 1.1 * np.hypot(w.d_safe_m, w.vertical_offset_m)


def test_fast_culling_matches_brute_force_ray_cast():
    w = fast_world("urban-maze")
    for t in (6.0, 15.0, 25.0):
        p, q = follow_pose(w, t)
        f = w.observe(t, p, q)
        p_WC, R_WC = w.camera_pose(p, q)
        cam = w.camera
        xs, ys = w._xs, w._ys
        D = w._D_C_coarse @ R_WC.T
        rects = np.tile([-1.0, cam.width + 1.0, -1.0, cam.height + 1.0], (len(w.obstacles), 1))
        ray, prim = pair_rays(rects, xs, ys)
        tt = cast_rays(p_WC, D, w.obstacles, ray, prim)
        z, _ = first_hits(xs.size * ys.size, ray, prim, tt, w._ground_t(p_WC, D))
        z = z.reshape(ys.size, xs.size)
        got = f.sim_truth.depth_m[ys.astype(int), :][:, xs.astype(int)]
        tgt = f.sim_truth.seg[ys.astype(int), :][:, xs.astype(int)] > 0
        ok = ~tgt & (z < 30.0)
        assert ok.sum() > 1000
        assert np.allclose(got[ok], z[ok], rtol=1e-5)


def test_bad_inputs_are_rejected_clearly():
    w = fast_world("urban-maze")
    p, q = follow_pose(w, 5.0)
    with pytest.raises(ValueError, match="unit quaternion"):
        w.observe(5.0, p, 2 * q)
    with pytest.raises(ValueError, match=r"shape \(3,\)"):
        w.observe(5.0, p[:2], q)
    with pytest.raises(ValueError, match="finite"):
        w.observe(float("nan"), p, q)
    with pytest.raises(ValueError, match="finite"):
        w.clearance(np.array([np.inf, 0, 0]))
    with pytest.raises(ValueError, match="unknown scenario 'moon'.*urban-maze"):
        make_world("moon", render=False)
    with pytest.raises(ValueError, match="seed"):
        make_world("urban-maze", -1, render=False)
    with pytest.raises(TypeError, match="CameraConfig"):
        make_world("urban-maze", render=False, camera={"fx": 1})


def test_drone_start_is_behind_the_target_on_the_ground_with_the_target_in_view():
    for name in SCENARIOS:
        w = fast_world(name)
        p, yaw = w.drone_start()
        st = w.target_state(0.0)
        assert p[2] < 0.3
        assert np.hypot(*(st.p_W - p)[:2]) == pytest.approx(w.d_safe_m)
        assert w.clearance(p) > 1.0
        f = w.observe(0.0, p, yaw_quat(yaw))
        assert (f.sim_truth.seg == 1).sum() > 500


def test_decoys_are_labelled_and_seen_near_the_exit():
    w = fast_world("building-transition")
    x_out = w.mission.summary["x_out"]
    tr = w.mission.trajectory
    i = int(np.argmin(np.abs(tr.xy[:, 0] - (x_out - 2.0))))
    t = float(tr.t[i])
    p, q = follow_pose(w, t)
    f = w.observe(t, p, q)
    labels = set(np.unique(f.sim_truth.seg).tolist())
    assert {0, 1} <= labels and (2 in labels or 3 in labels)


# ------------------------------------------------------------------ geometry and stereo
def test_clearance_matches_analytic_distances():
    b = PrimitiveBuilder()
    b.cylinder(0.0, 0.0, 0.5, 0.0, 4.0, (1, 1, 1, 1), category="c")
    b.box((10.0, 0.0, 1.0), (1.0, 2.0, 1.0), np.pi / 2, (1, 1, 1, 1), category="b")
    prims = b.build()
    d = lambda p: prims.distance(np.array(p, float))  # noqa: E731
    assert d([2.0, 0.0, 1.0])[0] == pytest.approx(1.5)
    assert d([0.0, 0.0, 6.0])[0] == pytest.approx(2.0)
    assert d([3.5, 4.0, 7.0])[0] == pytest.approx(np.hypot(np.hypot(3.5, 4.0) - 0.5, 3.0))
    assert d([0.2, 0.0, 2.0])[0] == pytest.approx(-0.3)
    # Box rotated 90°: its 2 m half extent lies along world x.
    assert d([13.0, 0.0, 1.0])[1] == pytest.approx(1.0)
    assert d([10.0, 2.0, 1.0])[1] == pytest.approx(1.0)
    assert d([13.0, 2.0, 3.0])[1] == pytest.approx(np.sqrt(3.0))
    assert d([10.0, 0.0, 1.0])[1] == pytest.approx(-1.0)
    # World.clearance = min over its obstacles, checked against sampled surfaces of the nearest container.
    w = fast_world("urban-maze")
    i = int(np.argmax(np.array(w.obstacles.category) == "container"))
    c, h, yaw = w.obstacles.centre[i], w.obstacles.half[i], w.obstacles.yaw[i]
    n = np.array([-np.sin(yaw), np.cos(yaw), 0.0])
    p = c + (h[1] + 0.7) * n
    p[2] = 1.0
    assert w.clearance(p) <= 0.7 + 1e-9
    assert w.obstacles.distance(p)[i] == pytest.approx(0.7)
    # The grid index is exact: same as the minimum over every primitive, anywhere (forest, inside and outside).
    rng = np.random.default_rng(0)
    for name in ("forest-trail", "building-transition"):
        w = fast_world(name)
        xy = w.target_path_xy()
        for k in rng.integers(0, xy.shape[0], 60):
            p = np.r_[xy[k] + rng.normal(0, 8, 2), rng.uniform(0, 12)]
            assert w.clearance(p) == pytest.approx(w._clear_prims.distance(p).min(), abs=1e-12)


def test_stereo_noise_grows_with_z_squared_and_range_limits():
    cam = CameraConfig()
    sm = StereoModel(cam.fx, cam.baseline_m, cam.depth_min_m, cam.depth_max_m, 120, 160, seed=3)
    no = np.zeros((120, 160), bool)
    thin = np.zeros((120, 160), np.float32)
    sd = {}
    for z in (2.0, 4.0, 8.0, 16.0):
        errs = np.concatenate([(sm.apply(np.full((120, 160), z, np.float32), no, thin) - z).ravel()
                               for _ in range(6)])
        sd[z] = errs.std()
        expected = z * z * sm.s.sigma_disparity_px / (cam.fx * cam.baseline_m)
        assert sd[z] == pytest.approx(expected, rel=0.15)
    assert sd[8.0] / sd[4.0] == pytest.approx(4.0, rel=0.2)
    for z in (0.2, 25.0, np.inf):
        assert np.all(sm.apply(np.full((120, 160), z, np.float32), no, thin) == 0.0)


def test_stereo_holes_on_low_texture_thin_structures_and_occlusion_shadows():
    cam = CameraConfig()
    sm = StereoModel(cam.fx, cam.baseline_m, cam.depth_min_m, cam.depth_max_m, 120, 160, seed=4)
    z = np.full((120, 160), 6.0, np.float32)
    no = np.zeros((120, 160), bool)
    thin = np.zeros((120, 160), np.float32)
    textured = (sm.apply(z, no, thin) == 0).mean()
    low = (sm.apply(z, np.ones_like(no), thin) == 0).mean()
    low_far = (sm.apply(z * 2.5, np.ones_like(no), thin) == 0).mean()
    assert textured == 0.0 and 0.2 < low < low_far
    # A 5 cm pole at 6 m is ~2.7 px wide: unmatched. A 1 m wide one is kept.
    assert np.all(sm.apply(z, no, np.full_like(thin, 0.05)) == 0.0)
    assert np.all(sm.apply(z, no, np.full_like(thin, 1.0)) > 0.0)
    # Foreground at 1.5 m over a 10 m background: the background just left of it is occluded.
    scene = np.full((120, 160), 10.0, np.float32)
    scene[:, 80:] = 1.5
    out = sm.apply(scene, no, thin)
    band = int(cam.fx * cam.baseline_m * (1 / 1.5 - 1 / 10.0))
    assert np.all(out[:, 80 - min(band, 12):80] == 0.0)
    assert np.all(out[:, :60] > 0.0) and np.all(out[:, 82:] > 0.0)


def test_other_camera_sizes_give_frames_of_that_size():
    cam = CameraConfig(width=650, height=470, cx=330.0, cy=240.0)
    w = make_world("urban-maze", 0, render=False, camera=cam)
    t = 8.0
    p, q = follow_pose(w, t)
    f = w.observe(t, p, q)
    for a in (f.depth_m, f.sim_truth.depth_m, f.sim_truth.seg):
        assert a.shape == (470, 650)
    assert np.isfinite(f.sim_truth.depth_m[:, -1]).all()  # the overhanging last block column is filled
    assert np.allclose(seg_box(f.sim_truth.seg), analytic_box(w, t, p, q), atol=1.5)


def test_fast_observe_is_deterministic_per_seed():
    a = make_world("elevated-tracking", 2, render=False)
    b = make_world("elevated-tracking", 2, render=False)
    p, q = follow_pose(a, 8.0)
    fa, fb = a.observe(8.0, p, q), b.observe(8.0, p, q)
    assert np.array_equal(fa.depth_m, fb.depth_m) and np.array_equal(fa.sim_truth.seg, fb.sim_truth.seg)


# ------------------------------------------------------------------ render mode
@pytest.mark.parametrize("name", ["urban-maze", "forest-trail", "building-transition", "elevated-tracking"])
def test_render_and_fast_mode_agree(name):
    needs_egl()
    w = make_world(name, 0, render=True)
    fw = fast_world(name)
    t = w.mission.trajectory.wait_s + 3.0
    p, q = follow_pose(w, t)
    fr, ff = w.observe(t, p, q), fw.observe(t, p, q)
    assert fr.rgb.shape == (480, 640, 3) and fr.rgb.dtype == np.uint8 and fr.rgb.std() > 5
    assert fr.depth_m.dtype == np.float32 and fr.sim_truth.seg.dtype == np.int32
    br, bf, ba = seg_box(fr.sim_truth.seg), seg_box(ff.sim_truth.seg), analytic_box(w, t, p, q)
    assert np.allclose(br, ba, atol=2.0), (br, ba)
    assert np.allclose(br, bf, atol=2.0), (br, bf)
    zr = np.median(fr.sim_truth.depth_m[fr.sim_truth.seg == 1])
    zf = np.median(ff.sim_truth.depth_m[ff.sim_truth.seg == 1])
    assert zr == pytest.approx(zf, rel=0.02)
    # Whole-image true depth agrees except at edges (the fast mode's background is 8-px blocks).
    a, b = fr.sim_truth.depth_m, ff.sim_truth.depth_m
    both = np.isfinite(a) & np.isfinite(b) & (a < 30) & (b < 30)
    rel = np.abs(a[both] - b[both]) / b[both]
    assert both.mean() > 0.3 and np.median(rel) < 0.03
    st = w.render_stats
    assert st["frames"] == 1 and st["bodies"] == 320 and st["pool_used_max"] <= 320


def test_the_hangar_is_dark_inside_when_rendered():
    needs_egl()
    w = make_world("building-transition", 0, render=True)
    s = w.mission.summary
    tr = w.mission.trajectory
    means = []
    for x in (s["x_in"] - 30.0, 0.5 * (s["x_in"] + s["x_out"])):
        i = int(np.argmin(np.abs(tr.xy[:, 0] - x - w.d_safe_m)))
        t = float(tr.t[i])
        p, q = follow_pose(w, t)
        f = w.observe(t, p, q)
        means.append((f.rgb.mean(), f.sim_truth.illumination))
    (out_rgb, out_l), (in_rgb, in_l) = means
    assert out_l == 1.0 and in_l < 0.2
    assert in_rgb < 0.5 * out_rgb


def test_reduced_render_scale_and_no_rgb_keep_the_interface():
    needs_egl()
    w = make_world("elevated-tracking", 0, render=True, render_scale=0.5, render_rgb=False)
    t = w.mission.trajectory.wait_s + 3.0
    p, q = follow_pose(w, t)
    f = w.observe(t, p, q)
    assert f.rgb is None and f.depth_m.shape == (480, 640) and f.sim_truth.seg.shape == (480, 640)
    assert np.allclose(seg_box(f.sim_truth.seg), analytic_box(w, t, p, q), atol=3.0)
    with pytest.raises(ValueError, match="render_scale"):
        make_world("elevated-tracking", 0, render=True, render_scale=0.3)


def test_render_pool_is_bounded_and_reused_as_the_drone_moves():
    needs_egl()
    w = make_world("forest-trail", 0, render=True, pool_cylinders=40, pool_boxes=10)
    tr = w.mission.trajectory
    for t in np.linspace(tr.wait_s + 2, tr.duration_s - 5, 4):
        p, q = follow_pose(w, t)
        f = w.observe(t, p, q)
        assert (f.sim_truth.seg == 1).sum() > 300
        trees = np.isfinite(f.sim_truth.depth_m) & (f.sim_truth.seg == 0) & (f.sim_truth.depth_m < 25)
        assert trees.mean() > 0.05
    st = w.render_stats
    assert st["bodies"] == 50 and st["pool_used_max"] <= 50 and st["frames"] == 4
    assert len(w.obstacles) > 2000


# ------------------------------------------------------------------ fuzz
from hypothesis import given, settings, strategies as st  # noqa: E402


@settings(deadline=None, max_examples=25)
@given(dx=st.floats(-30, 30), dy=st.floats(-30, 30), z=st.floats(-2.0, 40.0), yaw=st.floats(-7, 7),
       pitch=st.floats(-1.6, 1.6), roll=st.floats(-3.2, 3.2), t=st.floats(0.0, 200.0),
       name=st.sampled_from(["urban-maze", "building-transition"]))
def test_fast_observe_never_breaks_for_any_pose(dx, dy, z, yaw, pitch, roll, t, name):
    w = fast_world(name)
    st_ = w.target_state(t)
    p = st_.p_W + np.array([dx, dy, 0.0])
    p[2] = z
    q = qmul(qmul(yaw_quat(yaw), np.array([np.cos(pitch / 2), 0, np.sin(pitch / 2), 0])),
             np.array([np.cos(roll / 2), np.sin(roll / 2), 0, 0]))
    f = w.observe(t, p, q / np.linalg.norm(q))
    assert f.depth_m.shape == (480, 640) and np.all(np.isfinite(f.depth_m)) and f.depth_m.min() >= 0
    zt = f.sim_truth.depth_m
    assert not np.isnan(zt).any() and np.all(zt > 0)
    assert set(np.unique(f.sim_truth.seg).tolist()) <= {0, 1, 2, 3}
    assert np.all(np.isfinite(zt[f.sim_truth.seg > 0]))
