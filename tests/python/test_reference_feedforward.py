"""Disturbance feed-forward in the reference, the disturbance observer, the field-of-view climb, the range barrier
point and the rate-command lead of the pipeline's NMPC controller (docs/control.md)."""

import math

import numpy as np
import pytest

from nova._core import geometry as g
from nova.config import NovaConfig
from nova.control import (
    DisturbanceObserver,
    QuadrotorParams,
    fov_extra_height,
    make_reference,
    nmpc_from_config,
    rk4_step,
)

P = QuadrotorParams()
G = 9.81


def _R(q):
    w, x, y, z = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def test_zero_disturbance_is_the_seed_reference():
    q = g.yaw_quat(0.3)
    a = make_reference([7.0, 2.0, 1.0], q, 0.4, d_safe=6.0, vertical_offset=1.0)
    b = make_reference([7.0, 2.0, 1.0], q, 0.4, d_safe=6.0, vertical_offset=1.0, a_dist_T=[0.0, 0.0, 0.0])
    np.testing.assert_array_equal(a, b)


def test_disturbance_shifts_nodes_and_tilts_the_thrust_axis():
    a = np.array([1.5, -2.0, 0.5])
    q = g.yaw_quat(2.0)
    dt, N = 0.2, 10
    r0 = make_reference([8.0, 3.0, 0.5], q, 3.0, d_safe=8.0)
    r = make_reference([8.0, 3.0, 0.5], q, 3.0, d_safe=8.0, a_dist_T=a)
    assert r.shape == (N + 1, 13)
    tk = np.arange(N + 1) * dt
    np.testing.assert_allclose(r[:, 0:3], r0[:, 0:3] - 0.5 * tk[:, None] ** 2 * a, atol=1e-12)
    np.testing.assert_allclose(r[:, 3:6], -tk[:, None] * a, atol=1e-12)
    qr = r[0, 6:10]
    assert abs(np.linalg.norm(qr) - 1.0) < 1e-12
    z_axis = _R(qr)[:, 2]
    want = np.array([-a[0], -a[1], G - a[2]])
    np.testing.assert_allclose(z_axis, want / np.linalg.norm(want), atol=1e-9)
    # The heading is the yaw-only reference's: body x projected on the ground points along ψ̄.
    x_axis = _R(qr)[:, 0]
    x0 = _R(r0[0, 6:10])[:, 0]
    assert math.atan2(x_axis[1], x_axis[0]) == pytest.approx(math.atan2(x0[1], x0[0]), abs=1e-9)
    assert np.dot(qr, q) >= 0.0  # same hemisphere as the current attitude


def test_extra_height_raises_the_goal():
    r = make_reference([8.0, 0.0, 0.0], g.yaw_quat(math.pi), 5.0, d_safe=8.0, vertical_offset=1.0, extra_height=2.5)
    assert r[0, 2] == pytest.approx(3.5)


@pytest.mark.parametrize("kw", [dict(a_dist_T=[np.nan, 0.0, 0.0]), dict(a_dist_T=[0.0, 0.0, 9.0]),
                                dict(a_dist_T=[0.0, 0.0]), dict(extra_height=math.inf)])
def test_bad_feedforward_input_raises(kw):
    with pytest.raises((ValueError, TypeError)):
        make_reference([8.0, 0.0, 0.0], g.yaw_quat(0.0), 1.0, **kw)


def _closed_loop(d_true, d_ff, steps=200):
    """The NMPC on its own model plus a constant acceleration d_true (m/s², T) at 50 Hz, the reference fed d_ff."""
    cfg = NovaConfig()
    mpc = nmpc_from_config(cfg)
    x = np.zeros(13)
    x[0:3] = [6.0, 0.0, 0.0]
    x[6:10] = g.yaw_quat(math.pi)
    dt = 0.02
    for i in range(steps):
        ref = make_reference(x[0:3], x[6:10], 5.0, d_safe=6.0, a_dist_T=d_ff)
        res = mpc.solve(x, ref, None)
        assert res.ok
        x = np.asarray(rk4_step(x, res.u0, dt, P), dtype=float)
        x[6:10] /= np.linalg.norm(x[6:10])
        x[0:3] += 0.5 * d_true * dt * dt
        x[3:6] += d_true * dt
    return x


