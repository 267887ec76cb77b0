"""Depth completion and the speckle filter: native against the numpy reference, fit invariants, degenerate cases."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from nova._core import perception as P
from nova.perception import reference as R

FX, B = 325.2, 0.095
FB = FX * B
H, W = 60, 80


def smooth_scene(rng, h=H, w=W):
    """Smooth true depth (planes) and a monotonic relative disparity of it."""
    y, x = np.mgrid[0:h, 0:w]
    depth = 2.0 + 6.0 * y / h + 1.5 * np.sin(x / 13.0) + 0.1 * rng.standard_normal()
    rel = (1.0 / depth).astype(np.float32)
    return depth, rel


def stereo_from(rel, abc, eps=1e-6):
    a, b, c = abc
    r = rel.astype(np.float64)
    return (FB / (a * r * r + b * r + c) - eps).astype(np.float32)


def pair(**kw):
    native = P.DepthCompletion(FX, B, P.DepthCompletionSettings(**kw))
    ref = R.DepthCompletionReference(FX, B, **kw)
    return native, ref


def assert_equivalent(out, rep, out_r, rep_r, rtol=1e-5, coefficients=True):
    assert rep.status == rep_r.status and rep.source == rep_r.source
    assert rep.n_valid == rep_r.n_valid and rep.n_speckle == rep_r.n_speckle
    if rep_r.coefficients is None:
        assert rep.a is None and rep.residual is None and not rep.has_coefficients
        assert np.all(out == 0)
        return
    scale = max(1.0, *map(abs, rep_r.coefficients))
    if coefficients:
        np.testing.assert_allclose([rep.a, rep.b, rep.c], rep_r.coefficients, rtol=rtol, atol=rtol * scale)
    assert rep.residual == pytest.approx(rep_r.residual, rel=1e-3, abs=1e-4)
    assert abs(rep.n_completed - rep_r.n_completed) <= max(2, out.size // 10000)
    both = (out > 0) & (out_r > 0)
    np.testing.assert_allclose(out[both], out_r[both], rtol=1e-4)


@pytest.mark.parametrize("abc", [(0.0, 30.0, 0.0), (5.0, 25.0, 0.5), (-2.0, 40.0, 1.0), (0.3, 4.0, -0.2)])
@pytest.mark.parametrize("robust", ["none", "huber"])
def test_recovers_known_coefficients_on_noise_free_data(abc, robust):
    rng = np.random.default_rng(0)
    _, rel = smooth_scene(rng)
    rel = (rel * 3.0 + 0.1).astype(np.float32)
    stereo = stereo_from(rel, abc, eps=1e-12)
    dc = P.DepthCompletion(FX, B, P.DepthCompletionSettings(smoothing_alpha=1.0, epsilon=1e-12, robust=robust,
                                                             max_depth_m=1e3, min_depth_m=0.01))
    out, rep = dc.complete(stereo, rel)
    assert rep.status == "ok" and rep.source == "fit"
    np.testing.assert_allclose([rep.a, rep.b, rep.c], abc, atol=2e-4 * max(map(abs, abc)))
    assert rep.residual < 1e-4
    np.testing.assert_allclose(out, stereo, rtol=1e-5)


def test_fit_is_well_conditioned_for_offset_relative_disparity():
    """Δ_rel far from zero (a network's raw output) — the shifted normal equations keep the fit exact."""
    rng = np.random.default_rng(1)
    _, rel = smooth_scene(rng)
    rel = (rel * 50.0 + 1000.0).astype(np.float32)
    u = rel.astype(np.float64) - 1000.0
    disp = 0.01 * u * u + 1.0 * u + 2.0  # in terms of r: a = 0.01, b = 1 − 20, c = 2 − 1000 + 10000
    stereo = (FB / disp).astype(np.float32)
    dc = P.DepthCompletion(FX, B, P.DepthCompletionSettings(smoothing_alpha=1.0, epsilon=1e-12, robust="none"))
    out, rep = dc.complete(stereo, rel)
    assert rep.status == "ok"
    np.testing.assert_allclose([rep.a, rep.b, rep.c], [0.01, -19.0, 9002.0], rtol=1e-4)
    inside = (stereo >= 0.3) & (stereo <= 20.0)
    np.testing.assert_allclose(out[inside], stereo[inside], rtol=1e-4)
    assert np.all(out[stereo < 0.3] == np.float32(0.3))  # clamped to the valid range


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), robust=st.sampled_from(["none", "huber"]),
       outliers=st.floats(0.0, 0.3), holes=st.floats(0.0, 0.5), alpha=st.sampled_from([1.0, 0.1]))
