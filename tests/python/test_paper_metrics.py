"""The paper's metric definitions (issue 20) on a synthetic log, each against a value computed by hand."""

import math

import numpy as np
import pytest

from nova.sim.metrics import METRIC_FIELDS, compute_metrics

# The fields metrics.json had before issue 20, in their order: none may be renamed, dropped or moved.
BEFORE_ISSUE_20 = ("speed_kmh_mean", "speed_kmh_max", "target_speed_kmh_max", "effort_mps2_mean", "effort_mps2_max",
                   "pitch_deg_mean", "pitch_deg_max", "distance_m_mean", "distance_m_min", "d_safe_m",
                   "detection_rate", "collisions", "ground_strikes", "min_clearance_m", "lost_target_s",
                   "identity_switches", "sim_seconds", "wall_seconds", "realtime_factor")


def _pitch_q(deg):
    """q_WB [w, x, y, z] of a pure pitch about body y (ZYX pitch = deg)."""
    a = math.radians(deg) / 2
    return [math.cos(a), 0.0, math.sin(a), 0.0]


def _log():
    """Four record rows; the first (t = 0) lies before the metrics start (t_start = 0.1) and carries values that
    would change every figure if it were counted."""
    return {
        "t": np.array([0.0, 0.1, 0.2, 0.3]),
        # hover (a = 0), free fall (a = g down), climbing at 2.19 m/s²
        "a_W": np.array([[100.0, 0, 0], [0, 0, 0], [0, 0, -9.81], [0, 0, 2.19]]),
        "v_W": np.array([[50.0, 0, 0], [3, 4, 0], [6, 8, 0], [0, 0, 0]]),
        "target_v_W": np.array([[0.0, 0, 0], [0, 0, 0], [6, 8, 0], [0, 3, 4]]),
        "p_W": np.array([[0.0, 0, 0], [0, 0, 10], [0, 0, 0], [8, 0, 6]]),
        "target_p_W": np.array([[0.5, 0, 0], [6, 8, 10], [3, 4, 12], [0, 0, 0]]),
        "q_WB": np.array([_pitch_q(80.0), _pitch_q(0.0), _pitch_q(30.0), _pitch_q(-60.0)]),
        "stale": np.array([False, False, False, True]),
    }


FRAMES = [
    {"t": 0.05, "accepted": True, "identity": 1},    # before the start: not counted
    {"t": 0.10, "accepted": True, "identity": 1},    # the target, accepted
    {"t": 0.15, "accepted": False, "identity": 1},   # the target chosen, rejected by the UKF
    {"t": 0.20, "accepted": False, "identity": None},  # nothing chosen (no detection, no depth or gated out)
    {"t": 0.25, "accepted": True, "identity": 2},    # a decoy accepted
]


@pytest.fixture(scope="module")
def m():
    return compute_metrics(_log(), FRAMES, d_safe_m=8.0, sim_seconds=0.4, wall_seconds=0.2, record_dt=0.1,
                           collisions=0, min_clearance_m=3.0, t_start=0.1)


def test_every_earlier_field_keeps_its_name_and_place():
    assert METRIC_FIELDS[:len(BEFORE_ISSUE_20)] == BEFORE_ISSUE_20


def test_the_fields_are_exactly_the_declared_ones(m):
    assert tuple(m) == METRIC_FIELDS


def test_effort_is_the_specific_force_with_gravity(m):
    # ‖a − g‖ with g = (0, 0, −9.81): hover 9.81, free fall 0, climb at 2.19 m/s² → 12.0
    assert m["effort_mps2_mean"] == pytest.approx((9.81 + 0.0 + 12.0) / 3)
    assert m["effort_mps2_max"] == pytest.approx(12.0)


def test_the_acceleration_over_the_ground_is_the_old_effort(m):
    # ‖a‖: 0, 9.81, 2.19
    assert m["accel_mps2_mean"] == pytest.approx((0.0 + 9.81 + 2.19) / 3)
    assert m["accel_mps2_max"] == pytest.approx(9.81)


def test_speed_over_the_ground(m):
    # ‖v‖ = 5, 10, 0 m/s → 18, 36, 0 km/h
    assert m["speed_kmh_mean"] == pytest.approx(18.0)
    assert m["speed_kmh_max"] == pytest.approx(36.0)


def test_pitch_is_its_magnitude(m):
    assert m["pitch_deg_mean"] == pytest.approx((0 + 30 + 60) / 3)
    assert m["pitch_deg_max"] == pytest.approx(60.0)


def test_distance_horizontal_and_3d(m):
    # horizontal: 10, 5, 8; 3-D: 10, 13, 10
    assert m["distance_m_mean"] == pytest.approx(23 / 3)
    assert m["distance_m_min"] == pytest.approx(5.0)
    assert m["distance_3d_m_mean"] == pytest.approx(11.0)
    assert m["distance_3d_m_min"] == pytest.approx(10.0)


def test_relative_velocity_drone_target(m):
    # ‖v − v_target‖: 5, 0, 5
    assert m["rel_speed_mps_mean"] == pytest.approx(10 / 3)
    assert m["rel_speed_mps_max"] == pytest.approx(5.0)


def test_detection_rates(m):
    # four frames after the start: the target accepted in one, the target chosen (accepted or not) in two
    assert m["detection_rate"] == pytest.approx(1 / 4)
    assert m["target_detection_rate"] == pytest.approx(2 / 4)


def test_hover_effort_is_g():
    log = _log()
    log["a_W"][:] = 0.0
    m = compute_metrics(log, FRAMES, 8.0, 0.4, 0.2, 0.1, 0, 3.0, t_start=0.1)
    assert m["effort_mps2_mean"] == pytest.approx(9.81) and m["accel_mps2_max"] == 0.0
