"""Target-centric UKF from Python: configuration, API contract, chase accuracy, filterpy cross-check, gating, loss."""

import json

import numpy as np
import pytest

from nova.cli import main
from nova.config import ConfigError, NovaConfig
from nova.estimation import (
    STATE_DIM,
    TANGENT_ORDER,
    Ukf,
    UkfSettings,
    UkfStatus,
    VisionNoiseModel,
    chase,
    chi2_quantile,
    settings_from_config,
    status_reason,
    ukf_from_config,
)

G = 9.81
LEVEL_F = [0.0, 0.0, G]


def hovering(settings=None, p=(-8.0, 0.5, 3.0)):
    f = Ukf(settings or range_settings())
    f.initialize(0.0, p)
    return f


def range_settings(**kw):
    s = UkfSettings()
    s.vision_noise_model = VisionNoiseModel.range
    for k, v in kw.items():
        setattr(s, k, v)
    return s


def test_settings_default_to_the_seed_and_follow_the_config():
    s = settings_from_config(None)
    np.testing.assert_allclose(s.accel_noise, [0.1, 0.1, 1.0])
    np.testing.assert_allclose(s.gyro_noise, [0.2, 0.2, 0.2])
    np.testing.assert_allclose(s.accel_bias_noise, [0.1, 0.1, 0.1])
    np.testing.assert_allclose(s.gyro_bias_noise, [0.1, 0.1, 0.1])
    np.testing.assert_allclose(s.vision_noise, [0.01, 0.01, 0.001])
    assert s.attitude_noise == 1e-4 and s.vision_noise_model == VisionNoiseModel.constant
    cfg = NovaConfig.from_dict({"estimation": {"ukf": {"vision_noise_model": "range", "accel_noise": [1, 2, 3],
                                                       "gate_probability": 0.99, "sigma_alpha": 0.5}}})
    s = settings_from_config(cfg)
    assert s.vision_noise_model == VisionNoiseModel.range and s.gate_probability == 0.99 and s.alpha == 0.5
    np.testing.assert_allclose(s.accel_noise, [1, 2, 3])
    assert settings_from_config(cfg.estimation).alpha == 0.5 and settings_from_config(cfg.estimation.ukf).alpha == 0.5
    assert ukf_from_config(cfg).settings.gate_probability == 0.99
    with pytest.raises(TypeError, match="NovaConfig"):
        settings_from_config({"estimation": {}})
    with pytest.raises(ConfigError, match="vision_noise_model"):
        NovaConfig.from_dict({"estimation": {"ukf": {"vision_noise_model": "magic"}}})


def test_bad_settings_raise_value_error_naming_the_field():
    s = UkfSettings()
    with pytest.raises(ValueError, match="accel_noise"):
        s.accel_noise = [0.1, float("nan"), 0.1]
    s.accel_noise = [0.1, -1.0, 0.1]
    with pytest.raises(ValueError, match="accel_noise"):
        Ukf(s)
    s = UkfSettings()
    s.stale_after_s = 0.0
    with pytest.raises(ValueError, match="stale_after_s"):
        Ukf(s)
    s = UkfSettings()
    s.alpha = 0.0
    with pytest.raises(ValueError, match="alpha"):
        Ukf(s)


def test_api_contract_shapes_and_frames():
    assert STATE_DIM == 18 and Ukf.state_dim == 18
    assert TANGENT_ORDER == ("p_T", "v_T", "theta_B", "omega_B", "accel_bias", "gyro_bias")
    f = Ukf(UkfSettings())
    assert not f.initialized
    assert f.predict(0.1, LEVEL_F, [0, 0, 0]) == UkfStatus.not_initialized
    f.initialize(0.0, [-8, 0, 3], v_T=[1, 0, 0], q_TB=[2, 0, 0, 0])  # normalised
    np.testing.assert_allclose(f.q_TB, [1, 0, 0, 0])
    assert f.p_T.shape == (3,) and f.covariance.shape == (18, 18) and f.time == 0.0 and not f.stale
    # Level hover, specific force +g up in body FLU: no acceleration in T (g along −z of T). The attitude is
    # held by flight-controller updates; an uncertain attitude would lower E[q ⊙ f] (the UT sees that).
    for k in range(1, 201):
        assert f.predict(k * 0.005, LEVEL_F, [0, 0, 0]) == UkfStatus.applied
        assert f.update_attitude(k * 0.005, [1, 0, 0, 0]) == UkfStatus.applied
    np.testing.assert_allclose(f.v_T, [1, 0, 0], atol=2e-3)
    np.testing.assert_allclose(f.p_T, [-7, 0, 3], atol=2e-3)
    # Yaw rate about body z integrates into q_TB.
    g = Ukf(UkfSettings())
    g.initialize(0.0, [0, 0, 0])
    for k in range(1, 101):
        g.predict(k * 0.005, LEVEL_F, [0, 0, np.pi])
    # (second-order UT effect of the uncertain gyro bias on the attitude mean: ~1e-4)
    np.testing.assert_allclose(g.q_TB, [np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4)], atol=1e-3)
    np.testing.assert_allclose(g.omega_B, [0, 0, np.pi], atol=1e-12)
    assert set(f.counters) >= {"predictions", "gated", "dropped_too_old", "rejected_nonfinite", "rejected_time"}
    assert "gated" in status_reason(UkfStatus.gated)


