"""Must-show behaviour of the NMPC (issue 5) in closed loop with its own model as the plant."""

import math

import numpy as np
import pytest

from nova._core import geometry as g
from nova.control import (
    ReferenceGenerator,
    ReferenceSettings,
    nmpc_from_config,
    rk4_step,
)
from nova.config import NovaConfig

DT = 0.02  # 50 Hz control period


def state(p, yaw=0.0, v=(0.0, 0.0, 0.0)):
    x = np.zeros(13)
    x[0:3] = p
    x[3:6] = v
    x[6:10] = g.yaw_quat(yaw)
    return x


def closed_loop(x, steps, obstacles=None, d_safe=6.0, vertical_offset=0.0, **overrides):
    mpc = nmpc_from_config(**overrides)
    P = mpc.settings.model
    gen = ReferenceGenerator(ReferenceSettings(d_safe=d_safe, vertical_offset=vertical_offset))
    xs, results = [], []
    for i in range(steps):
        r = mpc.solve(x, gen.generate(x[0:3], x[6:10], i * DT), obstacles)
        assert r.ok, (i, r.status)
        results.append(r)
        x = rk4_step(x, r.u0, DT, P)
        x[6:10] /= np.linalg.norm(x[6:10])
        xs.append(x)
    return np.array(xs), results


def lateral_body_velocity(x):
    return g.quat_rotate(g.quat_conjugate(x[6:10]), x[3:6])[1]


def test_hover_is_an_equilibrium():
    mpc = nmpc_from_config(u_ref="hover")
    x = state([6.0, 0.0, 0.0], yaw=math.pi)
    r = mpc.solve(x, x, None)
    assert r.ok and r.status == "success"
    np.testing.assert_allclose(r.u0, mpc.settings.model.hover_input, atol=1e-6)
    np.testing.assert_allclose(r.X, np.tile(x, (11, 1)), atol=1e-6)
    np.testing.assert_allclose(r.body_rates, 0.0, atol=1e-6)
    assert r.thrust_N == pytest.approx(1.3 * 9.81)
    assert r.thrust_normalized == pytest.approx(0.25, rel=1e-3)  # thrust-to-weight 4


def test_seed_u_bar_zero_hover_offset_is_below_threshold_so_it_stays_default():
    assert NovaConfig().control.nmpc.u_ref == "zero"
    x0 = state([6.0, 0.0, 0.0], yaw=math.pi)
    mpc = nmpc_from_config()
    P = mpc.settings.model
    x = x0.copy()
    for _ in range(300):
        r = mpc.solve(x, x0, None)
        x = rk4_step(x, r.u0, DT, P)
        x[6:10] /= np.linalg.norm(x[6:10])
    err = np.linalg.norm(x[0:3] - x0[0:3])
    assert 1e-5 < err < 0.1  # a measurable sag, far below the 0.1 m


def test_ten_metre_step_converges_without_overshooting_d_safe():
    xs, _ = closed_loop(state([16.0, 0.0, 0.0], yaw=math.pi), 250)
    d = np.linalg.norm(xs[:, 0:2], axis=1)
    # never closer to the target than d_safe, up to 1 % of the step (measured: 6 cm with RTI at 9 m/s peak speed)
    assert d.min() > 6.0 - 0.1
    assert abs(d[-1] - 6.0) < 0.02
    assert np.linalg.norm(xs[-1, 3:6]) < 0.05


def test_vertical_offset_holds_height_above_target():
    xs, _ = closed_loop(state([8.0, 2.0, 0.0], yaw=math.atan2(-2.0, -8.0)), 250, vertical_offset=6.0)
    assert xs[-1, 2] == pytest.approx(6.0, abs=0.05)


def test_wall_of_points_keeps_clearance_with_the_model_as_plant():
    wall = np.array([[10.0, y, z] for y in (-1.0, 0.0, 1.0) for z in (-1.0, 0.0, 1.0)] + [[10.0, 0.0, 2.0]])
    xs, results = closed_loop(state([14.0, 0.0, 0.0], yaw=math.pi), 250, obstacles=wall)
    clearance = np.min(np.linalg.norm(xs[:, None, 0:3] - wall[None], axis=2))
    assert clearance >= 1.0  # Q_max
    assert all(np.isfinite(r.u0).all() for r in results)
    assert abs(np.linalg.norm(xs[-1, 0:2]) - 6.0) < 0.1  # and it still gets to the goal