def test_matches_reference_over_a_sequence_of_frames(seed, robust, outliers, holes, alpha):
    rng = np.random.default_rng(seed)
    native, ref = pair(robust=robust, smoothing_alpha=alpha, min_valid_px=50, robust_max_px=1000)
    for frame in range(3):
        true, rel = smooth_scene(rng)
        stereo = (true * (1 + 0.01 * rng.standard_normal(true.shape))).astype(np.float32)
        m = rng.random(true.shape)
        stereo[m < holes] = 0.0
        bad = (m >= holes) & (m < holes + outliers)
        stereo[bad] = rng.uniform(0.3, 20.0, bad.sum())
        rel_n = rel + np.float32(0.002) * rng.standard_normal(rel.shape).astype(np.float32)
        rel_n[rng.random(rel.shape) < 0.02] = np.nan
        out, rep = native.complete(stereo, rel_n)
        out_r, rep_r = ref.complete(stereo, rel_n)
        assert_equivalent(out, rep, out_r, rep_r)


def test_completed_map_is_clean():
    rng = np.random.default_rng(2)
    true, rel = smooth_scene(rng)
    rel = rel.copy()
    rel[0, :10] = np.nan
    rel[1, :10] = np.inf
    rel[2, :10] = -50.0  # negative disparity → Δ_com ≤ 0
    dc = P.DepthCompletion(FX, B, P.DepthCompletionSettings(min_valid_px=50))
    out, rep = dc.complete(true.astype(np.float32), rel)
    assert out.dtype == np.float32 and out.shape == rel.shape
    assert np.all(np.isfinite(out))
    assert np.all(out[:3, :10] == 0.0)
    valid = out > 0
    assert np.all((out[valid] >= 0.3) & (out[valid] <= 20.0))
    assert rep.n_completed == int(valid.sum())


def test_degenerate_cases_keep_the_last_good_coefficients_and_say_so():
    rng = np.random.default_rng(3)
    true, rel = smooth_scene(rng)
    stereo = true.astype(np.float32)
    dc = P.DepthCompletion(FX, B, P.DepthCompletionSettings(min_valid_px=100))
    # Nothing valid and no history: no coefficients, an all-invalid map.
    out, rep = dc.complete(np.zeros_like(stereo), rel)
    assert (rep.status, rep.source, rep.has_coefficients) == ("too_few_pixels", "none", False)
    assert rep.a is None and np.all(out == 0)
    # A good frame.
    _, good = dc.complete(stereo, rel)
    assert good.status == "ok" and good.source == "fit"
    theta = dc.coefficients
    # Too few pixels → last good.
    sparse = np.zeros_like(stereo)
    sparse[0, :50] = stereo[0, :50]
    _, rep = dc.complete(sparse, rel)
    assert (rep.status, rep.source, rep.used_last_good) == ("too_few_pixels", "last_good", True)
    assert dc.coefficients == theta and (rep.a, rep.b, rep.c) == theta
    # Constant Δ_rel: no spread to fit → last good.
    _, rep = dc.complete(stereo, np.full_like(rel, 0.25))
    assert (rep.status, rep.source) == ("rank_deficient", "last_good") and dc.coefficients == theta
    # Disparity decreasing in Δ_rel (wrong sign) → non-monotonic, linear also decreasing → last good.
    _, rep = dc.complete(stereo, (-rel).astype(np.float32))
    assert (rep.status, rep.source) == ("non_monotonic", "last_good") and dc.coefficients == theta
    dc.reset()
    assert dc.coefficients is None


