"""The target's trail (nova.estimation.TargetTrail): dead reckoning from p_T and v_W, the d_safe crossing."""

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from nova.estimation import TargetTrail


def _fly(trail, target_W, drone_W, t):
    """Feed the trail the exact p_T = drone − target and v_W (finite differences of the drone's path)."""
    for i, ti in enumerate(t):
        v = (drone_W[i] - drone_W[i - 1]) / (t[i] - t[i - 1]) if i else np.zeros(3)
        trail.update(ti, drone_W[i] - target_W[i], v)


def _corner(t):
    """A target driving east at 5 m/s, then north after a 90° left turn at (20, 0)."""
    d = 5.0 * t
    east = np.stack([d, 0 * d, 0 * d], axis=1)
    north = np.stack([np.full_like(d, 20.0), d - 20.0, 0 * d], axis=1)
    return np.where((d <= 20.0)[:, None], east, north)


def test_trail_points_are_the_targets_past_positions_in_the_current_T():
    t = np.arange(0.0, 6.0, 0.02)
    target = _corner(t)
    drone = target + np.array([-6.0, 0.0, 1.0])  # any drone path: the trail does not depend on it
    drone[:, 1] += np.sin(t)
    trail = TargetTrail(spacing_m=0.25)
    _fly(trail, target, drone, t)
    pts = trail.points_T()
    assert len(pts) > 50
    # Every point is a past target position minus the current one (first-order integration of the exact
    # finite-difference v_W: exact up to rounding).
    past = target - target[-1]
    d = np.min(np.linalg.norm(pts[:, None, :] - past[None, :, :], axis=2), axis=1)
    assert d.max() < 1e-6
    spacing = np.linalg.norm(np.diff(pts[:, :2], axis=0), axis=1)
    assert spacing.min() >= 0.25 - 1e-9


def test_bearing_is_where_the_trail_crosses_the_circle_after_a_corner():
    t = np.arange(0.0, 5.0 + 1e-9, 0.02)  # the target is 5 m past the corner at t = 5 s
    target = _corner(t)
    trail = TargetTrail(spacing_m=0.1)
    _fly(trail, target, target + np.array([-6.0, 0.0, 0.0]), t)
    b = trail.bearing(6.0)
    # Walking back from the target at (20, 5): the trail leaves the 6 m circle on the eastbound leg, at
    # (20 − √11, 0): bearing (−√11, −5) / 6, not the line of sight.
    expected = np.array([-math.sqrt(11.0), -5.0]) / 6.0
    np.testing.assert_allclose(b, expected, atol=0.01)
    assert np.linalg.norm(b) == pytest.approx(1.0)
    # The crossing's time: the target passed (20 − √11, 0) at (20 − √11) / 5 s (the point interpolated between
    # two breadcrumbs 0.02 s apart, the time with it); the dead-reckoning error there is v_W's error since then.
    b2, t_cross = trail.crossing(6.0)
    np.testing.assert_array_equal(b2, b)
    assert t_cross == pytest.approx((20.0 - math.sqrt(11.0)) / 5.0, abs=1e-3)


def test_no_bearing_while_the_trail_is_inside_the_circle_and_points_age_out():
    trail = TargetTrail(spacing_m=0.25, max_age_s=2.0)
    assert trail.bearing(6.0) is None and len(trail.points_T()) == 0
    t = np.arange(0.0, 1.0, 0.02)  # 5 m of trail
    target = np.stack([5.0 * t, 0 * t, 0 * t], axis=1)
    _fly(trail, target, target - np.array([6.0, 0.0, 0.0]), t)
    assert trail.bearing(6.0) is None
    assert trail.bearing(3.0) == pytest.approx(np.array([-1.0, 0.0]), abs=1e-9)
    # The target stops; 3 s later every point is older than max_age_s.
    for ti in np.arange(1.0, 4.0, 0.02):
        trail.update(ti, np.array([-6.0, 0.0, 0.0]), np.zeros(3), locked=False)
    assert len(trail) == 0 and trail.bearing(3.0) is None


def test_unlocked_updates_integrate_the_drone_but_add_no_point():
    trail = TargetTrail(spacing_m=0.25)
    trail.update(0.0, [-6.0, 0.0, 0.0], [0.0, 0.0, 0.0])
    trail.update(1.0, [-6.0, 0.0, 0.0], [3.0, 0.0, 0.0], locked=False)  # the drone moved 3 m, target unseen
    assert len(trail) == 1
    trail.update(2.0, [-6.0, 0.0, 0.0], [3.0, 0.0, 0.0])  # seen again, 6 m further east
    np.testing.assert_allclose(trail.points_T(), [[-6.0, 0.0, 0.0], [0.0, 0.0, 0.0]], atol=1e-12)
    trail.reset()
    assert len(trail) == 0 and trail.bearing(1.0) is None


def test_bad_input_is_a_value_error():
    with pytest.raises(ValueError, match="spacing_m"):
        TargetTrail(spacing_m=0.0)
    with pytest.raises(ValueError, match="max_age_s"):
        TargetTrail(max_age_s=math.nan)
    with pytest.raises(ValueError, match="max_points"):
        TargetTrail(max_points=1)
    trail = TargetTrail()
    trail.update(1.0, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="p_T"):
        trail.update(2.0, [0.0, math.nan, 0.0], [0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="v_W"):
        trail.update(2.0, [0.0, 0.0, 0.0], [0.0, 0.0])
    with pytest.raises(ValueError, match="back in time"):
        trail.update(0.5, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="radius_m"):
        trail.bearing(-1.0)


@settings(max_examples=60, deadline=None)
@given(steps=st.lists(st.tuples(st.floats(-50, 50), st.floats(-50, 50), st.floats(-20, 20), st.floats(-20, 20),
                                st.booleans()), min_size=1, max_size=40),
       radius=st.floats(0.1, 30.0))
def test_fuzz_bearing_is_a_unit_vector_or_none(steps, radius):
    trail = TargetTrail(spacing_m=0.25)
    for i, (px, py, vx, vy, locked) in enumerate(steps):
        trail.update(0.1 * i, [px, py, 0.0], [vx, vy, 0.0], locked=locked)
    b = trail.bearing(radius)
    assert b is None or (b.shape == (2,) and np.all(np.isfinite(b)) and abs(np.linalg.norm(b) - 1.0) < 1e-9)
