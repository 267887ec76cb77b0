"""Histogram-mode target depth and its baselines: native kernels against the numpy reference, invariants, errors."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from nova._core import perception as P
from nova.perception import reference as R

H, W = 48, 64


def same(native, ref):
    assert native.valid == ref.valid and native.status == ref.status
    assert native.count == ref.count and native.n_valid == ref.n_valid
    assert native.fraction == pytest.approx(ref.fraction, abs=1e-12)
    if ref.valid:
        assert native.depth_m == pytest.approx(ref.depth_m, rel=1e-12, abs=1e-12)
    else:
        assert native.depth_m is None and not native


def check_all(depth, box, **kw):
    same(P.histogram_depth(depth, box, **kw), R.histogram_depth(depth, box, **kw))
    lim = {k: kw[k] for k in ("min_depth_m", "max_depth_m") if k in kw}
    same(P.mean_depth(depth, box, **lim), R.mean_depth(depth, box, **lim))
    same(P.center_pixel_depth(depth, box, **lim), R.center_pixel_depth(depth, box, **lim))


def noisy_map(rng, h=H, w=W):
    d = rng.uniform(-1.0, 25.0, (h, w)).astype(np.float32)
    special = rng.random((h, w))
    d[special < 0.05] = np.nan
    d[(special >= 0.05) & (special < 0.08)] = np.inf
    d[(special >= 0.08) & (special < 0.1)] = -np.inf
    d[(special >= 0.1) & (special < 0.15)] = 0.0
    return d


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1),
       box=st.tuples(st.floats(-40, 110), st.floats(-40, 90), st.floats(0, 90), st.floats(0, 70)),
       bin_m=st.sampled_from([0.01, 0.15, 0.5, 3.0, 1000.0]),
       estimate=st.sampled_from(["bin_mean", "bin_centre"]))
def test_matches_reference_on_random_maps(seed, box, bin_m, estimate):
    depth = noisy_map(np.random.default_rng(seed))
    check_all(depth, box, bin_m=bin_m, estimate=estimate)


def _adversarial():
    rng = np.random.default_rng(3)
    one = np.zeros((H, W), np.float32)
    one[20, 30] = 4.2
    quantised = np.round(rng.uniform(0.3, 20, (H, W)) / 0.15).astype(np.float32) * np.float32(0.15) + np.float32(0.3)
    return {
        "all_invalid": (np.zeros((H, W), np.float32), (32, 24, 40, 30)),
        "all_nan": (np.full((H, W), np.nan, np.float32), (32, 24, 40, 30)),
        "all_inf": (np.full((H, W), np.inf, np.float32), (32, 24, 40, 30)),
        "constant": (np.full((H, W), 7.0, np.float32), (32, 24, 40, 30)),
        "box_off_image_right": (np.full((H, W), 7.0, np.float32), (500, 24, 40, 30)),
        "box_off_image_left": (np.full((H, W), 7.0, np.float32), (-30, 24, 40, 30)),
        "box_partly_outside": (noisy_map(rng), (60, 45, 40, 30)),
        "one_valid_pixel": (one, (30, 20, 30, 30)),
        "zero_size_box": (noisy_map(rng), (10.5, 10.5, 0, 0)),
        "whole_image_box": (noisy_map(rng), (32, 24, 1e6, 1e6)),
        "at_the_range_limits": (np.array([[0.3, 20.0, 0.2999, 20.0001]] * 4, np.float32), (2, 2, 4, 4)),
        "bin_edges": (quantised, (32, 24, 64, 48)),
    }


@pytest.mark.parametrize("name", sorted(_adversarial()))
@pytest.mark.parametrize("bin_m", [0.15, 1e4])
def test_matches_reference_on_adversarial_inputs(name, bin_m):
    depth, box = _adversarial()[name]
    check_all(depth, box, bin_m=bin_m)


def test_no_estimate_is_explicit():
    off = P.histogram_depth(np.full((H, W), 5.0, np.float32), (1000, 1000, 10, 10))
    assert not off.valid and off.status == "box_outside" and off.depth_m is None and off.count == 0
    empty = P.histogram_depth(np.full((H, W), np.nan, np.float32), (30, 20, 10, 10))
    assert not empty.valid and empty.status == "no_valid_pixel" and empty.depth_m is None
    assert P.mean_depth(np.zeros((H, W), np.float32), (30, 20, 10, 10)).depth_m is None
    assert P.center_pixel_depth(np.zeros((H, W), np.float32), (30, 20, 10, 10)).status == "no_valid_pixel"


@settings(max_examples=50, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), target=st.floats(1.0, 15.0), clutter=st.floats(0.0, 0.4),
       slope=st.floats(-0.002, 0.002))
def test_mode_of_planar_target_with_clutter_is_within_one_bin(seed, target, clutter, slope):
    """A box holding a (slightly slanted) planar target plus up to 40 % background clutter spread over the range."""
    rng = np.random.default_rng(seed)
    h, w = 120, 80
    x = np.arange(w)[None, :] - w / 2
    depth = np.broadcast_to(target + slope * x, (h, w)).astype(np.float32).copy()
    depth += rng.normal(0, 0.01, depth.shape).astype(np.float32)
    mask = rng.random(depth.shape) < clutter
    depth[mask] = rng.uniform(0.3, 20.0, mask.sum())
    est = P.histogram_depth(depth, (w / 2, h / 2, w, h), bin_m=0.15)
    assert est.valid
    assert abs(est.depth_m - target) <= 0.15
    assert est.fraction >= 0.25


def test_thin_pole_occlusion_keeps_histogram_on_the_target():
    """The seed's ablation: a thin pole crossing the box in front of the target, through the box centre."""
    h, w = 480, 640
    depth = np.full((h, w), 15.0, np.float32)          # background
    box = (320.0, 240.0, 120.0, 240.0)
    depth[120:360, 260:380] = 6.0                        # target
    depth[:, 316:326] = 2.0                              # 10-px pole through the centre, in front
    rng = np.random.default_rng(0)
    depth[rng.random(depth.shape) < 0.05] = 0.0          # stereo holes
    depth[240, 320] = 2.0                                # (not one at the centre pixel)
    hist = P.histogram_depth(depth, box)
    centre = P.center_pixel_depth(depth, box)
    mean = P.mean_depth(depth, box)
    assert hist.valid and abs(hist.depth_m - 6.0) < 0.15
    assert centre.valid and abs(centre.depth_m - 2.0) < 1e-6  # the baseline sees the pole
    assert mean.valid and abs(mean.depth_m - 6.0) > 0.15     # the mean is dragged toward it
    assert hist.fraction > 0.9


