"""Thrust honesty (issue 22, step 2): the online hover-thrust estimate, the mass it gives the NMPC, the tilt limit
and the saturation rule (attitude before thrust). Short closed loops of the real NmpcController on the simulator's
plant and IMU, the plant differing from the controller's model (tests/python/test_sim_plant_profiles.py); the
controller gets the true relative state (the estimators are tested elsewhere) and the simulated IMU's specific
force, never the plant's thrust or mass."""

from __future__ import annotations

import logging
import math

import numpy as np
import pytest

from nova.config import ConfigError, NovaConfig
from nova.config.control import HoverThrustConfig, VehicleConfig
from nova.control import ControlInput, DisturbanceObserver, NmpcController, nmpc_from_config
from nova.control.hover_thrust import HoverThrustEstimator
from nova.sim.config import ImuNoiseConfig, InnerLoopConfig, PlantConfig
from nova.sim.imu import SimulatedImu
from nova.sim.vehicle import flight_vehicle

G = 9.81
SEED = VehicleConfig()
MODEL_HOVER = SEED.mass_kg * G / SEED.thrust_max_N  # 0.25
TARGET_HEIGHT_M = 1.0  # the target's reference point above the ground
ON = {"hover_thrust": {"enabled": True}, "nmpc": {"tilt_max_deg": 45.0},
      "saturation": {"thrust_max_fraction": 0.9, "tilt_guard": True}, "rate_command_lead_s": 0.2}
"""Everything of this step turned on (docs/control.md, "Thrust honesty"). The rate command is the NMPC's own
(node 1, lead 0.2 s): with the tilt rows the plan's rotation ends within 0.3 s, so the default lead's command is
its braking end and the drone never pitches into the chase."""


def _airframe(profile: str) -> VehicleConfig:
    p = PlantConfig.profile(profile)
    return SEED if p.vehicle is None else p.vehicle


def _true_hover(profile: str) -> float:
    """The plant's hover thrust as a fraction of full thrust, the flight controller's unit (truth: only the test
    knows it)."""
    p, air = PlantConfig.profile(profile), _airframe(profile)
    return air.mass_kg * (1 + p.mass_error) * G / (p.thrust_scale * air.thrust_max_N)


def _fly(profile: str, seconds: float, control: dict, *, start_height: float, target_speed: float = 0.0,
         seed: int = 0, disturb=None):
    """The NMPC following a target (its reference 1 m above flat ground at z = 0) from d_safe = 6 m behind, 1 m
    above it; the target drives along +x at target_speed from t = 0 (a step). The drone starts at start_height,
    on the ground (0.15 m, idle motors) or in hover (the plant's own hover motor command, level, at rest).
    Control at 50 Hz on the latest 200 Hz IMU sample, plant at 1 kHz. Returns a dict of (n,) logs per tick."""
    cfg = NovaConfig.from_dict({"control": control})
    ctl = NmpcController(cfg, d_safe_m=6.0, vertical_offset_m=1.0)
    plant_cfg = PlantConfig.profile(profile)
    rng = np.random.default_rng(seed)
    plant, inner = flight_vehicle(cfg.control.vehicle, plant_cfg, InnerLoopConfig(), [-6.0, 0.0, start_height],
                                  0.0, rng, ground_z=0.0)
    if start_height > 0.2:
        air = _airframe(profile)
        plant._u = [math.sqrt(_true_hover(profile) * air.thrust_max_N / (4 * plant_cfg.thrust_scale
                                                                          * air.k_tau))] * 4
    imu = SimulatedImu(ImuNoiseConfig(), 200.0, np.random.default_rng(seed + 1))
    thrust, rates = 0.0, np.zeros(3)
    log = {k: [] for k in ("t", "z", "tilt_deg", "up_z", "theta", "thrust_N", "distance")}
    for i in range(int(round(seconds * 200))):
        t = i * 0.005
        st = plant.state
        f_B = imu.sample(t, st).accel_B
        if i % 4 == 0:
            x_tgt = target_speed * t
            p_T = st.p_W - np.array([x_tgt, 0.0, TARGET_HEIGHT_M])
            v_T = st.v_W - np.array([target_speed, 0.0, 0.0])
            out = ctl.command(ControlInput(t, p_T, v_T, st.q_WB, st.w_B, f_B_imu=f_B, t_last_update=t,
                                           ground_z_T=-TARGET_HEIGHT_M, v_W=st.v_W))
            thrust, rates = out.thrust_N, out.body_rates
            w, x, y, _ = st.q_WB
            up_z = 1 - 2 * (x * x + y * y)
            est = ctl.hover_thrust
            for k, v in (("t", t), ("z", st.p_W[2]), ("tilt_deg", math.degrees(math.acos(min(1.0, up_z)))),
                         ("up_z", up_z), ("theta", est.hover if est is not None else MODEL_HOVER),
                         ("thrust_N", thrust), ("distance", math.hypot(p_T[0], p_T[1]))):
                log[k].append(v)
        if disturb is not None:
            disturb(t, plant)
        plant.advance(5, 1e-3, inner, thrust, rates)
    out = {k: np.array(v) for k, v in log.items()}
    out["controller"] = ctl
    return out