def test_nan_inputs_rejected_with_reason_and_state_untouched():
    f = hovering()
    f.predict(0.005, LEVEL_F, [0, 0, 0])
    before = (f.p_T.copy(), f.v_T.copy(), f.q_TB.copy(), f.covariance.copy(), f.time)
    nan, inf = float("nan"), float("inf")
    assert f.predict(0.01, [nan, 0, G], [0, 0, 0]) == UkfStatus.rejected_nonfinite
    assert f.predict(0.01, LEVEL_F, [0, inf, 0]) == UkfStatus.rejected_nonfinite
    assert f.predict(nan, LEVEL_F, [0, 0, 0]) == UkfStatus.rejected_nonfinite
    assert f.predict(0.001, LEVEL_F, [0, 0, 0]) == UkfStatus.rejected_time_backwards
    assert f.update_position(0.005, [nan, 0, 3]) == UkfStatus.rejected_nonfinite
    assert f.update_position(0.005, [-8, 0, 3], covariance=np.full((3, 3), nan)) == UkfStatus.rejected_nonfinite
    assert f.update_position(0.005, [-8, 0, 3], range=inf) == UkfStatus.rejected_nonfinite
    assert f.update_attitude(0.005, [nan, 0, 0, 1]) == UkfStatus.rejected_nonfinite
    assert f.update_position(0.005, [-8, 0, 3], covariance=-np.eye(3)) == UkfStatus.rejected_invalid
    after = (f.p_T, f.v_T, f.q_TB, f.covariance, f.time)
    for a, b in zip(before, after):
        np.testing.assert_array_equal(a, b)
    assert f.rejected == 9 and f.counters["rejected_nonfinite"] == 7
    with pytest.raises(ValueError, match="p_T"):
        f.initialize(0.0, [nan, 0, 0])
    with pytest.raises(ValueError, match="shape"):
        f.predict(0.02, [0, 0], [0, 0, 0])
    with pytest.raises(TypeError):
        f.update_position(0.02, "left")
    with pytest.raises(ValueError, match="either covariance or range"):
        f.update_position(0.02, [-8, 0, 3], covariance=np.eye(3), range=8.0)


def test_gating_rejects_an_injected_5m_outlier():
    rng = np.random.default_rng(2)
    f = hovering()
    p = np.array([-8.0, 0.5, 3.0])
    for k in range(1, 401):
        t = k * 0.005
        f.predict(t, LEVEL_F + rng.normal(0, 0.05, 3), rng.normal(0, 0.005, 3))
        if k % 6 == 0 and k > 12:
            assert f.update_position(t - 0.04, p + rng.normal(0, 0.01, 3)) == UkfStatus.applied
        if k % 4 == 0:
            f.update_attitude(t, [1, 0, 0, 0])
    p_before, gated = f.p_T.copy(), f.gated
    assert f.update_position(f.time - 0.04, p + [0, 0, 5.0]) == UkfStatus.gated  # a depth on the background
    assert f.update_position(f.time, p + [0, 5.0, 0]) == UkfStatus.gated  # a decoy 5 m to the side
    assert f.gated == gated + 2 and f.last_nis > f.gate_threshold
    np.testing.assert_array_equal(f.p_T, p_before)
    assert f.update_position(f.time, p) == UkfStatus.applied