def test_non_monotonic_quadratic_falls_back_to_linear():
    """A strongly curved, increasing-then-decreasing relation: the linear fit is still increasing."""
    rel = np.tile(np.linspace(0.0, 1.0, W, dtype=np.float32), (H, 1))
    r = rel.astype(np.float64)
    disp = 10.0 + 30.0 * r - 25.0 * r * r  # derivative 30 − 50 r < 0 for r > 0.6
    stereo = (FB / disp).astype(np.float32)
    native, ref = pair(min_valid_px=50, robust="none", smoothing_alpha=1.0)
    out, rep = native.complete(stereo, rel)
    out_r, rep_r = ref.complete(stereo, rel)
    assert (rep.status, rep.source) == ("non_monotonic", "linear_fallback")
    assert rep.a == 0.0 and rep.b > 0
    assert rep.frame_fit[0] == pytest.approx(-25.0, rel=1e-4)
    assert_equivalent(out, rep, out_r, rep_r)


def test_exponential_smoothing_of_coefficients():
    rng = np.random.default_rng(4)
    _, rel = smooth_scene(rng)
    t1, t2 = (1.0, 20.0, 0.5), (2.0, 30.0, 1.0)
    dc = P.DepthCompletion(FX, B, P.DepthCompletionSettings(smoothing_alpha=0.1, epsilon=1e-12, robust="none",
                                                             max_depth_m=1e3))
    dc.complete(stereo_from(rel, t1, 1e-12), rel)
    _, rep = dc.complete(stereo_from(rel, t2, 1e-12), rel)
    expected = 0.9 * np.array(t1) + 0.1 * np.array(t2)
    np.testing.assert_allclose([rep.a, rep.b, rep.c], expected, rtol=1e-4, atol=1e-4)
    np.testing.assert_allclose(rep.frame_fit, t2, rtol=1e-4, atol=1e-4)


def test_huber_resists_stereo_outliers_better_than_least_squares():
    rng = np.random.default_rng(5)
    _, rel = smooth_scene(rng, 120, 160)
    abc = (3.0, 25.0, 0.5)
    stereo = stereo_from(rel, abc)
    # 15 % blobs of wrong stereo depth (large enough to survive the speckle filter).
    for _ in range(40):
        y, x = rng.integers(0, 110), rng.integers(0, 150)
        stereo[y:y + 10, x:x + 10] = rng.uniform(0.5, 2.0)
    errs = {}
    for robust in ("none", "huber"):
        dc = P.DepthCompletion(FX, B, P.DepthCompletionSettings(robust=robust, robust_iterations=5,
                                                                 smoothing_alpha=1.0))
        _, rep = dc.complete(stereo, rel)
        true = np.polyval(abc, rel.ravel().astype(np.float64))
        errs[robust] = np.sqrt(np.mean((np.polyval([rep.a, rep.b, rep.c], rel.ravel()) - true) ** 2))
    assert errs["huber"] < 0.5 * errs["none"]


def test_masked_pixels_do_not_bias_the_fit():
    """The author's code keeps masked-out pixels as zero rows; here holes must not change the fit at all."""
    rng = np.random.default_rng(6)
    _, rel = smooth_scene(rng)
    abc = (2.0, 28.0, 0.3)
    stereo = stereo_from(rel, abc, 1e-12)
    holes = stereo.copy()
    holes[:, : W // 2] = 0.0
    s = P.DepthCompletionSettings(smoothing_alpha=1.0, epsilon=1e-12, robust="none", speckle_max_px=0)
    _, full = P.DepthCompletion(FX, B, s).complete(stereo, rel)
    _, half = P.DepthCompletion(FX, B, s).complete(holes, rel)
    np.testing.assert_allclose([half.a, half.b, half.c], [full.a, full.b, full.c], rtol=1e-3, atol=1e-3)
    assert half.n_valid == full.n_valid // 2


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), max_px=st.sampled_from([0, 1, 5, 40]), diff=st.sampled_from([0.05, 0.3, 2.0]),
       h=st.integers(1, 30), w=st.integers(1, 30))