# ------------------------------------------------------------------------------------------- the estimate


@pytest.mark.parametrize("profile", ["weak-battery", "heavy", "quadx-1kg"])
def test_the_hover_thrust_estimate_converges_within_5_percent_in_5_s(profile):
    """From the ground: the take-off ramp lifts the drone, then the filter converges; 5 s after the start the
    estimate is within 5 % of the plant's hover thrust (measured: 0.1 %; the quad-x flown with the seed's model,
    0.49 against the model's 0.25: 0.3 %) and the drone holds its height."""
    r = _fly(profile, 5.0, {"hover_thrust": {"enabled": True}}, start_height=0.15)
    truth = _true_hover(profile)
    assert abs(r["theta"][-1] / truth - 1) < 0.05
    late = r["t"] > 4.0
    assert np.all(np.abs(r["theta"][late] / truth - 1) < 0.05)
    assert np.all(np.abs(r["z"][late] - 2.0) < 0.05)


def test_without_the_estimate_a_weak_battery_hangs_below_its_goal():
    """What the estimate fixes: the NMPC has no integral action, so a model 30 % short of the hover thrust holds
    the drone where its position error pays for the missing thrust (measured: 1.59 m for a 2 m goal)."""
    r = _fly("weak-battery", 5.0, {"hover_thrust": {"enabled": False}}, start_height=0.15)
    assert r["z"][-1] < 1.7 and r["theta"][-1] == MODEL_HOVER


def test_by_default_a_weak_battery_reaches_its_goal():
    """The estimate is on by default: from the ground the same weak battery climbs to its 2 m goal."""
    r = _fly("weak-battery", 5.0, {}, start_height=0.15)
    assert r["controller"].hover_thrust is not None
    assert abs(r["theta"][-1] / _true_hover("weak-battery") - 1) < 0.05 and abs(r["z"][-1] - 2.0) < 0.1


def test_the_estimate_follows_a_motor_degraded_in_flight():
    """The campaigns' motor-degraded fault (one motor at 80 % from t = 2 s: the total thrust 5 % lower) in hover:
    the estimate follows within 3 % from 2 s after the fault (measured −0.8 … +1.1 %) and the height comes back to
    its goal (measured 2.00 m at 8 s); without it the drone hangs 0.1 m low (measured 1.90 m)."""
    def degrade(t, plant):
        if t >= 2.0 and plant.motor_scales[0] == 1.0:
            plant.set_motor_scales([0.8, 1.0, 1.0, 1.0])

    truth = _true_hover("nominal") / (1 - 0.2 / 4)
    on = _fly("nominal", 8.0, {}, start_height=2.0, disturb=degrade)
    late = on["t"] >= 4.0
    assert np.all(np.abs(on["theta"][late] / truth - 1) < 0.03)
    assert abs(on["z"][-1] - 2.0) < 0.05 and on["z"].min() > 1.8
    off = _fly("nominal", 8.0, {"hover_thrust": {"enabled": False}}, start_height=2.0, disturb=degrade)
    assert off["z"][-1] < 1.95


def test_the_estimate_stays_at_the_model_on_a_nominal_plant():
    r = _fly("nominal", 5.0, {"hover_thrust": {"enabled": True}}, start_height=2.0)
    assert abs(r["theta"][-1] / _true_hover("nominal") - 1) < 0.03  # the plant's 5 % mass error found
    assert abs(r["z"][-1] - 2.0) < 0.2


