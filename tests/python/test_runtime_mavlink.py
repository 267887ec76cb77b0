"""nova.runtime: frame conversions and thrust normalisation against hand-computed cases."""

from __future__ import annotations

import math

import numpy as np
import pytest

from nova.config.control import VehicleConfig
from nova.rotations import rotation_matrix
from nova.runtime import frames
from nova.runtime.thrust import ThrustModel

D = math.radians


def same_rotation(a, b, tol=1e-12):
    a, b = np.asarray(a, float), np.asarray(b, float)
    return min(np.abs(a - b).max(), np.abs(a + b).max()) < tol


def q_axis(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    return np.concatenate([[math.cos(angle / 2)], math.sin(angle / 2) * axis])


# ---- frames -------------------------------------------------------------------------------------------------
def test_level_north_in_ned_is_yaw_90_in_enu():
    q_WB = frames.q_WB_from_q_NF([1.0, 0.0, 0.0, 0.0])
    assert same_rotation(q_WB, q_axis([0, 0, 1], D(90)))
    np.testing.assert_allclose(rotation_matrix(q_WB) @ [1, 0, 0], [0, 1, 0], atol=1e-15)  # nose north


def test_ned_yaw_90_east_is_enu_identity():
    q_WB = frames.q_WB_from_q_NF(q_axis([0, 0, 1], D(90)))  # PX4 yaw 90°: facing east
    assert same_rotation(q_WB, [1, 0, 0, 0])


def test_pitch_up_in_frd_is_nose_up_in_enu():
    q_NF = q_axis([0, 1, 0], D(10))  # PX4 pitch +10° facing north: nose up
    R = rotation_matrix(frames.q_WB_from_q_NF(q_NF))
    np.testing.assert_allclose(R @ [1, 0, 0], [0, math.cos(D(10)), math.sin(D(10))], atol=1e-15)
    np.testing.assert_allclose(R @ [0, 0, 1], [0, -math.sin(D(10)), math.cos(D(10))], atol=1e-15)


def test_roll_right_in_frd_lifts_the_left_side():
    R = rotation_matrix(frames.q_WB_from_q_NF(q_axis([1, 0, 0], D(10))))  # right wing down, facing north
    np.testing.assert_allclose(R @ [0, 1, 0], [-math.cos(D(10)), 0, math.sin(D(10))], atol=1e-15)  # left = west, up


def test_attitude_round_trip_and_vector_consistency():
    rng = np.random.default_rng(18)
    for _ in range(50):
        q_NF = rng.normal(size=4)
        q_NF /= np.linalg.norm(q_NF)
        q_WB = frames.q_WB_from_q_NF(q_NF)
        assert q_WB[0] >= 0
        assert same_rotation(frames.q_NF_from_q_WB(q_WB), q_NF, 1e-12)
        v_B = rng.normal(size=3)
        via_px4 = frames.enu_from_ned(rotation_matrix(q_NF) @ frames.frd_from_flu(v_B))
        np.testing.assert_allclose(rotation_matrix(q_WB) @ v_B, via_px4, atol=1e-12)


def test_body_rates_flu_vs_frd():
    np.testing.assert_array_equal(frames.frd_from_flu([0.1, 0.2, 0.3]), [0.1, -0.2, -0.3])
    np.testing.assert_array_equal(frames.flu_from_frd([0.1, -0.2, -0.3]), [0.1, 0.2, 0.3])
    # a left turn (FLU yaw rate > 0) is a negative FRD yaw rate: PX4's heading (clockwise) decreases


def test_world_vectors_ned_vs_enu():
    np.testing.assert_array_equal(frames.enu_from_ned([1.0, 2.0, 3.0]), [2.0, 1.0, -3.0])  # 1 N, 2 E, 3 down
    np.testing.assert_array_equal(frames.ned_from_enu([2.0, 1.0, -3.0]), [1.0, 2.0, 3.0])


@pytest.mark.parametrize("bad", [[1, 0, 0], [2.0, 0, 0, 0], [float("nan"), 0, 0, 0]])
def test_bad_quaternions_are_named(bad):
    with pytest.raises(ValueError, match="q_NF"):
        frames.q_WB_from_q_NF(bad)


def test_bad_vectors_are_named():
    with pytest.raises(ValueError, match="v_B must be a 3-vector"):
        frames.frd_from_flu([1.0, 2.0])
    with pytest.raises(ValueError, match="v_N must be finite"):
        frames.enu_from_ned([1.0, math.inf, 0.0])


# ---- thrust -------------------------------------------------------------------------------------------------
def test_linear_from_hover_thrust():
    m = ThrustModel.from_hover(0.5, 1.0)  # 1 kg hovering at half thrust: T_max = 2 m g
    assert m.thrust_max_N == pytest.approx(19.62)
    assert m.normalized(9.81) == pytest.approx(0.5)
    assert m.normalized(4.905) == pytest.approx(0.25)
    assert m.newtons(1.0) == pytest.approx(19.62)
    assert m.hover_normalized == pytest.approx(0.5)


def test_quadratic_and_mixed_curves():
    q = ThrustModel.from_hover(0.5, 1.0, curve_factor=1.0)  # T = T_max u²: T_max = m g / 0.25
    assert q.thrust_max_N == pytest.approx(39.24)
    assert q.normalized(39.24 * 0.09) == pytest.approx(0.3)
    assert q.hover_normalized == pytest.approx(0.5)
    h = ThrustModel(thrust_max_N=10.0, weight_N=5.0, curve_factor=0.5)  # u = 0.4: 0.5·0.4 + 0.5·0.16 = 0.28
    assert h.newtons(0.4) == pytest.approx(2.8)
    assert h.normalized(2.8) == pytest.approx(0.4)


@pytest.mark.parametrize("k", [0.0, 0.3, 1.0])
def test_thrust_round_trip_and_saturation(k):
    m = ThrustModel(thrust_max_N=20.0, weight_N=9.81, curve_factor=k)
    for t in np.linspace(0.0, 20.0, 41):
        assert m.newtons(m.normalized(float(t))) == pytest.approx(float(t), abs=1e-12)
    assert m.normalized(45.0) == 1.0
    assert m.newtons(m.hover_normalized) == pytest.approx(9.81)


def test_thrust_from_the_vehicle_model():
    v = VehicleConfig()
    m = ThrustModel.from_vehicle(v)
    assert m.thrust_max_N == pytest.approx(v.thrust_max_N)
    assert m.hover_normalized == pytest.approx(v.mass_kg * 9.81 / v.thrust_max_N)


def test_thrust_inputs_are_checked():
    m = ThrustModel.from_hover(0.5, 1.0)
    with pytest.raises(ValueError, match="thrust_N must be >= 0"):
        m.normalized(-1.0)
    with pytest.raises(ValueError, match="thrust_N must be finite"):
        m.normalized(float("nan"))
    with pytest.raises(TypeError, match="thrust_N must be a number, got bool"):
        m.normalized(True)
    with pytest.raises(TypeError, match="got str"):
        m.normalized("3")
    with pytest.raises(ValueError, match=r"normalized thrust must lie in \[0, 1\]"):
        m.newtons(1.5)
    with pytest.raises(ValueError, match="weight_N must lie in"):
        ThrustModel(thrust_max_N=10.0, weight_N=12.0)
    with pytest.raises(ValueError, match="curve_factor"):
        ThrustModel(thrust_max_N=10.0, weight_N=5.0, curve_factor=1.5)
    with pytest.raises(ValueError, match="hover_normalized"):
        ThrustModel.from_hover(1.0, 1.0)
