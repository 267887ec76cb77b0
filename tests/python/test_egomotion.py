"""World-velocity filter (nova.estimation.world_velocity): IMU prediction, delayed odometry updates in information form, degenerate
pairs, the gate, gyro relative attitude, bad input never turning into NaN. Pure numpy: no native module needed."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from nova.estimation.world_velocity import WorldVelocityFilter, WorldVelocitySettings

G = np.array([0.0, 0.0, 9.81])
LEVEL = np.array([1.0, 0.0, 0.0, 0.0])
DT = 0.005


def _fly(f, a_W, t_end, t0=0.0, q=LEVEL, gyro=np.zeros(3), bias=np.zeros(3)):
    """Feed level IMU samples of world acceleration a_W(t) from t0 to t_end; returns the true velocity."""
    v = np.zeros(3)
    t = t0
    f.predict(t, np.asarray(a_W(t)) + G + bias, gyro, q)
    while t < t_end - 1e-12:
        t += DT
        a = np.asarray(a_W(t))
        v = v + a * DT
        f.predict(t, a + G + bias, gyro, q)
    return v


def test_imu_prediction_integrates_acceleration():
    f = WorldVelocityFilter()
    v = _fly(f, lambda t: np.array([1.0, -0.5, 0.2]), 2.0)
    assert np.allclose(f.v, v, atol=1e-9) and np.allclose(v, [2.0, -1.0, 0.4], atol=1e-9)
    assert np.all(f.std > WorldVelocitySettings().init_velocity_std)  # uncertainty grows without odometry


def test_accel_bias_estimate_is_removed():
    f = WorldVelocityFilter()
    bias = np.array([0.2, 0.0, -0.1])
    f.predict(0.0, G + bias, np.zeros(3), LEVEL, accel_bias_B=bias)
    f.predict(1.0 - 1e-9, G + bias, np.zeros(3), LEVEL, accel_bias_B=bias)
    assert np.allclose(f.v, 0.0, atol=1e-9)


def test_tilted_attitude_rotates_the_specific_force():
    f = WorldVelocityFilter()
    a = 0.3  # roll: thrust tilted toward −y
    q = np.array([math.cos(a / 2), math.sin(a / 2), 0.0, 0.0])
    thrust_B = np.array([0.0, 0.0, 9.81 / math.cos(a)])  # holds altitude: a_W = (0, −g tan a, 0)
    f.predict(0.0, thrust_B, np.zeros(3), q)
    f.predict(0.5, thrust_B, np.zeros(3), q)
    assert np.allclose(f.v, [0.0, -9.81 * math.tan(a) * 0.5, 0.0], atol=1e-9)


def test_odometry_corrects_a_biased_imu():
    """An unmodelled 0.3 m/s² accelerometer bias drifts the IMU-only estimate; odometry pairs pull it back."""
    f = WorldVelocityFilter()
    imu_only = WorldVelocityFilter()
    bias = np.array([0.3, 0.0, 0.0])
    v_true = np.array([2.0, 0.0, 0.0])
    t, t_prev_frame = 0.0, None
    info = np.eye(3) * 1e7  # ≈ 7 cm/s per pair after the inflation and the floor
    for k in range(int(3.0 / DT)):
        t = k * DT
        for filt in (f, imu_only):
            filt.predict(t, G + bias, np.zeros(3), LEVEL)
        if k % 7 == 0 and k > 0:  # a frame every 35 ms, delivered at once
            if t_prev_frame is not None and t - t_prev_frame > 0:
                assert f.update_odometry(t_prev_frame, t, v_true * (t - t_prev_frame), info) == "applied"
            t_prev_frame = t
    # The filter started at rest while the truth moves at 2 m/s: the IMU-only estimate never finds out.
    assert np.linalg.norm(imu_only.v - v_true) > 1.0
    assert np.linalg.norm(f.v - v_true) < 0.1, f.v
    # The bias is estimated too: at a constant heading the body-frame bias and the horizontal tilt bias in T act
    # alike (R_TB = I), so only their sum is observable.
    total = f.accel_bias + np.array([*f.tilt_bias, 0.0])
    assert np.linalg.norm(total - bias) < 0.1, (f.accel_bias, f.tilt_bias)


def test_weak_directions_are_not_used():
    f = WorldVelocityFilter()
    _fly(f, lambda t: np.zeros(3), 0.2)
    f.v = np.array([1.0, 1.0, 1.0])
    info = np.diag([1e3, 1e3, 1e7])  # x, y seen by a handful of samples only
    assert f.update_odometry(0.1, 0.133, np.zeros(3), info) == "applied"
    assert np.allclose(f.v[:2], 1.0) and abs(f.v[2]) < 0.3


def test_target_on_the_ground_pseudo_measurement_estimates_the_vertical_bias():
    f = WorldVelocityFilter(WorldVelocitySettings(init_bias_std=0.2))  # an uncalibrated IMU's prior for its 0.18
    bias = np.array([0.0, 0.0, -0.18])
    for k in range(int(6.0 / DT)):
        f.predict(k * DT, G + bias, np.zeros(3), LEVEL)
        if k % 7 == 0:
            assert f.update_vertical(0.0)
    assert abs(f.v[2]) < 0.1 and abs(f.accel_bias[2] - bias[2]) < 0.05
    assert not WorldVelocityFilter(WorldVelocitySettings(target_vertical_std_mps=None)).update_vertical(0.0)
    assert not f.update_vertical(float("nan"))


def test_delayed_pair_is_carried_to_the_filter_time():
    """A pair measured 40 ms ago while accelerating: the IMU increments since its middle are added."""
    f = WorldVelocityFilter(WorldVelocitySettings(odometry_floor_mps=1e-4, odometry_inflation=1.0, odometry_stamp_std_s=0.0))
    a = np.array([2.0, 0.0, 0.0])
    _fly(f, lambda t: a, 1.0)  # truth from rest: v(t) = a t, filter exact so far
    t0, t1 = 0.9, 0.93
    dp = 0.5 * a * (t1 ** 2 - t0 ** 2)  # exact displacement over the pair
    f.P = np.diag([1.0] * 3 + [1e-12] * (len(f.x) - 3))  # pretend v is uncertain (the bias known) so the pair counts fully
    f.v = f.v + np.array([0.5, 0.0, 0.0])  # and wrong by 0.5 m/s
    assert f.update_odometry(t0, t1, dp, np.eye(3) * 1e9) == "applied"
    assert np.allclose(f.v, a * 1.0, atol=2e-3), f.v


def test_degenerate_pair_corrects_only_observed_direction():
    f = WorldVelocityFilter()
    _fly(f, lambda t: np.zeros(3), 0.2)
    f.v = np.array([1.0, 1.0, 1.0])
    info = np.diag([0.0, 0.0, 1e6])  # a lone ground plane: only z observed
    assert f.update_odometry(0.1, 0.133, np.zeros(3), info) == "applied"
    assert abs(f.v[2]) < 0.1
    assert np.allclose(f.v[:2], 1.0, atol=1e-9)


def test_gate_rejects_an_outlier_then_recovers():
    s = WorldVelocitySettings(max_rejections=3)
    f = WorldVelocityFilter(s)
    _fly(f, lambda t: np.zeros(3), 0.5)
    f.P = np.diag([1e-4] * 3 + [1e-8] * (len(f.x) - 3))
    info = np.eye(3) * 1e6
    wild = np.array([10.0, 0.0, 0.0]) * 0.033
    results = [f.update_odometry(0.3, 0.333, wild, info) for _ in range(4)]
    assert results == ["gated", "gated", "gated", "applied"]
    assert f.counters["gated"] == 3


def test_bad_pairs_are_skipped_and_never_nan():
    f = WorldVelocityFilter()
    _fly(f, lambda t: np.zeros(3), 0.3)
    for args in [(0.2, 0.2, np.zeros(3), np.eye(3)), (0.2, 0.1, np.zeros(3), np.eye(3)),
                 (0.1, 0.13, [np.nan, 0, 0], np.eye(3)), (0.1, 0.13, np.zeros(3), np.full((3, 3), np.inf)),
                 (-5.0, -4.97, np.zeros(3), np.eye(3)), (0.1, 0.13, np.zeros(3), np.zeros((3, 3)))]:
        assert f.update_odometry(*args) == "skipped"
    f.predict(0.305, [np.nan, 0, 0], np.zeros(3), LEVEL)
    f.predict(0.31, G, np.zeros(3), [np.inf, 0, 0, 0])
    assert np.all(np.isfinite(f.v)) and np.all(np.isfinite(f.P))


def test_relative_attitude_from_the_gyro():
    f = WorldVelocityFilter()
    w = np.array([0.0, 0.0, 1.0])  # 1 rad/s yaw
    _fly(f, lambda t: np.zeros(3), 1.0, gyro=w)
    yaw1 = 0.7
    q1 = np.array([math.cos(yaw1 / 2), 0, 0, math.sin(yaw1 / 2)])
    q0 = f.relative_attitude(q1, 0.5013, 0.9347)  # between samples: interpolated
    yaw0 = 2 * math.atan2(q0[3], q0[0])
    assert abs(yaw0 - (yaw1 - (0.9347 - 0.5013))) < 1e-9
    assert f.relative_attitude(q1, -1.0, 0.9) is None


@settings(deadline=None, max_examples=60)
@given(st.lists(st.tuples(st.floats(-1e3, 1e3), st.floats(-1e6, 1e6), st.floats(-1e6, 1e6)), min_size=1,
                max_size=20))
def test_fuzz_updates_keep_the_state_finite(pairs):
    f = WorldVelocityFilter()
    _fly(f, lambda t: np.zeros(3), 0.2)
    for dv, lam, off in pairs:
        info = np.array([[abs(lam), off, 0], [off, abs(lam), 0], [0, 0, abs(lam)]])
        f.update_odometry(0.1, 0.13, np.array([dv, -dv, 0.5 * dv]) * 0.03, info)
        assert np.all(np.isfinite(f.v)) and np.all(np.isfinite(f.P))
        assert np.all(np.linalg.eigvalsh(f.P) > 0)


def test_obstacle_memory_moves_points_at_w_and_forgets_them():
    from nova.pipeline.obstacles import ObstacleMemory

    mem = ObstacleMemory(memory_s=1.0, max_speed_mps=5.0, max_points=10)
    v_W = np.array([2.0, 0.0, 0.0])
    w = -v_W  # the target at rest (v_T = 0): static points move at w = −v_W in T
    p_T = np.zeros(3)
    seen = np.array([[3.0, 0.0, 0.0], [5.0, 1.0, 0.0]])
    out = mem.remember(seen, 0.0, p_T, w, v_W)
    assert np.allclose(out, seen)
    out = mem.remember(np.zeros((0, 3)), 0.5, p_T, w, v_W)  # the corridor lost them: remembered, moved by w · 0.5 s
    assert np.allclose(out, seen + np.array([-1.0, 0.0, 0.0]))
    assert len(mem.remember(np.zeros((0, 3)), 1.6, p_T, w, v_W)) == 0  # older than the memory
    many = np.column_stack([np.arange(30.0), np.zeros(30), np.zeros(30)])
    out = mem.remember(many, 2.0, p_T, w, v_W)
    assert len(out) == 10  # the nearest max_points
    assert np.allclose(out[0], [0.0, 0.0, 0.0])  # nearest first
    # Above max_speed_mps the world velocity (hence w) is least trustworthy: this frame's points only, memory gone.
    fast = np.array([6.0, 0.0, 0.0])
    assert np.array_equal(mem.remember(seen, 2.1, p_T, -fast, fast), seen)
    assert len(mem.remember(np.zeros((0, 3)), 2.2, p_T, w, v_W)) == 0


def test_pipeline_remembers_as_many_points_as_the_nmpc_takes():
    from test_pipeline import CFG, FakeDetector, FakeMono, fake_pipeline

    from nova.config import NovaConfig
    from nova.pipeline import PipelineSettings

    assert fake_pipeline(CFG, FakeDetector(), FakeMono(), PipelineSettings()).obstacles.memory.max_points == 10
    cfg = NovaConfig.from_dict({"control": {"nmpc": {"max_obstacles": 4}}})
    assert fake_pipeline(cfg, FakeDetector(), FakeMono(), PipelineSettings()).obstacles.memory.max_points == 4


def test_long_pair_is_carried_exactly_under_varying_acceleration():
    """A 0.5 s pair (the size of the pipeline's odometry window) while the acceleration swings: Δp/dt is the mean
    velocity over the pair, not v(t_mid); the filter carries it with the mean of the IMU increments and lands on
    v(t)."""
    f = WorldVelocityFilter(WorldVelocitySettings(odometry_floor_mps=1e-4, odometry_inflation=1.0, max_pair_dt_s=0.8))

    def a_W(t):
        return np.array([4.0 * math.sin(6.0 * t), 0.0, 0.0])

    def v_x(t):  # ∫ a from 0
        return 4.0 / 6.0 * (1.0 - math.cos(6.0 * t))

    def p_x(t):
        return 4.0 / 6.0 * (t - math.sin(6.0 * t) / 6.0)

    _fly(f, a_W, 1.0)
    t0, t1 = 0.45, 0.95
    dp = np.array([p_x(t1) - p_x(t0), 0.0, 0.0])
    mid_point_error = abs(dp[0] / (t1 - t0) - v_x(0.5 * (t0 + t1)))
    assert mid_point_error > 0.1  # the mid-point reading would be off by this much
    f.P = np.diag([1.0] * 3 + [1e-12] * (len(f.x) - 3))
    f.v = f.v + np.array([0.5, 0.0, 0.0])
    assert f.update_odometry(t0, t1, dp, np.eye(3) * 1e9) == "applied"
    # The IMU samples are zero-order holds of a(t) at 5 ms: a few mm/s of integration error remain.
    assert abs(f.v[0] - v_x(1.0)) < 0.02, (f.v, v_x(1.0))
    assert f.update_odometry(0.1, 0.9 + 0.5, dp, np.eye(3) * 1e9) == "skipped"  # beyond max_pair_dt_s


def test_horizontal_std_is_the_larger_eigenvalue_of_the_horizontal_block():
    f = WorldVelocityFilter(WorldVelocitySettings())
    f.P[:3, :3] = np.array([[1.0, 0.5, 0.3], [0.5, 2.0, 0.1], [0.3, 0.1, 9.0]])  # z's variance does not count
    lam = np.linalg.eigvalsh(f.P[:2, :2])[-1]
    assert f.horizontal_std() == pytest.approx(math.sqrt(lam), rel=1e-12)
    assert f.horizontal_std() > max(math.sqrt(f.P[0, 0]), math.sqrt(f.P[1, 1]))  # the correlation counts


def test_a_short_pair_at_speed_counts_less_for_its_stamp_error():
    """An 83 ms pair at 15 m/s (1.25 m of motion): the two stamps' 1.2 ms errors make its mean velocity uncertain by
    ≈ 0.3 m/s along the motion, so it pulls a wrong estimate less than a pair at rest does, and only along the
    motion."""
    def pulled(speed, stamp_std):
        f = WorldVelocityFilter(WorldVelocitySettings(odometry_stamp_std_s=stamp_std))
        _fly(f, lambda t: np.zeros(3), 0.2)
        v_true = np.array([speed, 0.0, 0.0])
        f.v = v_true + np.array([1.0, 1.0, 0.0])
        dt = 0.083
        assert f.update_odometry(0.2 - dt, 0.2, v_true * dt, np.eye(3) * 1e9) == "applied"
        return 1.0 - (f.v - v_true)  # the part of the 1 m/s error removed, per axis

    fast, fast_no_stamp, slow = pulled(15.0, 0.0012), pulled(15.0, 0.0), pulled(0.0, 0.0012)
    assert fast[0] < 0.8 * fast_no_stamp[0]
    assert fast[1] == pytest.approx(fast_no_stamp[1]) and slow[0] == pytest.approx(fast_no_stamp[0])


def _tilted_with_bias_correlation(settings):
    """A filter after 3 s rolled 20° (hovering): the body's y axis has a vertical component, so the
    accelerometer bias's body y is correlated with v_z and with v_y."""
    f = WorldVelocityFilter(settings)
    a = math.radians(20.0)
    q = np.array([math.cos(a / 2), math.sin(a / 2), 0.0, 0.0])
    thrust_B = np.array([0.0, 0.0, 9.81 / math.cos(a)])
    for k in range(int(3.0 / DT)):
        f.predict(k * DT, thrust_B, np.zeros(3), q)
    assert abs(f.P[2, 4]) > 1e-4 and abs(f.P[1, 4]) > 1e-4  # v_z ~ b_a,y ~ v_y
    return f


HORIZONTAL = [0, 1, 3, 4, 6, 7]  # v_x, v_y, b_a body x and y, the tilt bias


@pytest.mark.parametrize("update", ["odometry", "vertical"])
def test_a_vertical_measurement_leaves_the_horizontal_states_alone(update):
    """The ground seen from above (or the target-on-the-ground pseudo-measurement) measures v_z only. Through the
    body tilt its residual would move v_x, v_y and the bias's body x and y; a "consider" update leaves them, their
    covariance block and their correlations with each other exactly as they were, and still corrects v_z."""
    moved = {}
    for coupled in (False, True):
        f = _tilted_with_bias_correlation(WorldVelocitySettings(horizontal_from_vertical=coupled))
        x0, P0 = f.x.copy(), f.P.copy()
        f.v = f.v + np.array([0.0, 0.0, 0.4])  # v_z wrong by 0.4 m/s
        if update == "odometry":
            t1 = 3.0 - DT
            assert f.update_odometry(t1 - 0.3, t1, np.zeros(3), np.diag([0.0, 0.0, 1e8])) == "applied"
        else:
            assert f.update_vertical(0.0, std=0.05)
        assert abs(f.v[2]) < 0.2  # v_z corrected either way
        assert np.all(np.linalg.eigvalsh(f.P) > 0)
        moved[coupled] = float(np.abs(f.x[HORIZONTAL] - x0[HORIZONTAL]).max())
        if not coupled:
            assert np.array_equal(f.x[HORIZONTAL], x0[HORIZONTAL])
            assert np.array_equal(f.P[np.ix_(HORIZONTAL, HORIZONTAL)], P0[np.ix_(HORIZONTAL, HORIZONTAL)])
    assert moved[True] > 1e-3  # the correlation was there to use


def test_a_horizontal_measurement_still_uses_every_correlation():
    """With the consider updates on, a horizontal row (a wall's normal) is an ordinary Kalman update."""
    f = _tilted_with_bias_correlation(WorldVelocitySettings(horizontal_from_vertical=False))
    x0 = f.x.copy()
    t1 = 3.0 - DT
    dp = f.displacement_guess(t1 - 0.3, t1)  # the pair the filter's (true) velocity makes
    v_true = f.v.copy()
    f.v = f.v + np.array([0.0, 0.2, 0.0])
    assert f.update_odometry(t1 - 0.3, t1, dp, np.diag([0.0, 1e8, 0.0])) == "applied"
    assert abs(f.v[1] - v_true[1]) < 0.1 and abs(f.x[4] - x0[4]) > 1e-3  # a wall's normal along y corrects v_y and b_a,y


def test_over_open_ground_the_horizontal_std_covers_the_error():
    """Over a flat ground the odometry sees only the vertical (and the ground plane the tilt bias); the drone
    weaves (roll ±20° at 0.25 Hz), and its vertical measurements carry an unmodelled 0.3 m/s error that follows the
    weave (a ground that is not flat under the banking drone, the target's bumps in the pseudo-measurement). A true
    accelerometer bias of 0.05 m/s² (the prior's std) integrates into v_y unobserved. The filter must say so: the
    error stays inside 2 × its std along y all along. Letting the vertical residuals correct the horizontal states
    through the roll (the earlier filter) explains them with a body-y bias, and v_y is driven many stds off."""
    ratio = {}
    period = 4.0
    w = 2 * math.pi / period
    for coupled in (False, True):
        f = WorldVelocityFilter(WorldVelocitySettings(init_bias_std=0.05, bias_walk=0.002,
                                                      horizontal_from_vertical=coupled))
        bias = np.array([0.05, -0.05, 0.0])
        v = np.zeros(3)
        worst = 0.0
        t_prev = None
        for k in range(int(40.0 / DT)):
            t = k * DT
            roll = math.radians(20.0) * math.sin(w * t)
            q = np.array([math.cos(roll / 2), math.sin(roll / 2), 0.0, 0.0])
            a_W = np.array([0.0, -9.81 * math.tan(roll), 0.0])  # the bank accelerates it sideways
            v = v + a_W * DT
            R = np.array([[1, 0, 0], [0, math.cos(roll), -math.sin(roll)], [0, math.sin(roll), math.cos(roll)]])
            f.predict(t, R.T @ (a_W + G) + bias, np.zeros(3), q)
            if k % 20 == 0 and k > 0:  # 10 Hz
                v_z = v[2] + 0.3 * math.cos(w * t)
                if t_prev is not None:
                    f.update_odometry(t_prev, t, np.array([0.0, 0.0, v_z]) * (t - t_prev), np.diag([0.0, 0.0, 1e8]))
                f.update_vertical(v_z)
                f.update_tilt_bias(np.zeros(2), np.eye(2) * 0.03 ** 2)
                t_prev = t
            if t > 5.0:
                worst = max(worst, abs(f.v[1] - v[1]) / f.std[1])
        ratio[coupled] = worst
    assert ratio[False] < 2.0, ratio
    assert ratio[True] > 4.0, ratio
