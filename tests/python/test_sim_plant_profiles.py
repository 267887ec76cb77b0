"""Vehicle profiles of the configuration and simulated plants that differ from the controller's model (issue 22):
each difference is flown in a short closed loop and shown to be applied; bad names and values are rejected."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydantic import ValidationError
from test_sim_vehicle import _attitude_hold_rates

from nova.config import ConfigError, NovaConfig
from nova.config.control import VehicleConfig
from nova.sim.config import InnerLoopConfig, PlantConfig, SimConfig
from nova.sim.vehicle import InnerLoop, flight_vehicle

G = 9.81
SEED = VehicleConfig()
QUADX = VehicleConfig.profile("quadx-1kg")
CALM = {"wind_mean_mps": [0.0, 0.0, 0.0], "gust_std_mps": 0.0}


def _calm(profile: str, **changes) -> PlantConfig:
    """Plant profile `profile` without wind or gusts, so that steady states are exact."""
    return PlantConfig(**{**PlantConfig.profile_values(profile), **CALM, **changes})


def _hover(plant_cfg: PlantConfig, model: VehicleConfig = SEED, seconds: float = 4.0, z_ref: float = 2.0):
    """A PID height hold on the model's mass (closed-loop poles at −4/s) flying `plant_cfg` from hover at 2 m,
    control at 200 Hz, the plant at 1 kHz. Returns (heights (n,), commanded thrust (n,) in the model's N, last plant state)."""
    plant, inner = flight_vehicle(model, plant_cfg, InnerLoopConfig(), [0.0, 0.0, z_ref], 0.3,
                                  np.random.default_rng(0), ground_z=-50.0)
    integral, zs, thrusts = 0.0, [], []
    for _ in range(int(seconds * 200)):
        st = plant.state
        e = z_ref - st.p_W[2]
        integral += e / 200
        R22 = 1 - 2 * (st.q_WB[1] ** 2 + st.q_WB[2] ** 2)
        thrust = model.mass_kg * (G + 48.0 * e - 12.0 * st.v_W[2] + 64.0 * integral) / max(R22, 0.5)
        plant.advance(5, 1e-3, inner, thrust, _attitude_hold_rates(st.q_WB))
        zs.append(st.p_W[2])
        thrusts.append(thrust)
    return np.array(zs), np.array(thrusts), plant.state


def _settled(plant_cfg, model=SEED):
    zs, thrusts, st = _hover(plant_cfg, model)
    assert zs.min() > 1.0, "the drone must stay airborne"
    assert abs(zs[-1] - 2.0) < 0.05 and np.linalg.norm(st.w_B) < 1e-3
    return float(thrusts[-200:].mean())


# ------------------------------------------------------------------------------------------------ profiles


def test_vehicle_profiles_are_the_seed_and_px4_sih_quadx():
    assert VehicleConfig.profile("seed") == VehicleConfig() == NovaConfig().control.vehicle
    assert SEED.thrust_max_N == pytest.approx(4 * 1.3 * G, rel=1e-3)  # ≈ 51 N, thrust-to-weight 4
    assert QUADX.mass_kg == 1.0 and QUADX.thrust_max_N == pytest.approx(20.0, abs=1e-12)
    assert QUADX.inertia == [0.025, 0.025, 0.030] and QUADX.k_mu / QUADX.k_tau == pytest.approx(0.02)
    assert QUADX.arm_length_m * math.sqrt(0.5) == pytest.approx(0.2)  # SIH_L_ROLL = SIH_L_PITCH


def test_a_vehicle_profile_is_selected_by_name_in_the_configuration():
    by_name = NovaConfig.from_dict({"control": {"vehicle": "quadx-1kg"}})
    assert by_name.control.vehicle == QUADX
    assert NovaConfig().updated({"control": {"vehicle": "quadx-1kg"}}) == by_name
    assert NovaConfig.from_dict(by_name.model_dump(mode="json")) == by_name  # a dump holds the values
    assert by_name.control.nmpc == NovaConfig().control.nmpc


def test_unknown_profile_names_and_bad_values_are_rejected():
    with pytest.raises(ValueError, match="unknown vehicle profile 'dji'; valid names: seed, quadx-1kg"):
        VehicleConfig.profile("dji")
    with pytest.raises(ConfigError, match="control.vehicle.*unknown vehicle profile 'dji'.*seed, quadx-1kg"):
        NovaConfig.from_dict({"control": {"vehicle": "dji"}})
    with pytest.raises(TypeError, match="named by a string"):
        VehicleConfig.profile(3)
    with pytest.raises(ValueError, match="unknown plant profile 'flat'; valid names: nominal, heavy"):
        PlantConfig.profile("flat")
    with pytest.raises(ValidationError, match="unknown vehicle profile"):
        PlantConfig(vehicle="dji")
    for bad in ({"thrust_scale": 0.0}, {"thrust_scale": 2.5}, {"rate_time_constant_scale": 0.1},
                {"rate_time_constant_scale": 5.0}, {"mass_error": 0.6}, {"thrust_scale": "0.7"}):
        with pytest.raises(ValidationError):
            PlantConfig(**bad)
    with pytest.raises(ValueError, match="time_constant_scale must be a finite number > 0"):
        InnerLoop(SEED, InnerLoopConfig(), time_constant_scale=0.0)
    with pytest.raises(TypeError, match="time_constant_scale must be a number"):
        InnerLoop(SEED, InnerLoopConfig(), time_constant_scale="2")


def test_plant_profiles_are_valid_and_nominal_is_the_default():
    assert PlantConfig.profile("nominal") == PlantConfig() == SimConfig().plant
    assert SimConfig(plant="weak-battery").plant.thrust_scale == 0.7
    p = PlantConfig.profile("quadx-1kg")
    assert p.vehicle == QUADX and p.motor_tau_s == 0.05 and p.mass_error == 0.0
    for name in PlantConfig.PROFILES:
        assert isinstance(PlantConfig.profile(name), PlantConfig)
    assert PlantConfig.profile("heavy").mass_error == 0.2 and PlantConfig.profile("light").mass_error == -0.2


def test_cli_plant_and_vehicle_options():
    from nova.cli import build_parser
    from nova.sim.cli import _stack_config

    args = build_parser().parse_args(["sim", "--scenario", "urban-maze", "--plant", "weak-battery",
                                      "--vehicle", "quadx-1kg"])
    assert args.plant == "weak-battery" and args.vehicle == "quadx-1kg"
    assert _stack_config(NovaConfig(), None, None, args.vehicle).control.vehicle == QUADX
    with pytest.raises(SystemExit):
        build_parser().parse_args(["sim", "--scenario", "urban-maze", "--plant", "flat"])
    with pytest.raises(SystemExit):
        build_parser().parse_args(["sim", "--scenario", "urban-maze", "--vehicle", "dji"])


# ------------------------------------------------------------------------------------ closed-loop differences


@pytest.fixture(scope="module")
def nominal_thrust():
    return _settled(_calm("nominal"))


def test_nominal_hover_needs_the_true_weight(nominal_thrust):
    assert nominal_thrust == pytest.approx(1.05 * SEED.mass_kg * G, rel=1e-3)  # mass_error 5 %


@pytest.mark.parametrize("profile, ratio", [("heavy", 1.20 / 1.05), ("light", 0.80 / 1.05),
                                            ("weak-battery", 1 / 0.7)])
def test_mass_and_thrust_errors_change_the_steady_hover_command(profile, ratio, nominal_thrust):
    assert _settled(_calm(profile)) == pytest.approx(ratio * nominal_thrust, rel=2e-3)


def test_another_airframe_is_flown_with_the_controllers_newtons():
    """The 1 kg / 20 N quad-x: with its own model the command is its weight; with the seed's model (51 N full
    thrust) the flight controller reads the command as a fraction of 51 N, so hovering takes 51/20 × its weight."""
    plant = _calm("quadx-1kg")
    assert _settled(plant, model=QUADX) == pytest.approx(QUADX.mass_kg * G, rel=1e-3)
    assert _settled(plant, model=SEED) == pytest.approx(QUADX.mass_kg * G * SEED.thrust_max_N / 20.0, rel=1e-3)


def _rate_rise_s(plant_cfg: PlantConfig, step_rps: float = 1.0, seconds: float = 0.4) -> float:
    """Time for the roll rate to reach 63 % of a roll-rate step from hover (s)."""
    plant, inner = flight_vehicle(SEED, plant_cfg, InnerLoopConfig(), [0.0, 0.0, 10.0], 0.0,
                                  np.random.default_rng(0), ground_z=-50.0)
    for k in range(int(seconds * 1000)):
        plant.advance(1, 1e-3, inner, SEED.mass_kg * G, [step_rps, 0.0, 0.0])
        if plant.state.w_B[0] >= 0.632 * step_rps:
            return (k + 1) * 1e-3
    raise AssertionError(f"the roll rate did not reach 63 % of the step in {seconds} s")


@pytest.mark.parametrize("motor_tau_s", [0.0, 0.03])
def test_the_rate_loop_time_constant_scale_slows_the_measured_rate_response(motor_tau_s):
    rise = {s: _rate_rise_s(_calm("nominal", motor_tau_s=motor_tau_s, rate_time_constant_scale=s))
            for s in (0.5, 1.0, 2.0)}
    assert rise[0.5] < rise[1.0] < rise[2.0]
    if motor_tau_s == 0.0:  # a first-order loop: 1/K_p = 50 ms, scaled exactly
        for s, t in rise.items():
            assert t == pytest.approx(0.05 * s, abs=2e-3)
    else:
        assert rise[2.0] > 1.5 * rise[1.0] and rise[0.5] < 0.8 * rise[1.0]


@pytest.mark.parametrize("profile", ["slow-rates", "fast-rates"])
def test_slower_and_faster_rate_loops_still_hover(profile, nominal_thrust):
    assert _settled(_calm(profile)) == pytest.approx(nominal_thrust, rel=2e-3)


def test_motor_lag_profile_delays_the_thrust():
    """A thrust step at hover: the motors' command reaches 63 % of the step after motor_tau_s."""
    def rise(plant_cfg):
        plant, inner = flight_vehicle(SEED, plant_cfg, InnerLoopConfig(), [0.0, 0.0, 10.0], 0.0,
                                      np.random.default_rng(0), ground_z=-50.0)
        hover = math.sqrt(SEED.mass_kg * G / SEED.thrust_max_N) * SEED.u_max
        plant._u = [hover] * 4
        target = math.sqrt(1.5 * SEED.mass_kg * G / SEED.thrust_max_N) * SEED.u_max
        for k in range(300):
            plant.advance(1, 1e-3, inner, 1.5 * SEED.mass_kg * G, [0.0, 0.0, 0.0])
            if plant.state.u[0] >= hover + 0.632 * (target - hover):
                return (k + 1) * 1e-3
        raise AssertionError("the motors did not follow the thrust step")

    assert rise(_calm("nominal")) == pytest.approx(0.03, abs=1.5e-3)
    assert rise(_calm("slow-motors")) == pytest.approx(0.06, abs=1.5e-3)
    assert _settled(_calm("slow-motors")) == pytest.approx(1.05 * SEED.mass_kg * G, rel=2e-3)


def test_the_mission_runner_flies_the_plant_profile():
    """The whole stack (fake world, detector and controller, test_pipeline.py) on the 1 kg / 20 N quad-x with its
    own model: it takes off, follows at d_safe and hovers on that airframe's weight (the seed's model would ask
    ≈ 13.6 N)."""
    from test_sim_runner import _run

    r = _run(duration=8.0, sim=SimConfig(plant="quadx-1kg"), config=NovaConfig.from_dict(
        {"control": {"vehicle": "quadx-1kg"}}))
    log, m = r.log, r.metrics
    late = log["t"] > 5.0
    d = np.linalg.norm((log["p_W"] - log["target_p_W"])[late, :2], axis=1)
    assert m["collisions"] == 0 and log["p_W"][:, 2].max() > 0.3
    assert np.all(np.abs(d - 6.0) < 1.5)
    assert 0.9 * G < np.mean(log["thrust_N"][late]) < 1.15 * G
