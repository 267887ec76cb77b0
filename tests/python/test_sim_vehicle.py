"""The simulated plant, the PX4-like inner loop and the IMU."""

from __future__ import annotations

import math

import numpy as np
import pytest

from nova.config import NovaConfig
from nova.sim.config import ImuNoiseConfig, InnerLoopConfig, PlantConfig
from nova.sim.imu import SimulatedImu
from nova.sim.vehicle import InnerLoop, Plant, mixer_matrix, model_derivative

CFG = NovaConfig()
VEH = CFG.control.vehicle
IDEAL = PlantConfig(mass_error=0.0, motor_tau_s=0.0, rotor_drag=[0.0, 0.0, 0.0], wind_mean_mps=[0.0, 0.0, 0.0],
                    gust_std_mps=0.0)


def _attitude_hold_rates(q, k=6.0):
    """Level-attitude rates from the tilt part of q (for tests only; the pipeline's hold does the same)."""
    w, x, y, z = q
    return [-2 * k * x * np.sign(w), -2 * k * y * np.sign(w), 0.0]


def _hover(plant_cfg, seconds=6.0, thrust_scale=1.0):
    rng = np.random.default_rng(0)
    plant = Plant(VEH, plant_cfg, [0.0, 0.0, 2.0], 0.4, rng, ground_z=-10.0)
    inner = InnerLoop(VEH, InnerLoopConfig())
    dt = 1e-3
    for _ in range(int(seconds / dt)):
        T = thrust_scale * VEH.mass_kg * 9.81
        u = inner.motor_commands(T, _attitude_hold_rates(plant._q), plant._w, dt)
        plant.step(dt, u)
    return plant.state


def test_mixer_matches_the_nmpc_layout():
    A = mixer_matrix(VEH)
    u = np.array([1.0, 2.0, 3.0, 4.0])
    wrench = A @ u ** 2
    assert wrench[0] == pytest.approx(VEH.k_tau * 30.0)
    # Front motors (0, 2) stronger → nose-up torque is negative pitch (−x_i f_i), left motors (1, 2) → +roll.
    a = VEH.arm_length_m * math.sqrt(0.5) * VEH.k_tau
    assert wrench[1] == pytest.approx(a * (-1 + 4 + 9 - 16))
    assert wrench[2] == pytest.approx(a * (-1 + 4 - 9 + 16))
    assert wrench[3] == pytest.approx(VEH.k_mu * (-1 - 4 + 9 + 16))


def test_model_derivative_against_native_dynamics():
    control = pytest.importorskip("nova.control")
    params = control.quadrotor_params_from_config(CFG)
    rng = np.random.default_rng(3)
    for _ in range(20):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        x = np.concatenate([rng.normal(size=6), q, rng.normal(size=3)])
        u = rng.uniform(VEH.u_min, VEH.u_max, 4)
        native = np.asarray(control.quadrotor_dynamics(x, u, params))
        assert np.allclose(model_derivative(x, u, VEH), native, atol=1e-9)


def test_plant_matches_model_without_extras():
    """Ideal plant (no lag, drag, wind, mass error) = the model; semi-implicit Euler at 1 kHz over 0.2 s."""
    rng = np.random.default_rng(1)
    plant = Plant(VEH, IDEAL, [0.0, 0.0, 5.0], 0.3, rng, ground_z=-100.0)
    u = np.array([4.2, 4.0, 4.1, 4.05])
    x = np.concatenate([[0.0, 0.0, 5.0], np.zeros(3), [math.cos(0.15), 0, 0, math.sin(0.15)], np.zeros(3)])
    for _ in range(200):
        plant.step(1e-3, u)
    # Reference: model_derivative integrated with RK4 at 0.1 ms.
    h = 1e-4
    for _ in range(2000):
        k1 = model_derivative(x, u, VEH)
        k2 = model_derivative(x + h / 2 * k1, u, VEH)
        k3 = model_derivative(x + h / 2 * k2, u, VEH)
        k4 = model_derivative(x + h * k3, u, VEH)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    st = plant.state
    assert np.allclose(st.p_W, x[0:3], atol=5e-3)
    assert np.allclose(st.v_W, x[3:6], atol=2e-2)
    assert np.allclose(st.w_B, x[10:13], atol=2e-2)


def test_inner_loop_hovers_ideal_plant():
    st = _hover(IDEAL)
    assert abs(st.v_W[2]) < 0.05 and abs(st.p_W[2] - 2.0) < 0.2
    assert np.linalg.norm(st.w_B) < 1e-3
    assert np.allclose(st.u, math.sqrt(VEH.mass_kg * 9.81 / (4 * VEH.k_tau)), atol=0.05)


def test_mass_error_makes_the_nominal_hover_thrust_sink():
    cfg = PlantConfig(wind_mean_mps=[0, 0, 0], gust_std_mps=0.0, motor_tau_s=0.0)
    st = _hover(cfg, seconds=2.0)
    # 5 % heavier than nominal: a = −(0.05/1.05)·g, slightly damped by the vertical rotor drag (0.1/s).
    expected = -(0.05 / 1.05) * 9.81 * (1 - math.exp(-0.1 * 2.0)) / 0.1
    assert st.v_W[2] == pytest.approx(expected, rel=0.02)
    st2 = _hover(cfg, seconds=2.0, thrust_scale=1.05)
    assert abs(st2.v_W[2]) < 0.01


