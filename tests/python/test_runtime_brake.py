"""nova.runtime.brake: the failsafe hold's brake on the pipeline's velocity over the ground, closed loop while IMU
samples arrive and carried forward by the flight controller's attitude when they stop, on a point-mass drone whose
tilt follows the command with a lag (no sleeps, an explicit clock)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from nova.rotations import rotation_matrix, thrust_axis_tilt
from nova.runtime.brake import Brake
from nova.runtime.thrust import GRAVITY_MPS2 as G

DT = 0.02  # the 50 Hz control tick


def tilted(a_xy) -> np.ndarray:
    """The attitude [w, x, y, z] (yaw 0) whose thrust axis lies along (a_x, a_y, g)."""
    return thrust_axis_tilt(a_xy, G)


def fly(brake, v0, seconds, *, observe_s, drag=0.0, lag_s=0.1):
    """The drone at v0 (m/s, horizontal) flies the brake's command for ``seconds``: its horizontal acceleration
    follows the command with a first-order lag and loses ``drag`` × v (1/s; rotor drag, unknown to the brake).
    The brake observes the true velocity on every tick for the first ``observe_s`` (the pipeline's filter on IMU
    samples), then only the attitude. Returns (times, velocities, positions) per tick."""
    v, a_act, x = np.asarray(v0, dtype=float).copy(), np.zeros(2), np.zeros(2)
    ts, vs, xs = [], [], []
    for k in range(int(round(seconds / DT))):
        t = k * DT
        if t < observe_s:
            brake.observe(t, v, 0.1)  # the filter sure of it to 0.1 m/s: s* is stop_speed
        a_cmd = brake.command(t, tilted(a_act))
        a_act = a_act + (a_cmd - a_act) * min(1.0, DT / lag_s)
        v = v + DT * (a_act - drag * v)
        x = x + DT * v
        ts.append(t)
        vs.append(v.copy())
        xs.append(x.copy())
    return np.array(ts), np.array(vs), np.array(xs)


def test_closed_loop_on_the_filter_brings_6_mps_to_rest():
    t, v, x = fly(Brake(3.0), [6.0, 0.0], 8.0, observe_s=8.0)
    speed = np.linalg.norm(v, axis=1)
    assert speed[-1] < 0.35  # down to stop_speed (0.3 m/s), approached from above
    assert v[:, 0].min() > 0.0  # never driven backwards
    # 3 m/s² until 3.3 m/s (4.5 m), then v' = −(v − 0.3) (3 m), the tilt's 0.1 s lag and 0.3 m/s left at
    # stop_speed: ≈ 9.4 m measured, against 48 m coasting
    assert x[-1, 0] < 11.0


def test_without_imu_the_estimate_carried_on_the_attitude_stops_the_drone():
    """The IMU stops with the camera (one stream): observed for 0.1 s, then only the attitude. Rotor drag (0.3/s,
    the simulator's plant) that the brake does not know stops the drone a little before the prediction does."""
    coast_t, coast_v, coast_x = fly(Brake(0.0), [6.0, 0.0], 6.0, observe_s=0.1, drag=0.3)
    t, v, x = fly(Brake(3.0), [6.0, 0.0], 6.0, observe_s=0.1, drag=0.3)
    assert np.linalg.norm(coast_v[-1]) > 0.9  # drag alone leaves 1.0 m/s after 6 s, 17 m on
    # a reverse of < 1 m/s from the drag the prediction leaves out (0.62 m/s measured; 2.8 m on, net)
    assert v[:, 0].min() > -1.0 and np.linalg.norm(v[-1]) < 1.0
    assert x[-1, 0] < 0.6 * coast_x[-1, 0]


def test_the_brake_stops_at_what_the_estimate_is_sure_of():
    """Down to s* = 2σ along v̂ and no further; σ read along v̂ from the covariance (a street: known across,
    not along)."""
    level = np.array([1.0, 0.0, 0.0, 0.0])
    b = Brake(3.0, sigmas=2.0, dead_reckoning_s=1.0)
    b.observe(0.0, [6.0, 0.0], 2.0)  # σ 2 m/s: slow to 4 m/s
    assert b.std == pytest.approx(2.0) and b.command(0.0, level)[0] == pytest.approx(-2.0)
    b.observe(0.02, [3.0, 0.0], 2.0)  # below 2σ: it does not say which way the drone moves
    assert np.all(b.command(0.02, level) == 0.0)
    street = np.diag([2.0 ** 2, 0.1 ** 2])  # x along the street: unknown; y across: known
    b.observe(0.04, [3.0, 0.0], street)
    assert np.all(b.command(0.04, level) == 0.0)
    b.observe(0.04, [0.0, 3.0], street)
    assert b.std == pytest.approx(0.1) and b.command(0.04, level)[1] == pytest.approx(-2.7)
    b.observe(0.04, [6.0, 0.0], np.inf)  # no covariance: level
    assert np.all(b.command(0.06, level) == 0.0)


def test_no_brake_on_an_unknown_velocity_or_past_the_dead_reckoning():
    level = np.array([1.0, 0.0, 0.0, 0.0])
    b = Brake(3.0, dead_reckoning_s=1.0)
    b.observe(0.04, [6.0, 0.0], 0.5)
    assert b.command(0.06, level)[0] == pytest.approx(-3.0)
    assert np.all(b.command(1.05, level) == 0.0)  # 1 s without an estimate: level
    b.observe(2.0, [0.2, 0.0], 0.05)  # at rest (below stop_speed)
    assert np.all(b.command(2.02, level) == 0.0)
    off = Brake(0.0)
    off.observe(0.0, [6.0, 0.0], 0.1)
    assert np.all(off.command(0.02, level) == 0.0)
    assert np.all(Brake(3.0).command(0.0, level) == 0.0)  # nothing observed yet


def test_the_brake_points_against_the_velocity_and_is_bounded():
    b = Brake(3.0, gain=1.0)
    b.observe(0.0, [3.0, -4.0], 0.2)
    a = b.command(0.0, None)
    assert np.linalg.norm(a) == pytest.approx(3.0) and np.dot(a, [3.0, -4.0]) == pytest.approx(-15.0)
    b.observe(1.0, [0.6, 0.8], 0.2)  # 1 m/s, s* = 0.4 m/s: −k (|v| − s*) below the bound
    np.testing.assert_allclose(b.command(1.0, None), [-0.36, -0.48])


def test_the_tilt_puts_the_thrust_axis_along_the_acceleration_and_g():
    for a in ([3.0, 0.0], [-1.0, 2.5], [0.0, -9.81]):
        z_B = rotation_matrix(thrust_axis_tilt(a, G))[:, 2]
        np.testing.assert_allclose(z_B, np.array([a[0], a[1], G]) / np.linalg.norm([a[0], a[1], G]), atol=1e-12)
    np.testing.assert_allclose(thrust_axis_tilt([0.0, 0.0]), [1.0, 0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="a_xy"):
        thrust_axis_tilt([1.0, math.inf])


def test_bad_input_is_refused_or_ignored():
    for kw in ({"accel_max": math.nan}, {"accel_max": 3.0, "gain": 0.0}, {"accel_max": 3.0, "sigmas": -1.0},
               {"accel_max": 3.0, "dead_reckoning_s": -1.0}, {"accel_max": "3"}):
        with pytest.raises(ValueError):
            Brake(**kw)
    b = Brake(3.0)
    b.observe(0.0, [6.0, 0.0], 0.2)
    b.observe(0.1, [math.nan, 0.0], 0.2)  # a non-finite estimate is not an estimate
    b.observe(0.1, "fast", 0.2)
    np.testing.assert_allclose(b.velocity, [6.0, 0.0])
    with pytest.raises(ValueError, match="q_WB"):
        b.command(0.2, [1.0, 0.0, math.nan, 0.0])