def test_the_filter_fuses_only_in_the_air_inside_its_gates():
    est = HoverThrustEstimator(MODEL_HOVER)
    level = np.array([1.0, 0.0, 0.0, 0.0])
    truth = 0.35
    for k in range(50):  # in the air at hover: f_z = g c / θ
        est.update(0.02 * k, truth, [0.0, 0.0, G], level, airborne=True)
    assert est.hover == pytest.approx(truth, rel=0.01) and est.std < 0.01 and est.fused == 50
    before = (est.hover, est.fused)
    est.update(1.0, 0.35, [0.0, 0.0, G + 5.0], level, airborne=True)  # vertical acceleration over the gate
    est.update(1.02, 0.99, [0.0, 0.0, G], level, airborne=True)  # command at the mixer's limit
    est.update(1.04, 0.35, None, level, airborne=True)  # no IMU sample yet
    est.update(1.06, 0.35, [0.0, 0.0, G], level, airborne=True, speed_mps=12.0)  # fast: rotor drag along z
    assert (est.hover, est.fused) == before
    ground = HoverThrustEstimator(MODEL_HOVER)
    ground.update(0.0, 0.2, [0.0, 0.0, G], level, airborne=False)
    ground.update(0.1, 0.2, [0.0, 0.0, G], level, airborne=False)  # asks for less than θ̂: unchanged
    assert ground.hover == pytest.approx(MODEL_HOVER, rel=1e-12) and ground.fused == 0
    ground.update(0.2, 0.3, [0.0, 0.0, G], level, airborne=False)  # asks to climb and stays: the ramp
    assert ground.hover == pytest.approx(MODEL_HOVER * (1 + 0.5 * 0.1)) and ground.fused == 0



def test_a_stalled_imu_sample_is_fused_once():
    """A stalled IMU leaves its last sample in place; fused again against the commands sent since, it walked θ̂ to
    twice the hover thrust in the runtime's SITL (docs/runtime.md). Each sample is fused once, by its time."""
    level = np.array([1.0, 0.0, 0.0, 0.0])
    est = HoverThrustEstimator(MODEL_HOVER)
    for k in range(50):
        est.update(0.02 * k, 0.3, [0.0, 0.0, G], level, airborne=True, f_B_t=0.02 * k - 0.001)
    before = (est.hover, est.fused)
    for k in range(50, 100):  # the stall: the commands climb, the sample stays
        est.update(0.02 * k, 0.3 + 0.01 * (k - 50), [0.0, 0.0, G], level, airborne=True, f_B_t=0.979)
    assert (est.hover, est.fused) == before
    est.update(2.0, 0.3, [0.0, 0.0, G], level, airborne=True, f_B_t=1.999)  # the stream is back
    assert est.fused == before[1] + 1
    # without sample times (a caller with a fresh sample on every tick) every call fuses, as before
    same = HoverThrustEstimator(MODEL_HOVER)
    for k in range(3):
        same.update(0.02 * k, 0.3, [0.0, 0.0, G], level, airborne=True)
    assert same.fused == 3

def test_the_nmpc_sees_the_estimated_mass():
    r = _fly("weak-battery", 5.0, {"hover_thrust": {"enabled": True}}, start_height=2.0)
    ctl = r["controller"]
    assert ctl.nmpc.mass == pytest.approx(ctl.hover_thrust.hover * SEED.thrust_max_N / G)
    assert ctl.hover_thrust_N == pytest.approx(ctl.hover_thrust.hover * SEED.thrust_max_N)
    assert ctl.observer.mass_kg == ctl.nmpc.mass
    assert np.mean(r["thrust_N"][r["t"] > 4.0]) == pytest.approx(_true_hover("weak-battery") * SEED.thrust_max_N,
                                                                  rel=0.05)


def test_the_nmpc_never_commands_more_than_full_thrust():
    """Issue 22 saw 55 N on `heavy` (51 N full thrust): that was the runner tests' stand-in controller; the
    NMPC's inputs are boxed, so its command stays ≤ 4 k_τ u_max² however short of thrust the plant is."""
    r = _fly("heavy", 3.0, {}, start_height=0.15)
    assert r["thrust_N"].max() <= SEED.thrust_max_N * (1 + 1e-9)