def test_too_old_measurement_dropped_and_counted():
    f = hovering(range_settings(delay_buffer_s=0.1))
    for k in range(1, 101):
        f.predict(k * 0.005, LEVEL_F, [0, 0, 0])
    assert f.update_position(0.2, [-8, 0.5, 3]) == UkfStatus.dropped_too_old
    assert f.dropped == 1
    assert f.update_position(0.45, [-8, 0.5, 3]) == UkfStatus.applied


def test_target_loss_goes_stale_and_far_reacquisition_reinitialises():
    f = hovering(range_settings(stale_after_s=0.5))
    for k in range(1, 401):
        f.predict(k * 0.005, LEVEL_F, [0, 0, 0])
        if k % 6 == 0 and k < 100:
            f.update_position(k * 0.005, [-8, 0.5, 3])
        if k % 4 == 0:
            f.update_attitude(k * 0.005, [1, 0, 0, 0])
    assert f.stale
    far = np.array([-3.0, 0.5, 3.0])
    assert f.update_position(f.time, far) == UkfStatus.reinitialized
    np.testing.assert_allclose(f.p_T, far)
    assert not f.stale and f.counters["reinitializations"] == 1
    assert np.all(np.linalg.eigvalsh(f.covariance) > 0)


def run_chase(model, seed=0, duration=60.0):
    data = chase.generate(chase.ChaseConfig(seed=seed, duration_s=duration))
    cfg = NovaConfig.from_dict({"estimation": {"ukf": {"vision_noise_model": model}}})
    return data, chase.run_filter(data, ukf_from_config(cfg))


def test_chase_scenario_is_what_the_issue_describes():
    data = chase.generate()
    assert 14.9 < data.target_speed.max() <= 15.0
    rng_ = np.linalg.norm(data.p_T, axis=1)
    assert 6.0 < rng_.min() and rng_.max() < 11.0 and abs(rng_.mean() - 8.5) < 1.0
    dt = np.diff(data.vision_t)
    assert dt.min() >= 1 / 60 - 1e-9  # 30–60 Hz stamps, with dropped frames some gaps are longer
    n_expected = 60.0 / np.mean([1 / 60, 1 / 30])
    assert 0.85 * 0.9 * n_expected < data.vision_t.size < 1.1 * 0.9 * n_expected
    np.testing.assert_allclose(data.vision_arrival - data.vision_t, 0.04)
    # IMU is consistent with the truth: integrating the true specific force reproduces v_T to within the noise.
    assert np.abs(data.accel_B.mean(0) - [0, 0, G]).max() < 0.5


@pytest.mark.parametrize("seed,duration", [(0, 60.0), (1, 30.0)])
def test_chase_meets_the_accuracy_goals_with_the_range_model(seed, duration):
    _, r = run_chase("range", seed=seed, duration=duration)
    assert r["position_rmse_m"] <= 0.15
    assert r["velocity_rmse_mps"] <= 0.3
    assert chi2_quantile(0.025, 6) <= r["nees_pv_mean"] <= chi2_quantile(0.975, 6)
    assert r["counters"]["delayed_updates"] > 20 * duration and r["counters"]["dropped_too_old"] == 0


def test_seed_constant_vision_noise_is_overconfident_in_the_chase():
    _, const = run_chase("constant", duration=20.0)
    _, rng_ = run_chase("range", duration=20.0)
    assert const["nees_pv_mean"] > chi2_quantile(0.975, 6)  # trusts a 8 m stereo depth to a millimetre
    assert const["position_rmse_m"] > 3 * rng_["position_rmse_m"]