def test_wind_pushes_a_level_hover_downwind():
    st = _hover(PlantConfig(mass_error=0.0, wind_mean_mps=[3.0, 0.0, 0.0], gust_std_mps=0.0), seconds=8.0)
    assert st.v_W[0] > 1.5 and abs(st.v_W[1]) < 0.3


def test_inner_loop_tracks_body_rates_and_respects_motor_bounds():
    plant = Plant(VEH, PlantConfig(), [0.0, 0.0, 10.0], 0.0, np.random.default_rng(2), ground_z=-100.0)
    inner = InnerLoop(VEH, InnerLoopConfig())
    dt = 1e-3
    cmd = [1.0, -0.5, 0.8]
    for i in range(300):
        u = inner.motor_commands(VEH.mass_kg * 9.81, cmd, plant._w, dt)
        assert all(VEH.u_min - 1e-12 <= ui <= VEH.u_max + 1e-12 for ui in u)
        plant.step(dt, u)
    assert np.allclose(plant.state.w_B, cmd, atol=0.1)
    # An impossible demand saturates cleanly, never NaN.
    u = inner.motor_commands(1e4, [400.0, -400.0, 400.0], plant._w, dt)
    assert all(VEH.u_min <= ui <= VEH.u_max for ui in u) and all(math.isfinite(ui) for ui in u)
    assert inner.motor_commands(5.0, [0, 0, 0], plant._w, dt, armed=False) == [VEH.u_min] * 4


def test_ground_contact_keeps_a_disarmed_drone_level_and_still():
    plant = Plant(VEH, PlantConfig(), [1.0, 2.0, 0.0], 0.7, np.random.default_rng(0))
    for _ in range(500):
        plant.step(1e-3, [VEH.u_min] * 4)
    st = plant.state
    assert st.on_ground and np.allclose(st.p_W, [1.0, 2.0, 0.0]) and np.allclose(st.v_W, 0.0)
    assert math.atan2(2 * st.q_WB[0] * st.q_WB[3], 1 - 2 * st.q_WB[3] ** 2) == pytest.approx(0.7)


def test_imu_static_reading_and_noise_statistics():
    plant = Plant(VEH, PlantConfig(), [0.0, 0.0, 0.0], 0.0, np.random.default_rng(0))
    cfg = ImuNoiseConfig(accel_bias_init_mps2=0.0, gyro_bias_init_rps=0.0, accel_bias_walk=0.0, gyro_bias_walk=0.0)
    imu = SimulatedImu(cfg, 200.0, np.random.default_rng(5))
    samples = [imu.sample(k / 200.0, plant.state) for k in range(2000)]
    acc = np.array([s.accel_B for s in samples])
    gyr = np.array([s.gyro_B for s in samples])
    assert np.allclose(acc.mean(axis=0), [0, 0, 9.81], atol=0.005)  # specific force at rest: +g up
    assert acc.std(axis=0) == pytest.approx([cfg.accel_noise_mps2] * 3, rel=0.1)
    assert gyr.std(axis=0) == pytest.approx([cfg.gyro_noise_rps] * 3, rel=0.1)


def test_imu_bias_random_walk_grows_like_sqrt_time():
    plant = Plant(VEH, PlantConfig(), [0.0, 0.0, 0.0], 0.0, np.random.default_rng(0))
    cfg = ImuNoiseConfig(accel_bias_init_mps2=0.0, gyro_bias_init_rps=0.0, accel_bias_walk=0.01)
    ends = []
    for seed in range(40):
        imu = SimulatedImu(cfg, 200.0, np.random.default_rng(seed))
        for k in range(2000):  # 10 s
            imu.sample(k / 200.0, plant.state)
        ends.append(imu.accel_bias)
    assert np.std(np.array(ends)) == pytest.approx(0.01 * math.sqrt(10.0), rel=0.25)


def test_imu_specific_force_in_a_tilted_climb():
    """Rotating the plant: specific force = Rᵀ(a − g) is what the IMU reads."""
    rng = np.random.default_rng(0)
    plant = Plant(VEH, IDEAL, [0.0, 0.0, 5.0], 0.0, rng, ground_z=-100.0)
    imu = SimulatedImu(ImuNoiseConfig(accel_noise_mps2=0.0, gyro_noise_rps=0.0, accel_bias_init_mps2=0.0,
                                      gyro_bias_init_rps=0.0, accel_bias_walk=0.0, gyro_bias_walk=0.0), 200.0, rng)
    u = [4.6] * 4
    s = None
    for i in range(100):
        if i % 5 == 0:
            s = imu.sample(i * 1e-3, plant.state)
        plant.step(1e-3, u)
    thrust_acc = 4 * VEH.k_tau * 4.6 ** 2 / VEH.mass_kg
    assert s.accel_B == pytest.approx([0, 0, thrust_acc], abs=1e-6)