def test_feedforward_removes_the_steady_lag_of_a_constant_disturbance():
    d = np.array([3.0, 0.0, -0.5])  # e.g. drag pulling the drone away from the target, 5 % heavier
    x_without = _closed_loop(d, np.zeros(3))
    x_with = _closed_loop(d, d)
    err_without = np.linalg.norm(x_without[0:3] - [6.0, 0.0, 0.0])
    err_with = np.linalg.norm(x_with[0:3] - [6.0, 0.0, 0.0])
    assert err_without > 0.3
    assert err_with < 0.25 * err_without
    assert np.linalg.norm(x_with[3:6]) < 0.2


def test_observer_finds_the_drone_disturbance_from_the_imu():
    obs = DisturbanceObserver(1.3, bandwidth_rad_s=1.5, max_mps2=6.0, imu_bandwidth_rad_s=5.0)
    q = g.yaw_quat(0.7)
    thrust = 1.3 * G
    drag_B = np.array([-1.2, 0.4, -0.3])
    f_B = np.array([0.0, 0.0, thrust / 1.3]) + drag_B  # specific force = thrust/m + drag (body)
    v = np.zeros(3)
    for i in range(200):
        obs.set_thrust(thrust)
        v = v + 0.02 * (_R(q) @ drag_B)  # the hovering drone drifts with the drag
        d = obs.update(0.02 * i, v, q, f_B)
    np.testing.assert_allclose(obs.d_drone, _R(q) @ drag_B, atol=1e-6)
    np.testing.assert_allclose(d, _R(q) @ drag_B, atol=0.05)
    np.testing.assert_allclose(obs.d_target, 0.0, atol=0.05)


def test_observer_finds_the_target_acceleration_from_v_T():
    obs = DisturbanceObserver(1.3, bandwidth_rad_s=1.5)
    q = g.yaw_quat(0.0)
    a_target = np.array([0.0, 2.0, 0.0])
    f_B = np.array([0.0, 0.0, G])
    for i in range(400):  # 8 s: the hovering drone sees the relative velocity v_T = −a_target t
        obs.set_thrust(1.3 * G)
        d = obs.update(0.02 * i, -a_target * 0.02 * i, q, f_B)
    np.testing.assert_allclose(d, -a_target, atol=0.05)


def test_observer_clips_and_checks_input():
    obs = DisturbanceObserver(1.3, max_mps2=2.0)
    q = g.yaw_quat(0.0)
    for i in range(100):
        obs.set_thrust(0.0)  # free fall in the model, hover in reality: a large upward disturbance
        d = obs.update(0.02 * i, np.zeros(3), q, np.array([0.0, 0.0, G]))
    assert abs(d[2]) <= 2.0 + 1e-12 and math.hypot(d[0], d[1]) <= 2.0 + 1e-12
    with pytest.raises(ValueError):
        obs.update(3.0, [np.nan, 0.0, 0.0], q)
    with pytest.raises(ValueError):
        obs.update(3.0, [0.0, 0.0, 0.0], q, [0.0, 1.0])
    with pytest.raises(ValueError):
        DisturbanceObserver(0.0)


def test_fov_climb_geometry():
    axis_B = np.array([1.0, 0.0, 0.0])  # forward camera
    p = np.array([8.0, 0.0, 0.0])       # 8 m behind the target (target at −x of the drone)
    assert fov_extra_height(p, np.zeros(3), axis_B, 0.0, 8.0, 12.0, 4.0) == 0.0
    # Drag of 4.5 m/s² pushes the drone back (+x): the thrust axis tilts 24.6° toward the target.
    a = np.array([4.5, 0.0, 0.0])
    tilt = math.atan2(4.5, G)
    h = fov_extra_height(p, a, axis_B, 0.0, 8.0, 12.0, 10.0)
    assert h == pytest.approx(8.0 * math.tan(tilt - math.radians(12.0)), rel=1e-9)
    assert fov_extra_height(p, a, axis_B, 0.0, 8.0, 12.0, 1.0) == 1.0   # capped
    assert fov_extra_height(p, a, axis_B, 5.0, 8.0, 12.0, 4.0) == 0.0   # already high enough
    assert fov_extra_height(p, a, axis_B, 0.0, 8.0, 12.0, 0.0) == 0.0   # off
    # Braking (disturbance toward the target) tilts the camera up: never a descent.
    assert fov_extra_height(p, -a, axis_B, 0.0, 8.0, 12.0, 4.0) == 0.0


