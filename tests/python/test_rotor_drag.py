"""Rotor drag in the NMPC's model (issue 22, docs/control.md "Rotor drag in the model"): the model's drag is the
plant's, the controller gives it the air velocity from v_W, the observer does not feed it forward twice, and on the
quad-x plant it removes the trail the default feed-forward leaves."""

from __future__ import annotations

import math

import numpy as np
import pytest

from nova.bench import track
from nova.config import ConfigError, NovaConfig
from nova.control import DisturbanceObserver, NmpcController, QuadrotorParams, rk4_step
from nova.control.controller import ControlInput
from nova.rotations import rotation_matrix
from nova.sim.config import PlantConfig

DRAG = [0.3, 0.3, 0.1]


def _state(v, q):
    return np.concatenate([[6.0, 0.0, 2.0], v, q, [0.0, 0.0, 0.0]])


def test_the_models_drag_is_minus_R_D_Rt_of_the_air_velocity_and_bad_coefficients_are_refused():
    P0, P = QuadrotorParams(), QuadrotorParams(drag_xy=0.3, drag_z=0.1)
    assert (P.drag_xy, P.drag_z) == (0.3, 0.1) and (P0.drag_xy, P0.drag_z) == (0.0, 0.0)
    q = np.array([0.9, 0.2, -0.3, 0.25])
    q /= np.linalg.norm(q)
    v = np.array([4.0, -2.0, 1.0])
    u = np.full(4, P.hover_input)
    x = _state(v, q)
    R = rotation_matrix(q)
    expected = -R @ np.diag(DRAG) @ R.T @ v
    dt = 1e-4  # one short RK4 step: Δv/dt → v̇, the drag the difference between the two models
    dv = (rk4_step(x, u, dt, P)[3:6] - rk4_step(x, u, dt, P0)[3:6]) / dt
    np.testing.assert_allclose(dv, expected, rtol=1e-3)
    with pytest.raises(ValueError, match="drag"):
        QuadrotorParams(drag_xy=-0.1)
    with pytest.raises(ValueError, match="drag"):
        QuadrotorParams(drag_z=float("nan"))


def test_the_configuration_takes_symmetric_non_negative_drag_only():
    cfg = NovaConfig().updated({"control": {"vehicle": {"rotor_drag": DRAG}}})
    assert cfg.control.vehicle.rotor_drag == DRAG
    assert NovaConfig().control.vehicle.rotor_drag == [0.0, 0.0, 0.0]  # the seed's model
    for bad in ([0.3, 0.2, 0.1], [-0.1, -0.1, 0.0], [0.3, 0.3, float("inf")]):
        with pytest.raises((ConfigError, ValueError), match="rotor_drag"):
            NovaConfig().updated({"control": {"vehicle": {"rotor_drag": bad}}})


def _input(v_T, v_W, t=0.0, height=2.0):
    return ControlInput(t=t, p_T=np.array([-8.0, 0.0, height]), v_T=np.asarray(v_T, float), q_TB=np.array([1.0, 0, 0, 0]),
                        w_B=np.zeros(3), t_last_update=t, v_W=None if v_W is None else np.asarray(v_W, float))


def test_the_controller_gives_the_nmpc_the_air_velocity_of_T_from_v_W():
    cfg = NovaConfig().updated({"control": {"vehicle": {"rotor_drag": DRAG}}})
    ctl = NmpcController(cfg)
    ctl.command(_input([0.5, 0.0, 0.0], [6.0, 1.0, 0.0]))
    np.testing.assert_allclose(ctl.nmpc.air_velocity, [5.5, 1.0, 0.0])  # c = v_W − v_T
    ctl.command(_input([0.5, 0.0, 0.0], None, t=0.02))  # v_W unknown: the drag acts on v_T alone
    np.testing.assert_allclose(ctl.nmpc.air_velocity, 0.0)
    plain = NmpcController(NovaConfig())
    plain.command(_input([0.5, 0.0, 0.0], [6.0, 1.0, 0.0]))
    np.testing.assert_allclose(plain.nmpc.air_velocity, 0.0)  # the seed's model is left alone