# ----------------------------------------------------------------------- tilt limit, attitude before thrust


@pytest.mark.parametrize("profile", ["weak-battery", "nominal", "quadx-1kg"])
def test_a_10_mps_chase_from_hover_keeps_the_tilt_limit(profile):
    """The issue's case on the seed's airframe with a battery that lost 30 % (thrust_scale 0.7: the model's
    thrust is 1/0.7 = 1.43 × what is there, a 30 % loss of what it believes), on the nominal plant, and on the
    1 kg / 20 N quad-x flown with the seed's model (51 N believed: 2.5 × what is there): the target
    jumps to 10 m/s while the drone hovers with the model's hover thrust still in its estimate. The tilt rows are
    soft and linearised: the tilt reaches the limit (measured 45.0°), the guard acts above it."""
    r = _fly(profile, 6.0, ON, start_height=2.0, target_speed=10.0)
    assert r["tilt_deg"].max() < 45.5
    assert r["up_z"].min() > 0.7 and r["z"].min() > 1.0  # no flip, no ground contact
    late = r["t"] > 4.0
    assert np.all(np.abs(r["distance"][late] - 6.0) < 1.5)  # and it follows (measured 6.7-6.9 m)


def test_without_the_tilt_limit_the_same_chase_tilts_past_60_degrees():
    """The NMPC alone (no tilt rows, no guard) on the same chase: it believes it has thrust to spare and pitches
    far over."""
    r = _fly("weak-battery", 3.0, {"saturation": {"flip_guard_deg": None}}, start_height=2.0, target_speed=10.0)
    assert r["tilt_deg"].max() > 60.0


@pytest.mark.parametrize("profile", ["weak-battery", "heavy", "nominal", "quadx-1kg"])
def test_with_the_defaults_a_10_mps_chase_from_hover_does_not_flip(profile):
    """The issue's chase with the defaults (the flip guard and the hover-thrust estimate, no tilt rows): the
    tilt, 63–84° without the guard on the seed's airframe (nominal 83.9°), stays below 70° (measured 56–65°; 51–64°
    with the estimate off) and the drone keeps its height (lowest 1.99 m of 2 m; with the estimate off the weak
    battery sagged to 1.64 m and the quad-x to 1.19 m)."""
    r = _fly(profile, 6.0, {}, start_height=2.0, target_speed=10.0)
    assert r["tilt_deg"].max() < 70.0 and r["z"].min() > 1.5


def test_the_default_flip_guard_turns_a_tilt_past_60_degrees_back():
    """On by default whatever the tilt rows (control.saturation.flip_guard_deg 60): the rate command pushing a
    70° tilt further is turned around along the tilt's own axis; None leaves it to the NMPC."""
    a = math.radians(70.0)
    q = np.array([math.cos(a / 2), 0.0, math.sin(a / 2), 0.0])
    push = np.array([0.0, 3.0, 0.0])
    n = np.cross([0.0, 0.0, 1.0], [-math.sin(a), 0.0, math.cos(a)])
    fixed = NmpcController(NovaConfig(), d_safe_m=6.0)._guard_tilt(q, push)
    assert fixed @ n == pytest.approx(5.0 * (math.cos(math.radians(60.0)) - math.cos(a))) and fixed @ n > 0
    off = NovaConfig.from_dict({"control": {"saturation": {"flip_guard_deg": None}}})
    assert np.array_equal(NmpcController(off, d_safe_m=6.0)._guard_tilt(q, push), push)
    # Below 60° the NMPC's command passes untouched.
    b = math.radians(55.0)
    q55 = np.array([math.cos(b / 2), 0.0, math.sin(b / 2), 0.0])
    assert np.array_equal(NmpcController(NovaConfig(), d_safe_m=6.0)._guard_tilt(q55, push), push)