def _controller(**ctl):
    """The control stage alone: built from the configuration and explicit values, no pipeline anywhere."""
    from nova.control import NmpcController

    data = NovaConfig().model_dump(mode="json")
    for k, v in ctl.items():
        if k in data["control"]["reference"]:
            data["control"]["reference"][k] = v
        else:
            data["control"][k] = v
    return NmpcController(NovaConfig.from_dict(data), d_safe_m=6.0, vertical_offset_m=0.0,
                          optical_axis_B=_R(np.array([0.5, -0.5, 0.5, -0.5]))[:, 2])  # optical z → body x


def _tick(c, t, p, v, q, w=np.zeros(3), **inputs):
    """One control tick; a fresh measurement at t unless t_last_update is given."""
    from nova.control import ControlInput

    inputs.setdefault("t_last_update", t)
    return c.command(ControlInput(t, np.asarray(p, dtype=float), np.asarray(v, dtype=float),
                                  np.asarray(q, dtype=float), np.asarray(w, dtype=float), **inputs))


def test_closing_feedforward_keeps_only_the_push_toward_the_target():
    c = _controller(disturbance_feedforward="closing", fov_max_extra_height_m=0.0)
    p = np.array([6.0, 0.0, 0.0])  # the target lies along −x
    q = g.yaw_quat(math.pi)
    f_B = np.array([0.0, 0.0, G])
    # The target brakes at 1.5 m/s² while turning (lateral 2 m/s²): the hovering drone sees v_T grow along −x
    # (toward the target) and along −y.
    a_rel = np.array([-1.5, -2.0, 0.0])
    for i in range(100):
        _tick(c, 0.02 * i, p, a_rel * 0.02 * i, q, f_B_imu=f_B)
    np.testing.assert_allclose(c.a_dist_T, [-1.5, 0.0, 0.0], atol=0.1)
    # Accelerating away (the drone falls behind) is not fed forward.
    c2 = _controller(disturbance_feedforward="closing", fov_max_extra_height_m=0.0)
    for i in range(100):
        _tick(c2, 0.02 * i, p, -a_rel * 0.02 * i, q, f_B_imu=f_B)
    np.testing.assert_array_equal(c2.a_dist_T, np.zeros(3))


def test_target_and_drone_closing_feedforward_take_their_parts():
    """'target': the target's whole estimated acceleration (away and sideways too); 'drone+closing': the drone's own
    disturbance from the IMU (here a 1 m/s² push along +y that the thrust does not explain) plus the closing part."""
    p = np.array([6.0, 0.0, 0.0])
    q = g.yaw_quat(math.pi)
    a_rel = np.array([1.5, -2.0, 0.0])  # the target accelerates away (along +x in T) and turns
    target = _controller(disturbance_feedforward="target", fov_max_extra_height_m=0.0)
    for i in range(100):
        _tick(target, 0.02 * i, p, a_rel * 0.02 * i, q, f_B_imu=np.array([0.0, 0.0, G]))
    np.testing.assert_allclose(target.a_dist_T, a_rel, atol=0.1)
    both = _controller(disturbance_feedforward="drone+closing", fov_max_extra_height_m=0.0)
    R = _R(q)
    f_B = R.T @ np.array([0.0, 1.0, G])  # specific force with an unexplained 1 m/s² along +y of T
    for i in range(100):
        _tick(both, 0.02 * i, p, -a_rel * 0.02 * i, q, f_B_imu=f_B)
    # The drone's own part (≈ +1 m/s² along y), and the target's braking toward the drone (−1.5 along x): the
    # target's sideways part is not fed forward.
    np.testing.assert_allclose(both.a_dist_T[:2], [-1.5, 1.0], atol=0.15)