def test_orbit_cost_reduces_body_lateral_velocity():
    means = {}
    for q_o in (20.0, 0.0):
        # the target is to the robot's right: the goal needs a sideways move unless the robot turns first
        xs, _ = closed_loop(state([0.0, 9.0, 0.0], yaw=0.0), 150, Q_orbit=q_o)
        means[q_o] = np.mean([abs(lateral_body_velocity(x)) for x in xs])
    assert means[20.0] < 0.8 * means[0.0]


def test_input_bounds_hold_on_every_node_and_the_plant_respects_the_velocity_box():
    mpc = nmpc_from_config(v_max=4.0)
    P = mpc.settings.model
    gen = ReferenceGenerator(ReferenceSettings())
    x = state([16.0, 0.0, 0.0], yaw=math.pi)
    v_plant = 0.0
    for i in range(150):
        r = mpc.solve(x, gen.generate(x[0:3], x[6:10], i * DT), None)
        assert r.ok
        assert r.U.min() >= P.u_min and r.U.max() <= P.u_max
        x = rk4_step(x, r.u0, DT, P)
        x[6:10] /= np.linalg.norm(x[6:10])
        v_plant = max(v_plant, np.abs(x[3:6]).max())
    assert 3.5 < v_plant <= 4.0 * 1.05  # the box is active; between nodes the plant may exceed it slightly


def test_state_bounds_hold_on_every_predicted_node_of_the_converged_sqp():
    mpc = nmpc_from_config(v_max=4.0, omega_max=3.0, max_iterations=200, step_tol=1e-9, shift_s=0.0)
    x = state([16.0, 2.0, 1.0], yaw=math.pi, v=(-3.5, 0.5, 0.0))
    r = mpc.solve(x, state([6.0, 0.0, 0.0], yaw=math.pi), None)
    assert r.ok
    assert np.abs(r.X[1:, 3:6]).max() <= 4.0 * 1.01
    assert np.abs(r.X[1:, 10:13]).max() <= 3.0 * 1.01
    assert np.abs(r.X[1:, 3:6]).max() > 3.9  # and the box is active
    assert r.U.min() >= 0.05 and r.U.max() <= 8.0


def test_obstacle_inside_the_radius_gives_a_finite_command_and_a_slack():
    mpc = nmpc_from_config()
    x = state([6.0, 0.0, 0.0], yaw=math.pi)
    r = mpc.solve(x, x, np.array([[6.2, 0.1, 0.0], [6.0, 0.0, 0.0]]))
    assert r.ok
    assert np.isfinite(r.u0).all() and np.isfinite(r.body_rates).all() and np.isfinite(r.thrust_N)
    assert r.max_slack > 0.0


def test_qp_iteration_cap_is_a_failure_with_hover_fallback():
    mpc = nmpc_from_config(qp_max_iterations=1)
    x = state([12.0, 2.0, 1.0], v=(-3.0, 1.0, 0.5))
    r = mpc.solve(x, state([6.0, 0.0, 0.0]), np.array([[11.0, 2.0, 1.0], [10.0, 2.5, 1.2]]))
    assert r.status == "qp_max_iterations" and not r.ok
    np.testing.assert_allclose(r.u0, mpc.settings.model.hover_input)
    np.testing.assert_array_equal(r.body_rates, 0.0)
    assert r.thrust_N == pytest.approx(1.3 * 9.81)


@pytest.mark.parametrize("rho", [10.0, 30.0, 100.0, 1000.0])
def test_slack_weights_from_the_acados_lessons_stay_finite(rho):
    # acados diverged with ρ = 1e3 once a CBF was active at stage 0 (quaternion norms drifted, then NaN)
    pts = np.array([[9.0, 0.3, 0.0], [9.0, -0.3, 0.0], [9.0, 0.0, 0.5]])
    xs, results = closed_loop(state([11.5, 0.0, 0.0], yaw=math.pi), 150, obstacles=pts, slack_weight=rho)
    assert np.isfinite(xs).all()
    assert np.abs(xs[:, 10:13]).max() < 40.0  # the plant's rates stay inside the box
    for r in results:
        assert np.isfinite(r.X).all() and np.isfinite(r.u0).all() and np.isfinite(r.body_rates).all()
    pts_clear = np.min(np.linalg.norm(xs[:, None, 0:3] - pts[None], axis=2))
    if rho >= 30.0:  # ρ = 10 lets the goal pull the robot through the cluster (measured 0.16 m): too soft
        assert pts_clear >= 1.0