def test_the_observer_leaves_out_the_drag_the_model_has():
    """A drone flying at 6 m/s through still air, level: the accelerometer feels the drag. Without the model's drag
    the observer's drone part is that drag; with it, nothing is left."""
    q = np.array([1.0, 0.0, 0.0, 0.0])
    drag_T = -0.3 * np.array([6.0, 0.0, 0.0])
    f_B = np.array([0.0, 0.0, 9.81]) + drag_T  # level: body = T axes
    parts = {}
    for name, a_model in (("seed", None), ("drag", drag_T)):
        obs = DisturbanceObserver(1.3)
        for i in range(200):
            obs.set_thrust(1.3 * 9.81)
            obs.update(0.02 * i, np.zeros(3), q, f_B, a_model_T=a_model)
        parts[name] = obs.d_drone.copy()
    np.testing.assert_allclose(parts["seed"], drag_T, atol=1e-6)
    np.testing.assert_allclose(parts["drag"], 0.0, atol=1e-6)
    with pytest.raises(ValueError, match="a_model_T"):
        DisturbanceObserver(1.3).update(0.0, np.zeros(3), q, f_B, a_model_T=[np.nan, 0.0, 0.0])


def _quadx(drag, ff="closing"):
    return NovaConfig().updated({"control": {"vehicle": {**NovaConfig().control.vehicle.profile("quadx-1kg")
                                                         .model_dump(), "rotor_drag": drag},
                                             "reference": {"d_safe_m": 8.0, "disturbance_feedforward": ff}}})


def test_with_the_plants_drag_in_the_model_the_default_feedforward_no_longer_trails_on_the_line():
    """The quad-x 1 kg plant (drag 0.3/s: 3 m/s² at 10 m/s), the line at 10 m/s, the default `closing`
    feed-forward and rate lead: the seed's model trails ≈ 2 m behind, the model with the plant's drag does not."""
    seed = track.fly("line", "nmpc", _quadx([0.0, 0.0, 0.0]), "quadx-1kg", duration_s=15.0)
    drag = track.fly("line", "nmpc", _quadx(DRAG), "quadx-1kg", duration_s=15.0)
    assert not (seed.lost or drag.lost)
    assert seed.rms_distance_error_m > 1.0
    assert drag.rms_distance_error_m < 0.5 * seed.rms_distance_error_m
    assert drag.distance_min_m > 6.0


def test_a_wrong_drag_coefficient_is_absorbed_by_the_drone_feedforward():
    """The model's drag 0.3/s on a plant with none, or with twice as much: with the drone's part of the disturbance
    fed forward (`drone+closing`) the line stays within 0.5 m RMS either way."""
    for scale in (0.0, 2.0):
        plant = PlantConfig.profile("quadx-1kg")
        plant = PlantConfig(**{**plant.model_dump(), "rotor_drag": [scale * d for d in plant.rotor_drag]})
        r = track.fly("line", "nmpc", _quadx(DRAG, "drone+closing"), plant, duration_s=15.0)
        assert not r.lost and r.rms_distance_error_m < 0.5, scale


def test_the_field_of_view_climb_answers_the_tilt_of_the_models_drag():
    """At 15 m/s over the ground the model's drag (4.5 m/s²) leans the drone 25° forward, 8 m behind a target 0.5 m
    below: the climb must see that drag, which the observer no longer holds. On the first tick (the observer only
    initialises, d̂ = 0) the acceleration the climb answers is the model's drag alone, and the climb starts."""
    ticks = {}
    for name, drag in (("seed", [0.0, 0.0, 0.0]), ("drag", DRAG)):
        ctl = NmpcController(NovaConfig().updated({"control": {"vehicle": {"rotor_drag": drag}}}))
        ctl.command(_input([0.0, 0.0, 0.0], [15.0, 0.0, 0.0], t=0.0, height=0.5))
        first = ctl.view_acceleration_T.copy()
        ctl.command(_input([0.0, 0.0, 0.0], [15.0, 0.0, 0.0], t=0.02, height=0.5))
        ticks[name] = (first, ctl.extra_height_m)
    np.testing.assert_allclose(ticks["seed"][0], 0.0)
    np.testing.assert_allclose(ticks["drag"][0], [-4.5, 0.0, 0.0], atol=1e-9)
    assert ticks["drag"][1] > 0.0  # climbing (rate-limited: 1.5 m/s × 0.02 s)


def _level_flight_samples(n, drag, v_W, yaw=0.7, seed=3):
    """The accelerometer of a level drone flying at v_W through still air with drag `drag` along body x, y."""
    from nova._core import geometry as g

    q = np.asarray(g.yaw_quat(yaw), dtype=float)
    v_B = rotation_matrix(q).T @ np.asarray(v_W, dtype=float)
    rng = np.random.default_rng(seed)
    for i in range(n):
        f_B = np.array([-drag * v_B[0], -drag * v_B[1], 9.81]) + rng.normal(0.0, 0.3, 3)
        yield 0.005 * i, f_B, q