def test_bin_centre_and_bin_mean():
    depth = np.full((10, 10), 5.04, np.float32)
    centre = P.histogram_depth(depth, (5, 5, 10, 10), bin_m=0.15, estimate="bin_centre")
    mean = P.histogram_depth(depth, (5, 5, 10, 10), bin_m=0.15, estimate="bin_mean")
    k = math.floor((5.04 - 0.3) / 0.15)
    assert centre.depth_m == pytest.approx(0.3 + (k + 0.5) * 0.15)
    assert mean.depth_m == pytest.approx(5.04, abs=1e-6)


def test_preallocated_estimator_matches_the_function():
    rng = np.random.default_rng(5)
    depth = noisy_map(rng)
    est = P.HistogramDepthEstimator(P.HistogramSettings(bin_m=0.3))
    for box in [(10, 10, 20, 20), (40, 30, 50, 10), (63, 47, 4, 4)]:
        same(est.estimate(depth, box), R.histogram_depth(depth, box, bin_m=0.3))


def test_dtype_and_layout_conversions_give_the_same_answer():
    rng = np.random.default_rng(1)
    depth = noisy_map(rng)
    box = (30, 20, 30, 20)
    ref = P.histogram_depth(depth, box)
    same(P.histogram_depth(depth.astype(np.float64), box), R.histogram_depth(depth, box))
    same(P.histogram_depth(np.asfortranarray(depth), box), R.histogram_depth(depth, box))
    big = np.zeros((H, 2 * W), np.float32)
    big[:, ::2] = depth
    same(P.histogram_depth(big[:, ::2], box), R.histogram_depth(depth, box))       # strided view
    same(P.histogram_depth(depth.astype(">f4"), box), R.histogram_depth(depth, box))  # byte-swapped
    ints = np.full((H, W), 4, np.uint16)
    assert P.histogram_depth(ints, box).depth_m == pytest.approx(4.0)
    assert P.histogram_depth(depth.tolist(), box).count == ref.count


@pytest.mark.parametrize(
    "depth, box, kw, exc",
    [
        (np.full((H, W), "a"), (1, 1, 2, 2), {}, TypeError),
        (np.zeros((H, W), complex), (1, 1, 2, 2), {}, TypeError),
        (np.zeros((H, W), bool), (1, 1, 2, 2), {}, TypeError),
        (None, (1, 1, 2, 2), {}, TypeError),
        (np.zeros(10, np.float32), (1, 1, 2, 2), {}, ValueError),
        (np.zeros((4, 4, 3), np.float32), (1, 1, 2, 2), {}, ValueError),
        (np.zeros((0, 4), np.float32), (1, 1, 2, 2), {}, ValueError),
        (np.zeros((H, W), np.float32), (1, 1, 2), {}, ValueError),
        (np.zeros((H, W), np.float32), (np.nan, 1, 2, 2), {}, ValueError),
        (np.zeros((H, W), np.float32), (1, 1, -2, 2), {}, ValueError),
        (np.zeros((H, W), np.float32), "abcd", {}, TypeError),
        (np.zeros((H, W), np.float32), (1, 1, 2, 2), {"bin_m": 0.0}, ValueError),
        (np.zeros((H, W), np.float32), (1, 1, 2, 2), {"bin_m": 1e-9}, ValueError),
        (np.zeros((H, W), np.float32), (1, 1, 2, 2), {"min_depth_m": 5.0, "max_depth_m": 1.0}, ValueError),
        (np.zeros((H, W), np.float32), (1, 1, 2, 2), {"estimate": "median"}, ValueError),
    ],
)
def test_bad_input_raises_clear_errors(depth, box, kw, exc):
    with pytest.raises(exc):
        P.histogram_depth(depth, box, **kw)


def test_from_config_helpers_build_the_configured_kernels():
    from nova.config import NovaConfig
    from nova.perception import (collision_selector_from_config, depth_completion_from_config,
                                 histogram_estimator_from_config)

    cfg = NovaConfig.from_dict({"perception": {"histogram": {"bin_m": 0.3}, "obstacles": {"k": 4, "cell_px": 32},
                                               "depth_completion": {"robust": "none"}}})
    assert histogram_estimator_from_config(cfg.perception).settings.bin_m == 0.3
    dc = depth_completion_from_config(cfg.perception, cfg.camera)
    assert dc.settings.robust == "none" and dc.settings.fx == cfg.camera.fx and dc.settings.baseline_m == 0.095
    sel = collision_selector_from_config(cfg)
    assert sel.settings.k == 4 and (sel.grid_cols, sel.grid_rows) == (20, 15)
