"""The mission runner with the analytic fake world and fake stack of test_pipeline.py (no native modules needed):
scheduling, latency, determinism, metrics and outputs."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from test_pipeline import FakeDetector, FakeMono, FakeWorld, fake_pipeline

from nova.config import NovaConfig
from nova.sim.config import SimConfig
from nova.sim.metrics import METRIC_FIELDS, markdown_table
from nova.sim.runner import run_mission


def _run(seed=0, duration=8.0, sim=SimConfig(), world=None, **kw):
    world = world or FakeWorld(speed=3.0)
    return run_mission(world, seed=seed, duration_s=duration, sim=sim, pipeline_factory=fake_pipeline,
                       detector=FakeDetector(), relative_disparity=FakeMono(), **kw)


@pytest.fixture(scope="module")
def run8():
    return _run()


def test_takes_off_acquires_and_follows(run8):
    log, m = run8.log, run8.metrics
    assert tuple(m) == METRIC_FIELDS
    assert log["p_W"][0, 2] == 0.0 and log["mode"][0] == "idle"
    assert log["p_W"][:, 2].max() > 0.3  # took off
    assert m["collisions"] == 0 and m["identity_switches"] == 0
    assert m["detection_rate"] > 0.95
    late = log["t"] > 5.0
    d = np.linalg.norm((log["p_W"] - log["target_p_W"])[late, :2], axis=1)
    assert np.all(np.abs(d - 6.0) < 1.5)
    assert m["sim_seconds"] == pytest.approx(8.0) and m["realtime_factor"] > 0


def test_frames_arrive_after_the_latency(run8):
    lat = np.array([f["t_arrival"] - f["t"] for f in run8.frames])
    assert np.allclose(lat, 0.04, atol=1e-9)
    gaps = np.diff([f["t"] for f in run8.frames])
    assert np.allclose(gaps, 1 / 30, atol=1e-3)


def test_camera_rate_and_latency_are_configurable():
    cfg = NovaConfig.from_dict({"camera": {"rate_hz": 60.0}})
    r = _run(duration=2.0, sim=SimConfig(perception_latency_s=0.0), config=cfg)
    assert len(r.frames) == pytest.approx(121, abs=1)
    assert all(f["t_arrival"] == f["t"] for f in r.frames)


def test_control_and_imu_rates_are_the_stacks_configuration():
    """One setting per rate: the runner ticks the pipeline's control at control.rate_hz (the NMPC's warm-start
    shift comes from the same field) and samples the IMU at imu.rate_hz."""
    calls = {"control": [], "imu": []}

    def counting(config, detector, mono, settings):
        pl = fake_pipeline(config, detector, mono, settings)
        control, on_imu = pl.control, pl.on_imu
        pl.control = lambda t: calls["control"].append(t) or control(t)
        pl.on_imu = lambda s: calls["imu"].append(s.t) or on_imu(s)
        return pl

    cfg = NovaConfig.from_dict({"control": {"rate_hz": 100.0}, "imu": {"rate_hz": 250.0}})
    run_mission(FakeWorld(speed=3.0), duration_s=1.0, config=cfg, pipeline_factory=counting,
                detector=FakeDetector(), relative_disparity=FakeMono())
    assert np.allclose(np.diff(calls["control"]), 0.01) and len(calls["control"]) == 101
    assert np.allclose(np.diff(calls["imu"]), 0.004) and len(calls["imu"]) == 251


def test_cli_rates_set_the_stacks_configuration():
    from nova.control import nmpc_settings_from_config
    from nova.sim.cli import _stack_config

    cfg = _stack_config(NovaConfig(), 60.0, 100.0)
    assert cfg.camera.rate_hz == 60.0 and cfg.control.rate_hz == 100.0
    assert nmpc_settings_from_config(cfg).shift_s == pytest.approx(0.01)
    assert _stack_config(NovaConfig(), None, None) == NovaConfig()


def test_deterministic_for_a_seed(run8):
    again = _run()
    for k in ("p_W", "v_W", "q_WB", "thrust_N"):
        assert np.array_equal(run8.log[k], again.log[k]), k
    other = _run(seed=1)
    assert not np.array_equal(run8.log["p_W"], other.log["p_W"])


def test_collision_is_counted_against_true_geometry():
    # A thin pole 0.25 m behind the drone's start: the 0.2 m body overlaps it until the drone leaves.
    world = FakeWorld(speed=3.0, cylinders=[(-8.25, 0.0, 0.1)])
    r = _run(world=world, duration=4.0)
    assert r.metrics["collisions"] == 1
    assert r.metrics["min_clearance_m"] == pytest.approx(0.25 - 0.1 - 0.2)
    assert r.log["clearance"][-1] > 0


def test_lost_target_is_timed_and_safe_mode_holds():
    det = FakeDetector(miss_every=0)
    world = FakeWorld(speed=3.0)
    # Blind the detector from t = 4 s: the estimate goes stale after stale_after_s and the drone holds level.
    orig = det.detect
    det.detect = lambda frame, crop: [] if frame.t > 4.0 else orig(frame, crop)
    r = run_mission(world, seed=0, duration_s=8.0, pipeline_factory=fake_pipeline, detector=det,
                    relative_disparity=FakeMono())
    modes = r.log["mode"]
    t = r.log["t"]
    assert set(modes[t > 5.2]) == {"hold"}
    assert r.metrics["lost_target_s"] == pytest.approx(8.0 - 4.0 - 1.0, abs=0.15)
    assert r.metrics["detection_rate"] < 0.6
    # Hold: level attitude, no free fall.
    q = r.log["q_WB"][t > 6.5]
    assert np.all(np.abs(q[:, 1:3]) < 0.05)
    assert r.log["v_W"][t > 6.5, 2].min() > -1.0


def test_outputs_written(tmp_path, run8):
    run8.write(tmp_path)
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert list(m) == list(METRIC_FIELDS)
    assert "| fake |" in (tmp_path / "table.md").read_text()
    for name in ("paths.png", "distance.png", "speed.png", "pitch.png", "tracking.png"):
        assert (tmp_path / name).stat().st_size > 1000


def test_markdown_table_rows():
    m = {k: 1.0 for k in METRIC_FIELDS}
    m.update(collisions=0, identity_switches=0)
    table = markdown_table([("a", m), ("b", m)])
    lines = table.strip().splitlines()
    assert len(lines) == 4 and lines[2].startswith("| a |") and lines[0].count("|") == lines[2].count("|")


def test_duration_must_be_positive():
    with pytest.raises(ValueError, match="duration"):
        _run(duration=0.0)


def test_cli_parses_and_rejects_bad_arguments(capsys):
    from nova.cli import build_parser, main

    args = build_parser().parse_args(["sim", "--scenario", "urban-maze", "--fast", "--seed", "3", "--camera-hz", "60"])
    assert args.scenario == "urban-maze" and args.fast and args.seed == 3 and args.camera_hz == 60.0
    assert main(["sim", "--scenario", "urban-maze", "--duration", "-1"]) == 2
    assert "--duration must be > 0" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        build_parser().parse_args(["sim", "--scenario", "urban-maze", "--all"])


def test_a_fall_onto_the_ground_is_a_ground_strike_and_a_collision(run8):
    """The plant stops on the ground at any speed; the runner counts a fast touch-down after take-off as a crash
    (the take-off from the ground itself is none: run8 has 0)."""
    from nova.pipeline import Command

    def cut_motors(config, detector, mono, settings):
        pl = fake_pipeline(config, detector, mono, settings)
        control = pl.control
        pl.control = lambda t: control(t) if t < 4.0 else Command(t, 0.0, 0.0, np.zeros(3), armed=True, mode="track")
        return pl

    r = run_mission(FakeWorld(speed=3.0), seed=0, duration_s=6.0, pipeline_factory=cut_motors,
                    detector=FakeDetector(), relative_disparity=FakeMono())
    assert r.log["p_W"][-1, 2] == 0.0
    assert r.metrics["ground_strikes"] == 1 and r.metrics["collisions"] == 1
    assert run8.metrics["ground_strikes"] == 0


def test_campaign_table_summarises_seeds_and_lists_goal_misses(tmp_path, capsys):
    from nova.sim.campaign import main

    base = {k: 1.0 for k in METRIC_FIELDS}
    base.update(collisions=0, identity_switches=0, detection_rate=0.99, d_safe_m=6.0, distance_m_min=5.9,
                min_clearance_m=1.0, lost_target_s=0.0, effort_mps2_max=5.0, realtime_factor=4.0)
    runs = {"s0": {}, "s1": {"distance_m_min": 5.4998, "detection_rate": 0.97}, "s2": {"collisions": 1}}
    for seed, over in runs.items():
        d = tmp_path / seed / "urban-maze"
        d.mkdir(parents=True)
        (d / "metrics.json").write_text(json.dumps({**base, **over}))
    assert main([str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "| urban-maze | 6 | 97.0 / 99.0 | 1 | 1.00 | 5.50 |" in out
    assert "1 of 3 runs meet every goal" in out
    assert "urban-maze s1: distance min 5.4998 m" in out and "urban-maze s2: 1 collision(s)" in out
    with pytest.raises(SystemExit):
        main([str(tmp_path / "nowhere")])
    # Into a README's marked block: the text around it stays, a second run replaces the block, not appends.
    readme = tmp_path / "README.md"
    readme.write_text("intro\n<!-- campaign whole -->\nold table\n<!-- /campaign whole -->\noutro\n")
    for _ in range(2):
        assert main([str(tmp_path), "--readme", str(readme), "--section", "whole"]) == 0
    text = readme.read_text()
    assert text.startswith("intro\n<!-- campaign whole -->\nGenerated by `python -m nova.sim.campaign")
    assert text.endswith("<!-- /campaign whole -->\noutro\n") and "old table" not in text
    assert text.count("1 of 3 runs meet every goal") == 1 and "seed directories s0, s1, s2" in text
    assert main([str(tmp_path), "--paper"]) == 0  # the seed paper's urban-maze flight under the mission's row
    assert "| ↳ paper, Table I (one real flight) | 6 | 98.6 | — | — | 6.20 |" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        main([str(tmp_path), "--readme", str(readme), "--section", "missing"])
    with pytest.raises(SystemExit):
        main([str(tmp_path), "--readme", str(readme)])


def test_profile_has_the_world_velocity_diagnostic(tmp_path, run8):
    rmse = run8.diagnostics["v_W_rmse_mps"]
    assert len(rmse) == 3 and all(np.isfinite(rmse)) and min(rmse) >= 0
    # the horizontal error's peak and how often it passed twice the filter's own horizontal std
    assert run8.diagnostics["v_W_horizontal_error_max_mps"] >= math.hypot(rmse[0], rmse[1]) - 1e-3
    assert 0.0 <= run8.diagnostics["v_W_beyond_2std_frac"] <= 1.0
    run8.write(tmp_path, plots=False)
    assert json.loads((tmp_path / "profile.json").read_text())["diagnostics"]["v_W_rmse_mps"] == rmse


def test_blind_flight_counts_fast_flight_outside_the_horizontal_view():
    from nova.pipeline.camera import CameraGeometry
    from nova.sim.runner import _blind_flight_s

    camera = CameraGeometry(NovaConfig())
    t = np.arange(0.0, 4.0, 0.02)
    v = np.zeros((len(t), 3))
    v[t < 1.0] = [0.0, 3.0, 0.0]                      # 90° left of the nose: blind
    v[(t >= 1.0) & (t < 2.0)] = [3.0, 1.0, 0.0]       # 18° off: in view
    v[(t >= 2.0) & (t < 3.0)] = [0.0, -1.5, 0.0]      # beside, but slow: not counted
    v[t >= 3.0] = [-3.0, 0.0, 0.0]                    # backwards: blind
    yaw = 0.0
    q = np.tile([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)], (len(t), 1))
    log = {"t": t, "v_W": v, "q_WB": q}
    assert _blind_flight_s(log, t >= 0.0, camera) == pytest.approx(2.0, abs=0.03)
    assert _blind_flight_s(log, t >= 2.5, camera) == pytest.approx(1.0, abs=0.03)
    # Turned 90° left, the first second looks where it goes and the in-view second is now beside.
    yaw = math.pi / 2
    log["q_WB"] = np.tile([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)], (len(t), 1))
    assert _blind_flight_s(log, t >= 0.0, camera) == pytest.approx(2.0, abs=0.03)
    assert _blind_flight_s(log, t < 1.0, camera) == 0.0


def test_the_simulators_ukf_noise_entries_reach_the_stack_and_bad_ones_are_named():
    """SimConfig.ukf_noise (nova sim / nova campaign run --sim-ukf KEY=VALUE) changes entries of SIM_UKF_NOISE in the
    configuration the stack is built with; an unknown key, a wrong value or a use without the tuned noise is a
    ValueError naming it."""
    from nova.sim.config import SIM_UKF_NOISE, parse_sim_ukf_noise

    seen = []

    def recording(config, *args, **kw):
        seen.append(config.estimation.ukf)
        return fake_pipeline(config, *args, **kw)

    for sim, coeff in ((SimConfig(), SIM_UKF_NOISE["vision_depth_noise_coeff"]),
                       (SimConfig(ukf_noise=parse_sim_ukf_noise(["vision_depth_noise_coeff=0.002"])), 0.002)):
        run_mission(FakeWorld(speed=3.0), seed=0, duration_s=0.5, sim=sim, pipeline_factory=recording,
                    detector=FakeDetector(), relative_disparity=FakeMono())
        assert seen[-1].vision_depth_noise_coeff == pytest.approx(coeff)
        assert seen[-1].vision_noise_floor == SIM_UKF_NOISE["vision_noise_floor"]  # the other entries kept
    assert parse_sim_ukf_noise(["accel_noise=[1, 1, 0.5]"]) == {"accel_noise": [1, 1, 0.5]}
    for bad, match in ((["nope=1"], "KEY one of"), (["vision_noise_floor"], "KEY=VALUE")):
        with pytest.raises(ValueError, match=match):
            parse_sim_ukf_noise(bad)
    with pytest.raises(ValueError, match="vision_depth_noise_coeff"):
        SimConfig(ukf_noise={"vision_depth_noise_coeff": -1.0})
    with pytest.raises(ValueError, match="not entries of SIM_UKF_NOISE"):
        SimConfig(ukf_noise={"gyro_noise": [1.0, 1.0, 1.0]})
    with pytest.raises(ValueError, match="needs tuned_ukf_noise"):
        SimConfig(ukf_noise={"vision_noise_floor": 0.1}, tuned_ukf_noise=False)