def test_the_drag_estimate_finds_the_coefficient_from_the_accelerometer():
    from nova.config.control import DragEstimateConfig
    from nova.control import DragEstimator

    est = DragEstimator(0.0)
    for t, f_B, q in _level_flight_samples(400, 0.3, [10.0, 3.0, 0.0]):
        est.update(t, f_B, q, [10.0, 3.0, 0.0], w_B=np.zeros(3), f_B_t=t)
    assert est.fused == 400
    assert est.drag_xy == pytest.approx(0.3, abs=0.02) and est.std < 0.02
    # too slow through the air, turning too fast, a sample seen before, a non-finite one: nothing is fused
    slow = DragEstimator(0.1)
    for t, f_B, q in _level_flight_samples(50, 0.3, [1.0, 0.5, 0.0]):
        slow.update(t, f_B, q, [1.0, 0.5, 0.0])
    assert slow.fused == 0 and slow.drag_xy == 0.1
    spin = DragEstimator(0.1)
    spin.update(0.0, np.array([-3.0, 0.0, 9.81]), [1.0, 0, 0, 0], [10.0, 0.0, 0.0], w_B=[0.0, 0.0, 3.0])
    assert spin.fused == 0
    once = DragEstimator(0.1)
    for _ in range(3):
        once.update(0.1, np.array([-3.0, 0.0, 9.81]), [1.0, 0, 0, 0], [10.0, 0.0, 0.0], f_B_t=0.05)
    assert once.fused == 1
    once.update(0.2, np.array([np.nan, 0.0, 9.81]), [1.0, 0, 0, 0], [10.0, 0.0, 0.0])
    assert once.fused == 1 and math.isfinite(once.drag_xy)
    with pytest.raises(ValueError, match="initial"):
        DragEstimator(-0.1)
    with pytest.raises(ValueError, match="initial"):
        DragEstimator(5.0, DragEstimateConfig(max_drag=2.0))
    with pytest.raises(ValueError, match="shapes"):
        DragEstimator(0.1).update(0.0, np.zeros(2), [1.0, 0, 0, 0], [10.0, 0.0, 0.0])


def test_in_flight_the_drag_estimate_gives_the_model_the_plants_drag_and_none_where_there_is_none():
    """The quad-x plant on the line at 10 m/s, the model starting from the seed's (no drag): the estimate finds
    the plant's 0.3/s (wind and gusts bias it by some 20 %) and the trail goes; on a drag-free plant it stays at 0."""
    found = {}
    for scale in (0.0, 1.0):
        plant = PlantConfig.profile("quadx-1kg")
        plant = PlantConfig(**{**plant.model_dump(), "rotor_drag": [scale * d for d in plant.rotor_drag]})
        cfg = _quadx([0.0, 0.0, 0.0]).updated({"control": {"drag_estimate": {"enabled": True}}})
        seen = []
        command = NmpcController.command

        def recording(self, inp):
            out = command(self, inp)
            seen.append((self.drag_estimate.drag_xy, self.nmpc.drag[0]))
            return out

        NmpcController.command = recording
        try:
            r = track.fly("line", "nmpc", cfg, plant, duration_s=15.0)
        finally:
            NmpcController.command = command
        assert not r.lost
        assert seen[-1][0] == seen[-1][1]  # the model flies the estimate
        found[scale] = (np.array([s[0] for s in seen[250:]]), r.rms_distance_error_m)
    assert found[0.0][0].max() < 0.05
    assert 0.2 < found[1.0][0].min() and found[1.0][0].max() < 0.4
    assert found[1.0][1] < 0.5


def test_the_controller_takes_the_accelerometer_bias_off_before_the_drag_estimate():
    """Level flight at 10 m/s along body x with 0.3/s of drag, read by an accelerometer biased by 0.5 m/s² along
    body x: with the bias estimate given, the controller's drag estimate is the drag's; without, the bias's too."""
    cfg = NovaConfig().updated({"control": {"drag_estimate": {"enabled": True}}})
    found = {}
    for name, bias in (("corrected", [0.5, 0.0, 0.0]), ("raw", None)):
        ctl = NmpcController(cfg)
        for i, (t, f_B, q) in enumerate(_level_flight_samples(200, 0.3, [10.0, 0.0, 0.0], yaw=0.0)):
            ctl.command(ControlInput(t=t, p_T=np.array([-8.0, 0.0, 2.0]), v_T=np.zeros(3), q_TB=q, w_B=np.zeros(3),
                                     f_B_imu=f_B + [0.5, 0.0, 0.0], t_last_update=t, v_W=np.array([10.0, 0.0, 0.0]),
                                     accel_bias_B=None if bias is None else np.array(bias)))
        found[name] = ctl.drag_estimate.drag_xy
    assert found["corrected"] == pytest.approx(0.3, abs=0.02)
    assert found["raw"] == pytest.approx(0.25, abs=0.02)  # (0.3·10 − 0.5) / 10