def test_speckle_labels_match_reference(seed, max_px, diff, h, w):
    rng = np.random.default_rng(seed)
    levels = rng.choice([0.0, 1.0, 1.1, 3.0, np.nan, 25.0], size=(h, w), p=[0.1, 0.3, 0.2, 0.3, 0.05, 0.05])
    depth = (levels + rng.normal(0, 0.02, (h, w))).astype(np.float32)
    labels, removed = P.speckle_labels(depth, max_px, diff)
    labels_r, removed_r = R.speckle_labels(depth, max_px, diff)
    np.testing.assert_array_equal(labels, labels_r)
    assert removed == removed_r


def test_speckle_filter_removes_small_blobs_only():
    depth = np.full((40, 40), 5.0, np.float32)
    depth[5:8, 5:8] = 1.0       # 9-px blob: speckle
    depth[20:30, 20:30] = 2.0   # 100-px blob: kept
    depth[0, 39] = 9.0          # single pixel
    labels, removed = P.speckle_labels(depth, max_px=40, max_diff_m=0.3)
    assert removed == 10
    assert np.all(labels[5:8, 5:8] == 3) and labels[0, 39] == 3
    assert np.all(labels[20:30, 20:30] == 2) and labels[0, 0] == 2


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), h=st.integers(1, 40), w=st.integers(1, 40))
def test_fuzz_never_crashes_or_leaks_nan(seed, h, w):
    rng = np.random.default_rng(seed)
    pool = np.array([0.0, -1.0, np.nan, np.inf, -np.inf, 1e30, 1e-30, 0.5, 5.0, 19.9], np.float32)
    stereo = rng.choice(pool, (h, w)) * rng.uniform(0.9, 1.1, (h, w)).astype(np.float32)
    rel = rng.choice(pool, (h, w))
    dc = P.DepthCompletion(FX, B, P.DepthCompletionSettings(min_valid_px=3, speckle_max_px=0))
    for _ in range(2):
        out, rep = dc.complete(stereo.astype(np.float32), rel)
        assert np.all(np.isfinite(out)) and np.all(out >= 0)
        assert rep.status in {"ok", "too_few_pixels", "rank_deficient", "singular", "non_monotonic"}
        if rep.has_coefficients:
            assert np.isfinite([rep.a, rep.b, rep.c, rep.residual]).all()


def test_inputs_are_converted_or_rejected():
    rng = np.random.default_rng(7)
    true, rel = smooth_scene(rng)
    stereo = true.astype(np.float32)
    dc = P.DepthCompletion(FX, B, P.DepthCompletionSettings(smoothing_alpha=1.0))
    out, rep = dc.complete(stereo, rel)
    out64, rep64 = P.DepthCompletion(FX, B, P.DepthCompletionSettings(smoothing_alpha=1.0)).complete(
        stereo.astype(np.float64), np.asfortranarray(rel))
    np.testing.assert_array_equal(out, out64)
    buf = np.empty_like(stereo)
    out2, _ = dc.complete(stereo, rel, out=buf)
    assert out2 is buf or np.shares_memory(out2, buf)
    with pytest.raises(ValueError):
        dc.complete(stereo, rel[:, :-1])
    with pytest.raises(ValueError):
        dc.complete(stereo.ravel(), rel.ravel())
    with pytest.raises(TypeError):
        dc.complete(stereo.astype(complex), rel)
    with pytest.raises(TypeError):
        dc.complete(stereo, None)
    with pytest.raises(TypeError):
        dc.complete(stereo, rel, out=np.empty(stereo.shape, np.float64))
    with pytest.raises(ValueError):
        dc.complete(stereo, rel, out=np.empty((3, 3), np.float32))
    with pytest.raises(ValueError):
        P.DepthCompletion(-1.0, B)
    with pytest.raises(ValueError):
        P.DepthCompletionSettings(smoothing_alpha=0.0)
    with pytest.raises(ValueError):
        P.DepthCompletionSettings(robust="ransac")


