"""Depth odometry binding: translation recovered on a ray-cast planar yard, degeneracy, exclusion boxes, bad input
(clear TypeError / ValueError) and a hypothesis fuzz of the entry point (never a crash or a NaN)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

E = pytest.importorskip("nova._core.estimation")
G = pytest.importorskip("nova._core.geometry")

K = G.PinholeIntrinsics(fx=325.2, fy=430.9, cx=323.1, cy=246.9, width=640, height=480)
X = G.CameraExtrinsics(q_BC=[-0.5, 0.5, -0.5, 0.5], t_BC=[0.061, 0.047, -0.065])

# Planes n·x = d in T: ground, a wall ahead, two side walls, a slanted panel.
YARD = [((0, 0, 1), 0.0), ((1, 0, 0), 9.0), ((0, 1, 0), 5.0), ((0, -1, 0), 5.0),
        ((1 / math.sqrt(2), 1 / math.sqrt(2), 0), 6.0)]


def _R(q):
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def _yaw_pitch(yaw, pitch=0.0):
    qz = np.array([math.cos(yaw / 2), 0, 0, math.sin(yaw / 2)])
    qy = np.array([math.cos(pitch / 2), 0, math.sin(pitch / 2), 0])
    w0, x0, y0, z0 = qz
    w1, x1, y1, z1 = qy
    return np.array([w0 * w1 - x0 * x1 - y0 * y1 - z0 * z1, w0 * x1 + x0 * w1 + y0 * z1 - z0 * y1,
                     w0 * y1 - x0 * z1 + y0 * w1 + z0 * x1, w0 * z1 + x0 * y1 - y0 * x1 + z0 * w1])


def render(p_T, q_TB, planes=YARD):
    """z-depth (480, 640) float32 of the planes from the camera of body pose (p_T, q_TB); 0 beyond 30 m."""
    R_TB = _R(q_TB)
    R_TC = R_TB @ _R(np.array(X.q_BC))
    c = np.asarray(p_T, dtype=float) + R_TB @ np.array(X.t_BC)
    u, v = np.meshgrid(np.arange(640), np.arange(480))
    d = np.stack([(u - K.cx) / K.fx, (v - K.cy) / K.fy, np.ones_like(u, dtype=float)], -1) @ R_TC.T
    best = np.full(u.shape, np.inf)
    for n, dist in planes:
        n = np.asarray(n, dtype=float)
        den = d @ n
        with np.errstate(divide="ignore", invalid="ignore"):
            lam = (dist - n @ c) / den
        best = np.where((lam > 0.05) & (lam < best), lam, best)
    return np.where(best < 30.0, best, 0.0).astype(np.float32)


@pytest.fixture(scope="module")
def odo():
    return E.DepthOdometry(K, X)


def test_translation_recovered_with_rotation(odo):
    p0, dp = np.array([0.3, -0.2, 1.1]), np.array([0.12, -0.04, 0.03])
    q0, q1 = _yaw_pitch(0.25, 0.03), _yaw_pitch(0.29, 0.06)
    r = odo.estimate(render(p0, q0), q0, render(p0 + dp, q1), q1)
    assert r.status == "ok" and r.usable
    assert np.linalg.norm(r.delta_p_T - dp) < 3e-3
    assert r.n_inliers > 1000 and r.iterations >= 1 and r.time_us > 0
    L = r.information_T
    assert np.allclose(L, L.T) and np.all(np.linalg.eigvalsh(L) > 0)
    assert np.all(np.diff(r.information_eigenvalues) >= 0)
    # Ignoring the rotation between the frames gives a wrong translation.
    assert np.linalg.norm(odo.estimate(render(p0, q0), q0, render(p0 + dp, q1), q0).delta_p_T - dp) > 0.05


def test_rotation_only_gives_zero(odo):
    p0 = np.array([0.0, 0.5, 1.0])
    q0, q1 = _yaw_pitch(-0.2), _yaw_pitch(-0.15, 0.04)
    r = odo.estimate(render(p0, q0), q0, render(p0, q1), q1)
    assert r.status == "ok"
    assert np.linalg.norm(r.delta_p_T) < 2e-3


def test_lone_ground_plane_is_degenerate(odo):
    q = _yaw_pitch(0.0, 0.35)
    p0, dp, guess = np.array([0.0, 0.0, 1.5]), np.array([0.2, 0.1, -0.05]), np.array([0.1, 0.0, 0.0])
    ground = [((0, 0, 1), 0.0)]
    r = odo.estimate(render(p0, q, ground), q, render(p0 + dp, q, ground), q, guess)
    assert r.status == "degenerate" and r.usable
    lam = r.information_eigenvalues
    assert lam[1] < 1e-6 * lam[2]
    assert abs(r.delta_p_T[2] - dp[2]) < 2e-3  # the normal direction is measured
    assert np.allclose(r.delta_p_T[:2], guess[:2], atol=0.03)  # the others stay near the guess (truth 0.1 m off)


def test_probe_removes_the_information_a_noisy_ground_plane_does_not_have():
    """Translating along a lone ground plane leaves its depth unchanged, but stereo-like noise (1 % of z) gives the
    solve 1e5 /m² of apparent horizontal "information" while the result lies between the guess and the truth.
    The guess-independence probe (a second solve 0.15 m away along the two weakest directions) finds that the
    result follows its guess and removes that information; on the yard, whose walls observe every direction, it
    removes nothing and the estimate is the same. Measured (the values docs/estimation.md quotes): without the
    probe eigenvalues ≈ 1.8e5 /m² and Δx 0.117 m; with it both directions keep 0.65 of the offset; the yard ≤ 0.001."""
    q = _yaw_pitch(0.0, 0.35)
    p0, dp, guess = np.array([0.0, 0.0, 1.5]), np.array([0.2, 0.1, -0.05]), np.array([0.1, 0.0, 0.0])
    ground = [((0, 0, 1), 0.0)]
    rng = np.random.default_rng(0)
    d0, d1 = (d * (1 + 0.01 * rng.standard_normal(d.shape)).astype(np.float32)
              for d in (render(p0, q, ground), render(p0 + dp, q, ground)))
    off = E.DepthOdometry(K, X, E.DepthOdometrySettings(probe_m=0.0)).estimate(d0, q, d1, q, guess)
    assert off.status == "ok" and off.information_eigenvalues[0] > 1e4  # it claims every direction
    assert abs(off.delta_p_T[0] - dp[0]) > 0.05  # ... but is far from the truth along the ground
    r = E.DepthOdometry(K, X).estimate(d0, q, d1, q, guess)
    assert r.probe_removed == 2 and np.all(r.guess_retained[:2] > 0.5) and r.status == "degenerate"
    lam = r.information_eigenvalues  # of the information left: the vertical only
    assert abs(lam[0]) + abs(lam[1]) < 1e-6 * lam[2] and abs(r.delta_p_T[2] - dp[2]) < 5e-3
    np.testing.assert_array_equal(r.delta_p_T, off.delta_p_T)  # the probe changes what is claimed, not the estimate
    yard = E.DepthOdometry(K, X).estimate(render(p0, q), q, render(p0 + dp, q), q, guess)
    assert yard.status == "ok" and yard.probe_removed == 0 and np.all(np.abs(yard.guess_retained) < 0.05)
    assert np.linalg.norm(yard.delta_p_T - dp) < 3e-3


def test_exclusion_box_removes_a_moving_object(odo):
    q = np.array([1.0, 0, 0, 0])
    p0, dp = np.array([0.0, 0.0, 1.0]), np.array([0.15, 0.0, 0.0])
    d0, d1 = render(p0, q), render(p0 + dp, q)
    box = (320.0, 240.0, 160.0, 240.0)
    x0, x1, y0, y1 = 240, 400, 120, 360
    d0[y0:y1, x0:x1] = 3.0  # a target keeping its distance while the drone moves
    d1[y0:y1, x0:x1] = 3.0
    r = odo.estimate(d0, q, d1, q, exclude0=box, exclude1=box)
    assert np.linalg.norm(r.delta_p_T - dp) < 3e-3


def test_empty_maps_give_the_guess(odo):
    z = np.zeros((480, 640), np.float32)
    r = odo.estimate(z, [1, 0, 0, 0], z, [1, 0, 0, 0], [0.1, 0.2, 0.3])
    assert r.status == "too_few_points" and not r.usable
    assert np.array_equal(r.delta_p_T, [0.1, 0.2, 0.3])
    assert np.all(r.information_T == 0)


def test_any_real_dtype_and_layout_is_accepted(odo):
    q = np.array([1.0, 0, 0, 0])
    d0, d1 = render([0, 0, 1.0], q), render([0.1, 0, 1.0], q)
    r32 = odo.estimate(d0, q, d1, q)
    r64 = odo.estimate(d0.astype(np.float64), q, np.asfortranarray(d1), q)
    assert np.allclose(r32.delta_p_T, r64.delta_p_T, atol=1e-9)


def test_settings_validate():
    with pytest.raises(ValueError, match="stride_px"):
        E.DepthOdometrySettings(stride_px=0)
    with pytest.raises(ValueError, match="max_depth_m"):
        E.DepthOdometrySettings(min_depth_m=5.0, max_depth_m=1.0)
    with pytest.raises(ValueError, match="probe_m"):
        E.DepthOdometrySettings(probe_m=-0.1)
    with pytest.raises(ValueError, match="max_guess_retained"):
        E.DepthOdometrySettings(max_guess_retained=1.5)
    s = E.DepthOdometrySettings(stride_px=8, max_depth_m=10.0)
    assert s.stride_px == 8 and s.max_depth_m == 10.0
    assert E.DepthOdometry(K, X, s).settings.stride_px == 8


@pytest.mark.parametrize("kwargs, exc, match", [
    ({"depth0": np.zeros((10, 10), np.float32)}, ValueError, "depth0 must have the camera's shape"),
    ({"depth1": np.zeros((480, 640, 1), np.float32)}, ValueError, "depth1 must have shape"),
    ({"depth0": None}, TypeError, "depth0"),
    ({"depth1": np.full((480, 640), "a")}, TypeError, "depth1"),
    ({"q_TB0": [0, 0, 0, 0]}, ValueError, "zero norm"),
    ({"q_TB1": [1, 0, 0]}, ValueError, "q_TB1"),
    ({"q_TB1": [1, 0, 0, float("nan")]}, ValueError, "q_TB1"),
    ({"delta_p_T_guess": [0, float("inf"), 0]}, ValueError, "delta_p_T_guess"),
    ({"exclude0": (1, 2, -3, 4)}, ValueError, "exclude0"),
    ({"exclude1": "box"}, TypeError, "exclude1"),
])
def test_bad_input_raises_clearly(odo, kwargs, exc, match):
    z = np.ones((480, 640), np.float32)
    args = {"depth0": z, "q_TB0": [1, 0, 0, 0], "depth1": z, "q_TB1": [1, 0, 0, 0]}
    args.update(kwargs)
    with pytest.raises(exc, match=match):
        odo.estimate(**args)


_finite = st.floats(-1e3, 1e3, allow_nan=False)
_special = st.sampled_from([float("nan"), float("inf"), -float("inf"), 0.0, -1.0, 1e30, 0.31])


@settings(deadline=None, max_examples=40)
@given(seed=st.integers(0, 2 ** 31 - 1), q0=st.lists(_finite, min_size=4, max_size=4),
       q1=st.lists(_finite, min_size=4, max_size=4), guess=st.lists(_finite, min_size=3, max_size=3),
       specials=st.lists(_special, min_size=0, max_size=6),
       box=st.one_of(st.none(), st.tuples(_finite, _finite, st.floats(0, 2e3), st.floats(0, 2e3))))
def test_fuzz_never_crashes_or_returns_nan(odo, seed, q0, q1, guess, specials, box):
    rng = np.random.default_rng(seed)
    d0 = (rng.random((480, 640)) * 15).astype(np.float32)
    d1 = (d0 + rng.normal(0, 0.05, d0.shape)).astype(np.float32)
    flat = d1.reshape(-1)
    for v in specials:
        flat[rng.integers(0, flat.size)] = v
    try:
        r = odo.estimate(d0, q0, d1, q1, guess, box, box)
    except ValueError:
        assert np.linalg.norm(q0) < 1e-12 or np.linalg.norm(q1) < 1e-12
        return
    assert r.status in ("ok", "degenerate", "too_few_points", "invalid_input")
    for a in (r.delta_p_T, r.delta_c_T, r.information_T, r.covariance_T, r.information_eigenvalues):
        assert np.all(np.isfinite(a))
    assert math.isfinite(r.rms_residual_m) and r.n_inliers <= r.n_samples


def test_bench_odometry_reports_time_and_accuracy():
    from nova.bench import discover
    from nova.bench.odometry import measure

    assert "odometry" in discover()
    out = measure(repeats=3)
    assert out["native_us"] > 0 and out["native_next_us"] > 0 and out["status"] == "ok"
    assert out["native_no_probe_us"] > 0 and out["probe_removed"] == 0  # the yard observes every direction
    assert out["error_mm_median"] < 10.0  # 0.2 m over the pair, stereo-like noise


def test_corridor_bench_shows_the_along_track_degeneracy():
    """`nova bench odometry --corridor` (docs/estimation.md): in urban-maze's corridor the across-track and
    vertical motion are found within centimetres, the along-track motion is under-estimated (walls and ground
    parallel to it). If the odometry learns to see along track, this test says so and the docs must change."""
    from nova.bench.odometry import corridor

    rows = {(r["stride_px"], r["depth"]): r for r in corridor(strides=(8,))}
    true = rows[(8, "true")]
    assert abs(true["mean_err_m"][1]) < 0.01 and abs(true["mean_err_m"][2]) < 0.01
    assert true["mean_err_m"][0] < -0.05