def test_the_tilt_guard_brings_the_rate_command_back_under_the_limit():
    cfg = NovaConfig.from_dict({"control": ON})
    ctl = NmpcController(cfg, d_safe_m=6.0)
    a = math.radians(50.0)  # pitched 50° about y, limit 45°
    q = np.array([math.cos(a / 2), 0.0, math.sin(a / 2), 0.0])
    push = np.array([0.0, 2.0, 0.0])  # pitching further
    fixed = ctl._guard_tilt(q, push)
    up_B = np.array([-math.sin(a), 0.0, math.cos(a)])
    n = np.cross([0.0, 0.0, 1.0], up_B)
    assert fixed @ n == pytest.approx(5.0 * (math.cos(math.radians(45.0)) - math.cos(a)))
    assert fixed[0] == 0.0 and fixed[2] == 0.0  # only the tilt's own axis is touched
    level = np.array([1.0, 0.0, 0.0, 0.0])
    assert np.array_equal(ctl._guard_tilt(level, push), push)


def test_a_saturated_thrust_is_capped_and_warned_once(caplog):
    cfg = NovaConfig.from_dict({"control": ON})
    ctl = NmpcController(cfg, d_safe_m=6.0)
    with caplog.at_level(logging.WARNING, logger="nova.control.controller"):
        for _ in range(3):
            thrust_N, c = ctl._cap_thrust(SEED.thrust_max_N, 1.0)
            assert c == 0.9 and thrust_N == pytest.approx(0.9 * SEED.thrust_max_N)
    assert ctl._cap_thrust(20.0, 0.4) == (20.0, 0.4)
    assert len([m for m in caplog.messages if "thrust command saturated" in m]) == 1
    assert ctl.saturation_ticks["thrust_capped"] == 3


# --------------------------------------------------------------------------------------- settings, defaults


def test_the_defaults_estimate_the_hover_thrust_and_guard_only_against_a_flip():
    c = NovaConfig().control
    assert c.hover_thrust.enabled and c.nmpc.tilt_max_deg == 180.0
    assert c.saturation.thrust_max_fraction == 1.0 and not c.saturation.tilt_guard
    assert c.saturation.flip_guard_deg == 60.0  # the one saturation action on by default
    ctl = NmpcController(NovaConfig(), d_safe_m=6.0)
    assert ctl.hover_thrust.hover == pytest.approx(MODEL_HOVER) and ctl.hover_thrust_N == pytest.approx(SEED.mass_kg * G)
    assert ctl.nmpc.mass == SEED.mass_kg  # before the first fuse the model's mass
    off = NmpcController(NovaConfig.from_dict({"control": {"hover_thrust": {"enabled": False}}}), d_safe_m=6.0)
    assert off.hover_thrust is None and off.hover_thrust_N is None


@pytest.mark.parametrize("bad", [
    {"hover_thrust": {"init_std": 0.0}}, {"hover_thrust": {"accel_gate_mps2": -1.0}},
    {"hover_thrust": {"command_min": 0.9, "command_max": 0.5}}, {"hover_thrust": {"hover_min": 0.6, "hover_max": 0.4}},
    {"hover_thrust": {"enabled": "maybe"}}, {"saturation": {"thrust_max_fraction": 0.2}},
    {"saturation": {"thrust_max_fraction": 1.5}}, {"saturation": {"tilt_guard": True}},
    {"saturation": {"tilt_return_rate": 0.0}}, {"saturation": {"flip_guard_deg": 180.0}},
    {"saturation": {"flip_guard_deg": 0.0}},
])
def test_bad_settings_are_rejected(bad):
    with pytest.raises(ValueError):
        NovaConfig.from_dict({"control": bad})


def test_bad_arguments_are_rejected_with_named_errors():
    with pytest.raises(ConfigError, match="tilt_guard needs a tilt limit"):
        NovaConfig.from_dict({"control": {"saturation": {"tilt_guard": True}}})
    with pytest.raises(ValueError, match="model_hover must be"):
        HoverThrustEstimator(1.5)
    with pytest.raises(ValueError, match="model_hover must be"):
        HoverThrustEstimator(float("nan"), HoverThrustConfig())
    mpc = nmpc_from_config(NovaConfig())
    for bad in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="mass"):
            mpc.set_mass(bad)
    assert mpc.mass == SEED.mass_kg
    with pytest.raises(ValueError, match="mass_kg"):
        DisturbanceObserver(1.3).set_mass(0.0)