def test_settings_of_the_wrong_type_are_a_type_error():
    with pytest.raises(TypeError):
        P.DepthCompletion(FX, B, settings={"robust": "none"})
    with pytest.raises(TypeError):
        P.collision_points(np.ones((480, 640), np.float32), [0, 0, 1], __import__("nova._core.geometry").
                           _core.geometry.PinholeIntrinsics(), __import__("nova._core.geometry").
                           _core.geometry.CameraExtrinsics(), [1, 0, 0, 0], [0, 0, 0], settings=3)


def _adversarial_frames():
    rng = np.random.default_rng(11)
    true, rel = smooth_scene(rng)
    one = np.zeros_like(true, dtype=np.float32)
    one[10, 10] = 3.0
    checker = np.where((np.indices(true.shape).sum(0) % 2) == 0, 2.0, 9.0).astype(np.float32)
    return {
        "all_invalid": (np.zeros_like(rel), rel),
        "all_nan_stereo": (np.full_like(rel, np.nan), rel),
        "all_nan_rel": (true.astype(np.float32), np.full_like(rel, np.nan)),
        "inf_everywhere": (np.full_like(rel, np.inf), np.full_like(rel, -np.inf)),
        "constant_depth": (np.full_like(rel, 4.0), rel),
        "constant_rel": (true.astype(np.float32), np.full_like(rel, 0.2)),
        "one_valid_pixel": (one, rel),
        "checkerboard_speckles": (checker, rel),
        "huge_rel": (true.astype(np.float32), (rel * 1e6).astype(np.float32)),
        "tiny_rel": (true.astype(np.float32), (rel * 1e-6).astype(np.float32)),
    }


@pytest.mark.parametrize("name", sorted(_adversarial_frames()))
def test_matches_reference_on_adversarial_frames(name):
    stereo, rel = _adversarial_frames()[name]
    native, ref = pair(min_valid_px=20)
    good_stereo, good_rel = smooth_scene(np.random.default_rng(12))
    # With Δ_rel scaled by 1e±6 the data leave a (or c) numerically unobservable: compare one frame's maps, not θ.
    scaled = name in {"huge_rel", "tiny_rel"}
    frames = [(stereo, rel)] if scaled else [(stereo, rel), (good_stereo.astype(np.float32), good_rel), (stereo, rel)]
    for s, r in frames:  # adversarial (no history), a good frame, adversarial again (last good)
        out, rep = native.complete(s, r)
        out_r, rep_r = ref.complete(s, r)
        assert_equivalent(out, rep, out_r, rep_r, coefficients=not scaled)
        assert np.all(np.isfinite(out))


def test_fit_stride_fits_the_decimated_image_and_applies_to_every_pixel():
    rng = np.random.default_rng(5)
    _, rel = smooth_scene(rng, 61, 83)  # sizes not divisible by the stride
    abc = (2.0, 25.0, 0.3)
    stereo = stereo_from(rel, abc)
    stereo[rng.random(stereo.shape) < 0.3] = 0.0  # holes
    s = 3
    strided = P.DepthCompletion(FX, B, P.DepthCompletionSettings(fit_stride=s, smoothing_alpha=1.0, robust="none",
                                                                 speckle_max_px=0))
    out, rep = strided.complete(stereo, rel)
    # The same fit as a full-resolution fit of the decimated frame …
    sub = P.DepthCompletion(FX, B, P.DepthCompletionSettings(smoothing_alpha=1.0, robust="none", speckle_max_px=0))
    _, rep_sub = sub.complete(np.ascontiguousarray(stereo[::s, ::s]), np.ascontiguousarray(rel[::s, ::s]))
    assert rep.n_valid == rep_sub.n_valid == int((stereo[::s, ::s] > 0).sum())
    assert (rep.a, rep.b, rep.c) == (rep_sub.a, rep_sub.b, rep_sub.c)
    np.testing.assert_allclose([rep.a, rep.b, rep.c], abc, rtol=1e-3, atol=1e-3)
    # … applied to every pixel, holes included.
    full = P.DepthCompletion(FX, B, P.DepthCompletionSettings(smoothing_alpha=1.0, robust="none", speckle_max_px=0))
    out_full, _ = full.complete(stereo, rel)
    assert out.shape == stereo.shape and rep.n_completed == out.size
    np.testing.assert_allclose(out, out_full, rtol=1e-4)
    assert strided.settings.fit_stride == s