def test_bench_json_has_exactly_the_issue_keys(capsys):
    assert main(["bench", "ukf", "--json", "--duration", "12", "--repeats", "200"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert list(out) == ["predict_us", "update_us", "position_rmse_m", "velocity_rmse_mps", "nees_mean", "state_dim"]
    assert out["state_dim"] == 18 and out["predict_us"] > 0 and out["update_us"] > 0
    assert main(["bench", "ukf", "--duration", "12", "--repeats", "100"]) == 0
    assert "nees_mean" in capsys.readouterr().out
    assert main(["bench", "ukf", "--duration", "1"]) == 2  # clear error, not a traceback


# ---- cross-check against filterpy on a linear constant-velocity model ---------------------------------------------


@pytest.mark.parametrize("alpha,beta,kappa", [(1.0, 2.0, 0.0), (0.5, 2.0, 1.0)])
def test_matches_filterpy_ukf_on_a_linear_constant_velocity_model(alpha, beta, kappa):
    from filterpy.kalman import MerweScaledSigmaPoints, UnscentedKalmanFilter

    dt, sa = 0.005, np.array([0.3, 0.5, 0.8])
    tiny = 1e-9
    s = UkfSettings()
    s.accel_noise = sa
    s.gyro_noise = [tiny] * 3
    s.accel_bias_noise = [tiny] * 3
    s.gyro_bias_noise = [tiny] * 3
    s.alpha, s.beta, s.kappa = alpha, beta, kappa
    s.gate_probability = 1 - 1e-12
    rng = np.random.default_rng(4)
    A = rng.normal(size=(6, 6))
    P0 = A @ A.T * 0.1 + np.eye(6) * 0.05
    x0 = np.array([-8.0, 1.0, 3.0, 0.5, -0.2, 0.1])
    P = np.eye(18) * 1e-14
    P[:6, :6] = P0
    ours = Ukf(s)
    ours.initialize(0.0, x0[:3], v_T=x0[3:])
    ours.initialize(0.0, x0[:3], v_T=x0[3:], covariance=P)

    def fx(x, dt_):
        return np.concatenate([x[:3] + x[3:] * dt_, x[3:]])

    ref = UnscentedKalmanFilter(dim_x=6, dim_z=3, dt=dt, fx=fx, hx=lambda x: x[:3],
                                points=MerweScaledSigmaPoints(6, alpha=alpha, beta=beta, kappa=kappa))
    ref.x, ref.P = x0.copy(), P0.copy()
    Q = np.zeros((6, 6))
    for i in range(3):
        q = sa[i] ** 2
        Q[i, i], Q[i, 3 + i], Q[3 + i, i], Q[3 + i, 3 + i] = q * dt**3 / 3, q * dt**2 / 2, q * dt**2 / 2, q * dt
    ref.Q = Q
    truth = x0.copy()
    for k in range(1, 61):
        ours.predict(k * dt, LEVEL_F, [0, 0, 0])  # level, specific force = −g: the p/v part is exactly linear
        ref.predict()
        truth = fx(truth, dt)
        if k % 6 == 0:
            R = np.diag([0.02, 0.03, 0.05]) ** 2
            z = truth[:3] + rng.normal(0, 0.03, 3)
            assert ours.update_position(k * dt, z, covariance=R) == UkfStatus.applied
            ref.update(z, R=R)
        np.testing.assert_allclose(np.concatenate([ours.p_T, ours.v_T]), ref.x, rtol=0, atol=1e-7)
        np.testing.assert_allclose(ours.covariance[:6, :6], ref.P, rtol=1e-6, atol=1e-9)


def test_delay_compensation_matches_on_time_vision_and_beats_ignoring_the_delay():
    import dataclasses

    cfg = NovaConfig.from_dict({"estimation": {"ukf": {"vision_noise_model": "range"}}})
    late = chase.generate(chase.ChaseConfig(duration_s=30.0, seed=3))
    on_time = chase.generate(chase.ChaseConfig(duration_s=30.0, seed=3, vision_delay_s=0.0))
    np.testing.assert_allclose(late.vision_p_T[:50], on_time.vision_p_T[:50])  # same frames, only the delay differs
    r_late = chase.run_filter(late, ukf_from_config(cfg))
    r_on = chase.run_filter(on_time, ukf_from_config(cfg))
    # Treating the 40 ms old frames as current (stamp = arrival) is what the buffer avoids.
    naive = chase.run_filter(dataclasses.replace(late, vision_t=late.vision_arrival), ukf_from_config(cfg))
    assert r_late["counters"]["delayed_updates"] > 500 and r_on["counters"]["delayed_updates"] == 0
    assert abs(r_late["position_rmse_m"] - r_on["position_rmse_m"]) < 0.2 * r_on["position_rmse_m"]
    assert abs(r_late["velocity_rmse_mps"] - r_on["velocity_rmse_mps"]) < 0.2 * r_on["velocity_rmse_mps"]
    assert naive["position_rmse_m"] > 1.5 * r_late["position_rmse_m"]


def test_settings_property_is_a_copy():
    f = Ukf(UkfSettings())
    s = f.settings
    s.max_step_s = 0.0  # mutating the copy must not reach the running filter
    assert f.settings.max_step_s == 0.01
