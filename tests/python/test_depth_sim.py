"""The simulated monocular relative disparity: monotone in the true disparity, unknown scale, no holes."""

import numpy as np
import pytest

from nova.depth import RelativeDisparity, SimulatedRelativeDisparity
from nova.sensors import CameraFrame, SimTruth


def ramp_frame():
    z = np.tile(np.linspace(1.0, 30.0, 640, dtype=np.float32), (480, 1))
    z[:40] = np.inf  # sky
    return CameraFrame(0.0, None, np.zeros_like(z), SimTruth(z, np.zeros(z.shape, np.int32)))


def test_shape_no_holes_and_monotone():
    be = SimulatedRelativeDisparity(seed=1)
    assert isinstance(be, RelativeDisparity)
    f = ramp_frame()
    r = be.relative_disparity(f)
    assert r.shape == (480, 640) and r.dtype == np.float32
    assert np.all(np.isfinite(r)) and np.all(r >= 0)
    row = r[200]
    # Monotone up to noise: decreasing with depth, rank correlation with 1/z ≈ 1.
    ranks = np.argsort(np.argsort(row))
    assert np.corrcoef(ranks, np.arange(640)[::-1])[0, 1] > 0.99
    assert row[:50].mean() > 5 * row[-50:].mean()
    assert r[:40].max() < r[200, -1] + 0.05  # sky is the farthest


def test_scale_is_unknown_and_the_distortion_is_not_linear():
    f = ramp_frame()
    a = SimulatedRelativeDisparity(seed=1).relative_disparity(f)[200]
    b = SimulatedRelativeDisparity(seed=2).relative_disparity(f)[200]
    assert abs(a.mean() / b.mean() - 1.0) > 0.05
    d = 1.0 / f.sim_truth.depth_m[200]
    fit = np.polyfit(d, a, 1)
    assert np.abs(np.polyval(fit, d) - a).max() > 0.005  # not an affine function of the true disparity


def test_needs_sim_truth_and_checks_settings():
    with pytest.raises(ValueError, match="sim_truth"):
        SimulatedRelativeDisparity().relative_disparity(CameraFrame(0.0, None, np.zeros((4, 4), np.float32)))
    with pytest.raises(ValueError, match="gain_noise"):
        SimulatedRelativeDisparity(gain_noise=2.0)