def test_fit_stride_scales_the_pixel_thresholds_and_is_validated():
    rng = np.random.default_rng(6)
    _, rel = smooth_scene(rng)
    stereo = stereo_from(rel, (0.0, 30.0, 0.0))
    stereo[:, :] = 0.0
    stereo[:10, :10] = 5.0  # a 10 × 10 block: 25 pixels of the stride-2 image
    dc = P.DepthCompletion(FX, B, P.DepthCompletionSettings(fit_stride=2, min_valid_px=80))
    _, rep = dc.complete(stereo, rel)  # 25 decimated px ≥ ⌈80 / 4⌉ = 20
    assert rep.n_valid == 25 and rep.status != "too_few_pixels"
    _, rep = P.DepthCompletion(FX, B, P.DepthCompletionSettings(fit_stride=2, min_valid_px=120)).complete(stereo, rel)
    assert rep.status == "too_few_pixels"  # 25 < ⌈120 / 4⌉ = 30
    for bad in (0, 17):
        with pytest.raises(ValueError, match="fit_stride"):
            P.DepthCompletionSettings(fit_stride=bad)


# ---------------------------------------------------------------- degenerate Δ_rel and flat fits (issue 14)
# Each case is built so that its outcome is decided with a margin of decades, never by the sign of a rounding error:
# a flat fit's ±1e-15 slope against a 1 % tolerance, a relative spread of ≤ 1e-6 against 1e-4, an exactly rank-2
# normal matrix (λ_min / λ_max ≈ 1e-16) against 1e-12.

def _rel_with_spread(spread, mean, h=H, w=W):
    """Δ_rel = mean · (1 + spread · t), t from 0 to 1 across the image (float32: ≤ 1e-7 relative collapses)."""
    t = np.linspace(0.0, 1.0, h * w).reshape(h, w)
    return (mean * (1.0 + spread * t)).astype(np.float32)