def test_closing_feedforward_is_bounded_and_off_while_the_estimate_coasts():
    c = _controller(disturbance_feedforward="closing", fov_max_extra_height_m=0.0)
    p = np.array([6.0, 0.0, 0.0])
    q = g.yaw_quat(math.pi)
    f_B = np.array([0.0, 0.0, G])
    a_rel = np.array([-40.0, 0.0, 0.0])  # a glitch: 40 m/s² toward the target
    for i in range(60):
        _tick(c, 0.02 * i, p, a_rel * 0.02 * i, q, f_B_imu=f_B)
    assert np.linalg.norm(c.a_dist_T) == pytest.approx(c.observer.max_mps2)  # clipped, like the other parts
    # no measurement for 0.2 s: v_T is the UKF's prediction, nothing is fed forward
    _tick(c, 1.4, p, a_rel * 1.4, q, f_B_imu=f_B, t_last_update=0.02 * 59)
    np.testing.assert_array_equal(c.a_dist_T, np.zeros(3))
    _tick(c, 1.42, p, a_rel * 1.42, q, f_B_imu=f_B, t_last_update=None)  # never measured: nothing either
    np.testing.assert_array_equal(c.a_dist_T, np.zeros(3))


def test_rate_command_lead_of_one_dt_is_the_nmpc_command():
    x = np.zeros(13)
    x[0:3] = [7.0, 1.0, 0.5]
    x[6:10] = g.yaw_quat(math.pi)
    outs = []
    for lead in (0.2, 0.3):
        c = _controller(rate_command_lead_s=lead, disturbance_feedforward="off",
                        fov_max_extra_height_m=0.0)
        out = _tick(c, 0.0, x[0:3], x[3:6], x[6:10], x[10:13])
        outs.append((out, c.last_result))
    (o2, r2), (o3, r3) = outs
    assert o2.ok and o3.ok
    np.testing.assert_array_equal(o2.body_rates, np.asarray(r2.body_rates))
    X = np.asarray(r3.X)
    np.testing.assert_allclose(o3.body_rates, 0.5 * (X[1, 10:13] + X[2, 10:13]), atol=1e-12)


def test_yaw_offset_turns_the_yaw_reference_and_is_checked():
    base = make_reference([-6.0, 0.0, 0.0], g.yaw_quat(0.0), 5.0)
    turned = make_reference([-6.0, 0.0, 0.0], g.yaw_quat(0.0), 5.0, yaw_offset=0.4)
    yaw = lambda q: math.atan2(2 * (q[0] * q[3] + q[1] * q[2]), 1 - 2 * (q[2] ** 2 + q[3] ** 2))
    assert yaw(turned[0, 6:10]) == pytest.approx(yaw(base[0, 6:10]) + 0.4)
    np.testing.assert_array_equal(turned[:, 0:6], base[:, 0:6])  # the goal does not move
    from nova.control import ReferenceGenerator, ReferenceSettings

    gen = ReferenceGenerator(ReferenceSettings())
    np.testing.assert_allclose(gen.generate([-6.0, 0.0, 0.0], g.yaw_quat(0.0), 5.0, yaw_offset=0.4), turned)
    with pytest.raises(ValueError, match="yaw_offset"):
        make_reference([-6.0, 0.0, 0.0], g.yaw_quat(0.0), 5.0, yaw_offset=math.nan)


def test_floor_follows_the_ground_estimate_rises_rate_limited_and_falls_at_once():
    c = _controller(disturbance_feedforward="off", fov_max_extra_height_m=0.0)
    p, q = np.array([-6.0, 0.0, 1.0]), g.yaw_quat(0.0)
    _tick(c, 0.0, p, np.zeros(3), q, ground_z_T=-1.2)  # the drone 2.2 m above the ground under the target
    assert c.floor_z_T == pytest.approx(-1.2 + 1.0) and c.nmpc.floor == pytest.approx(c.floor_z_T)
    for i in range(1, 26):  # a wrong box bottom: the ground estimate jumps 1.7 m up
        _tick(c, 0.02 * i, p, np.zeros(3), q, ground_z_T=0.5)
    assert c.floor_z_T == pytest.approx(-0.2 + 0.5, abs=1e-9)  # 0.5 s at 1 m/s, not 1.5 m at once
    _tick(c, 0.52, p, np.zeros(3), q, ground_z_T=-1.2)
    assert c.floor_z_T == pytest.approx(-0.2)  # down at once
    floor = c.floor_z_T
    _tick(c, 0.54, p, np.zeros(3), q)  # no ground estimate: the floor stays
    assert c.floor_z_T == floor