def _two_level_rel(mean, h=H, w=W):
    rel = np.full((h, w), mean, np.float32)
    rel[:, w // 2:] = np.float32(mean * 2.0)
    return rel


def _degenerate_case(name, mean=0.25, depth=4.0):
    """(stereo, rel, expected status, expected source on a first frame, expected completed depth or None)."""
    _, smooth_rel = smooth_scene(np.random.default_rng(21))
    if name == "constant_depth":  # a wall at constant depth, a mono network that varies across it
        return np.full((H, W), depth, np.float32), smooth_rel * np.float32(mean / 0.25), "ok", "fit", depth
    if name == "constant_depth_two_level_rel":  # singular quadratic, flat linear fit
        return np.full((H, W), depth, np.float32), _two_level_rel(mean), "singular", "linear_fallback", depth
    if name == "two_level_rel":  # two surfaces at two depths: the linear fit through both
        rel = _two_level_rel(mean)
        stereo = np.where(rel > mean * 1.5, depth / 2.0, depth).astype(np.float32)
        return stereo, rel, "singular", "linear_fallback", stereo
    if name == "constant_rel":
        return np.full((H, W), depth, np.float32), np.full((H, W), mean, np.float32), "rank_deficient", "none", None
    spread = {"spread_1e-6": 1e-6, "spread_1e-9": 1e-9, "spread_1e-12": 1e-12}[name]
    rel = _rel_with_spread(spread, mean)
    stereo = (depth * mean / rel.astype(np.float64)).astype(np.float32)  # consistent with Δ_rel, but unobservable
    return stereo, rel, "rank_deficient", "none", None


DEGENERATE = ["constant_depth", "constant_depth_two_level_rel", "two_level_rel", "constant_rel", "spread_1e-6",
              "spread_1e-9", "spread_1e-12"]


def _check_degenerate(name, mean, robust, depth=4.0):
    stereo, rel, status, source, expected = _degenerate_case(name, mean, depth)
    native, ref = pair(min_valid_px=50, robust=robust, smoothing_alpha=1.0)
    out, rep = native.complete(stereo, rel)
    out_r, rep_r = ref.complete(stereo, rel)
    assert (rep.status, rep.source) == (status, source), name
    assert (rep_r.status, rep_r.source) == (status, source), name
    assert_equivalent(out, rep, out_r, rep_r)
    if expected is None:
        assert np.all(out == 0) and np.all(out_r == 0)
    else:
        np.testing.assert_allclose(out, expected, rtol=1e-4)
        np.testing.assert_allclose(out_r, expected, rtol=1e-4)
    # After a good frame the degenerate frame keeps (rank_deficient) or updates (the others) the coefficients.
    good_depth, good_rel = smooth_scene(np.random.default_rng(22))
    native.complete(good_depth.astype(np.float32), good_rel)
    ref.complete(good_depth.astype(np.float32), good_rel)
    theta = native.coefficients
    out, rep = native.complete(stereo, rel)
    out_r, rep_r = ref.complete(stereo, rel)
    assert rep.status == rep_r.status == status
    assert rep.source == rep_r.source == ("last_good" if source == "none" else source)
    assert_equivalent(out, rep, out_r, rep_r)
    if source == "none":
        assert native.coefficients == theta


@pytest.mark.parametrize("robust", ["none", "huber"])
@pytest.mark.parametrize("name", DEGENERATE)
def test_degenerate_relative_disparity_has_one_defined_outcome(name, robust):
    _check_degenerate(name, 0.25, robust)


@settings(max_examples=60, deadline=None)
@given(name=st.sampled_from(DEGENERATE), log_mean=st.floats(-3.0, 3.0), robust=st.sampled_from(["none", "huber"]),
       depth=st.floats(1.0, 15.0))
def test_degenerate_relative_disparity_agrees_with_the_reference_at_any_scale(name, log_mean, robust, depth):
    """Any Δ_rel offset (a network's raw output ranges from 1e-3 to 1e3) and any wall depth."""
    _check_degenerate(name, 10.0 ** log_mean, robust, depth)


@pytest.mark.parametrize("drop, status", [(0.002, "ok"), (0.05, "non_monotonic")])
def test_flatness_is_a_tolerance_on_the_fall_across_the_observed_range(drop, status):
    """A fit that falls by 0.2 % of the mean disparity across the whole Δ_rel range is flat (accepted); one that
    falls by 5 % is decreasing (its linear fit falls too: the last good coefficients stay)."""
    rel = np.tile(np.linspace(0.2, 0.6, W, dtype=np.float32), (H, 1))
    u = (rel.astype(np.float64) - 0.2) / 0.4
    disp = 20.0 * (1.0 - drop * u)  # mean disparity ≈ 20 px, falling by drop × 20 px across the range
    stereo = (FB / disp).astype(np.float32)
    native, ref = pair(min_valid_px=50, robust="none", smoothing_alpha=1.0)
    out, rep = native.complete(stereo, rel)
    out_r, rep_r = ref.complete(stereo, rel)
    assert rep.status == rep_r.status == status
    assert_equivalent(out, rep, out_r, rep_r)
    if status == "ok":
        np.testing.assert_allclose(out, stereo, rtol=1e-4)
    else:
        assert rep.source == "none" and np.all(out == 0)


def test_spread_and_flatness_settings_are_validated_and_used():
    s = P.DepthCompletionSettings(min_relative_spread=0.0, flat_tolerance=0.0)
    assert (s.min_relative_spread, s.flat_tolerance) == (0.0, 0.0)
    for bad in (-1e-3, 1.0, float("nan")):
        with pytest.raises(ValueError, match="min_relative_spread"):
            P.DepthCompletionSettings(min_relative_spread=bad)
        with pytest.raises(ValueError, match="flat_tolerance"):
            P.DepthCompletionSettings(flat_tolerance=bad)
    # With the spread check off, a 1e-6 spread reaches the normal equations (and is singular or fitted there).
    stereo, rel, *_ = _degenerate_case("spread_1e-6")
    _, rep = P.DepthCompletion(FX, B, P.DepthCompletionSettings(min_valid_px=50, min_relative_spread=0.0)).complete(
        stereo, rel)
    assert rep.status != "rank_deficient"