def test_goal_direction_moves_the_goal_along_it_at_d_safe_and_is_checked():
    p, q = [-9.0, 3.0, 1.0], g.yaw_quat(0.3)
    los = make_reference(p, q, 5.0)
    side = make_reference(p, q, 5.0, goal_direction=[0.0, -3.0])
    np.testing.assert_allclose(side[:, 0:2], np.tile([0.0, -6.0], (side.shape[0], 1)), atol=1e-12)
    np.testing.assert_array_equal(side[:, 2:], los[:, 2:])  # height, velocity, attitude: unchanged
    np.testing.assert_array_equal(make_reference(p, q, 5.0, goal_direction=[0.0, 0.0]), los)  # zero: the LOS
    from nova.control import ReferenceGenerator, ReferenceSettings

    gen = ReferenceGenerator(ReferenceSettings())
    np.testing.assert_allclose(gen.generate(p, q, 5.0, goal_direction=[0.0, -3.0]), side)
    with pytest.raises(ValueError, match="goal_direction"):
        make_reference(p, q, 5.0, goal_direction=[math.inf, 0.0])
    with pytest.raises(ValueError, match="goal_direction"):
        gen.generate(p, q, 5.0, goal_direction=[1.0, 0.0, 0.0])


def test_controller_puts_the_goal_on_the_given_bearing():
    c = _controller(disturbance_feedforward="off", fov_max_extra_height_m=0.0)
    p, q = np.array([-6.0, 0.0, 0.0]), g.yaw_quat(0.0)
    for i in range(60):  # 1.2 s: past the 1 s ramp, the goal is (0, −6)
        _tick(c, 0.02 * i, p, np.zeros(3), q, goal_bearing_T=np.array([0.0, -1.0]))
    X = np.asarray(c.last_result.X)
    assert X[-1, 1] < -1.0 and X[-1, 0] > -5.5  # the plan heads for (0, −6), away from (−6, 0)


def test_orbit_weight_fades_with_the_trail_goals_angle_and_is_checked():
    c = _controller(disturbance_feedforward="off", fov_max_extra_height_m=0.0, trail_orbit_fade_deg=10.0)
    p, q = np.array([-6.0, 0.0, 0.0]), g.yaw_quat(0.0)
    base = NovaConfig().control.nmpc.Q_orbit
    for angle_deg, expected in ((0.0, base), (4.0, 0.6 * base), (-7.5, 0.25 * base), (30.0, 0.0)):
        a = math.radians(angle_deg)
        _tick(c, 0.0, p, np.zeros(3), q, goal_bearing_T=np.array([math.cos(math.pi + a), math.sin(math.pi + a)]),
              goal_angle_rad=a)
        assert c.nmpc.orbit_weight == pytest.approx(expected)
    _tick(c, 0.02, p, np.zeros(3), q, goal_angle_rad=0.3)  # the seed's goal (no bearing): the full orbit weight
    assert c.nmpc.orbit_weight == pytest.approx(base)
    for bad in (-1.0, math.nan, math.inf):
        with pytest.raises(ValueError, match="Q_orbit"):
            c.nmpc.set_orbit_weight(bad)


def test_obstacle_velocities_reach_the_nmpc():
    """A point closing on the drone at 3 m/s constrains the plan more than the same point held static."""
    p, q = np.array([-6.0, 0.0, 0.0]), g.yaw_quat(0.0)
    point = np.array([[-3.5, 0.0, 0.0]])
    plans = []
    for vel in (None, np.array([[-3.0, 0.0, 0.0]])):
        c = _controller(disturbance_feedforward="off", fov_max_extra_height_m=0.0)
        assert c.takes_velocities  # this build declares nmpc.obstacle_velocities_T
        out = _tick(c, 0.0, p, np.zeros(3), q, obstacles_T=point, obstacle_velocities_T=vel)
        assert out.ok
        plans.append(np.asarray(c.last_result.X))
    assert not np.allclose(plans[0], plans[1])
