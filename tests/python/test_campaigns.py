"""`nova campaign run` (issue 21): seeds, Wilson intervals, the fault list and what each fault does to the pipeline's
inputs (fakes), a fault on the plant (hover command), and short real campaigns on the local and Ray backends."""

from __future__ import annotations

import importlib.util
import json
import math
from types import SimpleNamespace

import numpy as np
import pytest

from nova.campaigns.faults import (FAULTS, FaultyPipeline, activate, apply_plant_faults, parse_faults,
                                   plant_disturbance)
from nova.campaigns.runs import RunSpec, parse_seeds, pending_runs, run_campaign
from nova.sensors import CameraFrame, ImuSample
from nova.sim.campaign import goal_rates_table, wilson_interval
from nova.sim.config import PlantConfig, SimConfig

TIMING = ("wall_seconds", "realtime_factor")
needs_core = pytest.mark.skipif(importlib.util.find_spec("nova._core") is None, reason="nova._core is not built")


# ------------------------------------------------------------------------------------ seeds and rates

def test_seeds_are_ranges_singles_or_lists():
    assert parse_seeds("0-3") == [0, 1, 2, 3] and parse_seeds("5") == [5] and parse_seeds("1,4-5") == [1, 4, 5]
    for bad in ("3-1", "a-b", "-2", "1,1", ""):
        with pytest.raises(ValueError, match="seed"):
            parse_seeds(bad)


def test_wilson_interval_matches_the_closed_form_values():
    assert wilson_interval(0, 10) == pytest.approx((0.0, 0.27753), abs=1e-5)  # the "rule of three"'s neighbour
    assert wilson_interval(5, 10) == pytest.approx((0.23659, 0.76341), abs=1e-5)
    lo, hi = wilson_interval(10, 10)
    assert lo == pytest.approx(0.72247, abs=1e-5) and hi == pytest.approx(1.0)
    lo, hi = wilson_interval(2, 200)  # 1 %: the interval is not symmetric about the rate
    assert lo < 0.01 < hi and 0.01 - lo < hi - 0.01
    for bad in ((1, 0), (-1, 5), (6, 5), (1.0, 5)):
        with pytest.raises(ValueError, match="failures"):
            wilson_interval(*bad)


def test_goal_rates_count_the_runs_that_miss_each_goal():
    ok = {"collisions": 0, "distance_m_min": 6.0, "d_safe_m": 6.0, "detection_rate": 0.99, "identity_switches": 0}
    runs = {"urban-maze": {"s0": ok, "s1": {**ok, "collisions": 2}, "s2": {**ok, "detection_rate": float("nan")}}}
    table = goal_rates_table(runs)
    assert "| urban-maze | collision-free | 1 / 3 | 33.3 | 6.1–79.2 |" in table
    assert "| urban-maze | detection ≥ 95 % | 1 / 3 | 33.3 |" in table  # NaN is a miss
    assert "| urban-maze | no identity switch | 0 / 3 | 0.0 | 0.0–56.1 |" in table


def test_the_campaign_table_adds_the_rates_on_request(tmp_path, capsys):
    from nova.sim.campaign import main
    from nova.sim.metrics import METRIC_FIELDS

    m = {**{k: 1.0 for k in METRIC_FIELDS}, "collisions": 1, "identity_switches": 0, "detection_rate": 0.99,
         "d_safe_m": 6.0, "distance_m_min": 6.0}
    (tmp_path / "s0" / "forest-trail").mkdir(parents=True)
    (tmp_path / "s0" / "forest-trail" / "metrics.json").write_text(json.dumps(m))
    assert main([str(tmp_path)]) == 0 and "Wilson" not in capsys.readouterr().out
    assert main([str(tmp_path), "--rates"]) == 0
    assert "| forest-trail | collision-free | 1 / 1 | 100.0 | 20.7–100.0 |" in capsys.readouterr().out


def test_the_campaign_table_adds_the_world_velocity_honesty_on_request(tmp_path, capsys):
    from nova.sim.campaign import main
    from nova.sim.metrics import METRIC_FIELDS

    m = {**{k: 1.0 for k in METRIC_FIELDS}, "collisions": 0, "identity_switches": 0, "detection_rate": 0.99,
         "d_safe_m": 6.0, "distance_m_min": 6.0}
    for seed, (rmse, emax, beyond) in {"s0": ([0.3, 0.4, 0.1], 1.0, 0.0), "s1": ([3.0, 4.0, 0.1], 9.0, 0.5),
                                       "s2": ([0.6, 0.8, 0.1], 2.0, 0.1)}.items():
        run = tmp_path / seed / "elevated-tracking"
        run.mkdir(parents=True)
        (run / "metrics.json").write_text(json.dumps(m))
        (run / "profile.json").write_text(json.dumps({"diagnostics": {
            "v_W_rmse_mps": rmse, "v_W_horizontal_error_max_mps": emax, "v_W_beyond_2std_frac": beyond}}))
    assert main([str(tmp_path), "--velocity"]) == 0
    assert "| elevated-tracking | 3 | 1.00 / 5.00 | 2.00 / 9.00 | 20.0 / 50.0 |" in capsys.readouterr().out
    for run in tmp_path.glob("*/*/profile.json"):
        run.write_text(json.dumps({"diagnostics": {}}))  # runs made before the diagnostics
    with pytest.raises(SystemExit):
        main([str(tmp_path), "--velocity"])


# ------------------------------------------------------------------------------------ the fault list

def test_every_fault_parses_with_its_documented_defaults():
    faults = parse_faults(",".join(FAULTS))
    assert [f.NAME for f in faults] == list(FAULTS)
    assert all(type(f).__doc__ for f in faults)
    assert parse_faults("") == [] and parse_faults(None) == []
    with pytest.raises(TypeError, match="a fault list is a string, got int"):
        parse_faults(3)
    f, = parse_faults("imu-bias:gyro_bias_rps=0/0/0.1:onset_frac=0.1/0.2")
    assert f.gyro_bias_rps == [0.0, 0.0, 0.1] and f.onset_frac == [0.1, 0.2]


@pytest.mark.parametrize("spec, message", [
    ("no-such-fault", "unknown fault 'no-such-fault'.*known faults: frame-drop"),
    ("detector-blackout:duraton_s=2", "duraton_s: unknown key"),
    ("detector-blackout:duration_s=-1", "duration_s: Input should be greater than 0"),
    ("stereo-holes:fraction=1.5", "fraction"),
    ("frame-drop:p=often", "'often' is not a number"),
    ("frame-drop:p", "expected key=value"),
    ("imu-bias:gyro_bias_rps=1/2", "gyro_bias_rps"),
    ("yaw-jump:onset_frac=0.8/0.2", "onset_frac must be"),
    ("mass,mass:scale=1.1", "named twice"),
])
def test_a_wrong_fault_list_is_rejected_with_what_was_wrong(spec, message):
    with pytest.raises(ValueError, match=message):
        parse_faults(spec)


def test_every_fault_is_in_the_documentation(repo_root):
    text = (repo_root / "docs" / "simulation.md").read_text()
    section = text[text.index("### Faults (`--faults"):text.index("### First measurements")]
    assert all(f"| `{name}` |" in section for name in FAULTS)


def test_onsets_are_drawn_per_seed_inside_their_range():
    faults = parse_faults("frame-drop:onset_frac=0.2/0.6,yaw-jump,thrust-scale")
    a, b = activate(faults, 3, 10.0), activate(faults, 3, 10.0)
    assert [x.onset_s for x in a] == [x.onset_s for x in b] and len(a) == 2  # the plant fault has no onset
    onsets = [activate(faults, s, 10.0)[0].onset_s for s in range(50)]
    assert min(onsets) >= 2.0 and max(onsets) <= 6.0 and len(set(onsets)) == 50
    assert a[0].end_s == pytest.approx(a[0].onset_s + 1.0) and math.isinf(a[1].end_s)


# ------------------------------------------------------------------------------------ what each fault does

class _Detector:
    def detect(self, frame, crop):
        return ["target"]


class _Inner:
    """A pipeline that records what reaches it."""

    def __init__(self):
        self.acquired, self.frames, self.imu, self.attitude, self.detections = False, [], [], [], []
        self.detector = _Detector()
        self.camera = SimpleNamespace(full_frame=lambda: (0, 0, 640, 480))

    def on_frame(self, frame):
        self.frames.append(frame)
        self.detections.append(self.detector.detect(frame, (0, 0, 640, 480)))
        return "processed"

    def on_imu(self, sample):
        self.imu.append(sample)

    def on_attitude(self, t, q):
        self.attitude.append((t, np.asarray(q)))


def _faulty(spec, duration=10.0, seed=0):
    inner = _Inner()
    return FaultyPipeline(inner, activate(parse_faults(spec), seed, duration)), inner


def _frames(pipe, t_end=10.0, hz=30.0):
    reports = []
    for k in range(int(t_end * hz)):
        frame = CameraFrame(t=k / hz, rgb=None, depth_m=np.full((48, 64), 5.0, np.float32))
        reports.append(pipe.on_frame(frame))
    return reports


def test_detector_blackout_blinds_the_detector_for_its_duration_only():
    pipe, inner = _faulty("detector-blackout:onset_frac=0.5/0.5:duration_s=2")
    _frames(pipe)
    blind = [f.t for f, d in zip(inner.frames, inner.detections) if not d]
    assert len(inner.frames) == 300 and min(blind) >= 5.0 and max(blind) < 7.0 and len(blind) == 60


@needs_core  # a dropped frame's report is a nova.pipeline.FrameReport
def test_frame_drop_burst_loses_the_frames_of_its_window():
    pipe, inner = _faulty("frame-drop:onset_frac=0.2/0.2:duration_s=1")
    reports = _frames(pipe)
    seen = [f.t for f in inner.frames]
    assert len(seen) == 270 and not any(2.0 <= t < 3.0 for t in seen) and pipe.dropped_frames == 30
    assert {r.reason for r in reports if r != "processed"} == {"dropped (fault frame-drop)"}
    pipe, inner = _faulty("frame-drop:onset_frac=0.2/0.2:duration_s=5:p=0.3")  # a seeded fraction of them
    _frames(pipe)
    assert 0.2 < pipe.dropped_frames / 150 < 0.4


@needs_core  # a dropped frame's report is a nova.pipeline.FrameReport
def test_latency_spike_delivers_frames_late_then_current_ones_again():
    pipe, inner = _faulty("latency-spike:onset_frac=0.5/0.5:extra_s=0.2:duration_s=1")
    delivered = []  # (time of the call, capture time of the frame the pipeline got)
    for k in range(300):
        n = len(inner.frames)
        pipe.on_frame(CameraFrame(t=k / 30, rgb=None, depth_m=np.ones((4, 4), np.float32)))
        if len(inner.frames) > n:
            delivered.append((k / 30, inner.frames[-1].t))
    late = [(tc, tf) for tc, tf in delivered if tc != tf]
    assert all(5.2 - 1e-9 <= tc < 6.0 and tc - tf == pytest.approx(0.2) for tc, tf in late) and len(late) == 24
    captures = [tf for _, tf in delivered]
    assert captures == sorted(captures) and len(delivered) == 294  # 6 frames held at the start, none processed twice
    assert not any(5.8 - 1e-9 < tf < 6.0 for tf in captures)  # held when it ended: dropped, then current frames


def test_depth_loss_and_stereo_holes_empty_the_depth_image():
    pipe, inner = _faulty("depth-loss:onset_frac=0.5/0.5:duration_s=1")
    _frames(pipe)
    valid = [float((f.depth_m > 0).mean()) for f in inner.frames]
    assert valid[149] == 1.0 and valid[150:180] == [0.0] * 30 and valid[180] == 1.0
    pipe, inner = _faulty("stereo-holes:onset_frac=0.5/0.5:duration_s=1:fraction=0.3")
    _frames(pipe)
    lost = np.array([1 - float((f.depth_m > 0).mean()) for f in inner.frames[150:180]])
    assert abs(lost.mean() - 0.3) < 0.02 and lost.std() > 0  # a fresh draw per frame (64×48 px × 30 frames)


def test_imu_bias_gyro_saturation_and_yaw_jump_alter_the_inputs():
    pipe, inner = _faulty("imu-bias:onset_frac=0.5/0.5:gyro_bias_rps=0/0/0.05:accel_bias_mps2=0.2/0/0,"
                          "gyro-saturation:onset_frac=0.7/0.7:limit_rps=0.5:duration_s=1,yaw-jump:onset_frac=0.5/0.5")
    for t, w in ((1.0, 1.0), (6.0, 0.0), (7.5, 2.0)):
        pipe.on_imu(ImuSample(t=t, accel_B=np.array([0.0, 0.0, 9.81]), gyro_B=np.array([w, 0.0, 0.0])))
    g = [s.gyro_B for s in inner.imu]
    assert np.allclose(g[0], [1, 0, 0]) and np.allclose(g[1], [0, 0, 0.05]) and np.allclose(g[2], [0.5, 0, 0.05])
    assert np.allclose(inner.imu[1].accel_B, [0.2, 0.0, 9.81])
    for t in (1.0, 6.0):
        pipe.on_attitude(t, [1.0, 0.0, 0.0, 0.0])
    (_, q0), (_, q1) = inner.attitude
    assert np.allclose(q0, [1, 0, 0, 0]) and 2 * math.degrees(math.atan2(q1[3], q1[0])) == pytest.approx(10.0)


def test_the_proxy_is_the_pipeline_for_everything_else():
    pipe, inner = _faulty("frame-drop")
    pipe.controller = "tap"  # the post-mortem's recorder taps the controller this way
    assert inner.controller == "tap" and pipe.acquired is False and pipe.frames is inner.frames


@needs_core
def test_thrust_and_mass_faults_change_the_hover_command():
    from test_sim_plant_profiles import _calm, _settled

    sim = SimConfig(plant=_calm("nominal"))
    faulty = apply_plant_faults(sim, parse_faults("thrust-scale:scale=0.8,mass:scale=1.2"))
    assert faulty.plant.thrust_scale == 0.8 and faulty.plant.mass_error == pytest.approx(1.05 * 1.2 - 1)
    assert _settled(faulty.plant) == pytest.approx(1.2 / 0.8 * _settled(sim.plant), rel=2e-3)
    storm = apply_plant_faults(sim, parse_faults("gust-storm"))
    assert storm.plant.gust_std_mps == 3.0 and storm.plant.thrust_scale == 1.0
    other = apply_plant_faults(SimConfig(plant=PlantConfig.profile("quadx-1kg")), parse_faults("thrust-scale"))
    assert other.plant.vehicle.mass_kg == 1.0 and other.plant.thrust_scale == 0.8  # the airframe is kept


def test_a_degraded_motor_is_drawn_per_seed_and_applied_once_at_its_onset():
    faults = parse_faults("motor-degraded:onset_frac=0.5/0.5")
    motors = set()
    for seed in range(12):
        active = activate(faults, seed, 10.0)
        disturb = plant_disturbance(active)
        plant = SimpleNamespace(motor_scales=(1.0, 1.0, 1.0, 1.0), calls=[])
        plant.set_motor_scales = lambda s, p=plant: (p.calls.append(tuple(s)), setattr(p, "motor_scales", tuple(s)))
        for t in np.arange(0.0, 10.0, 0.02):
            disturb(float(t), plant)
        k = active[0].detail["motor"]
        motors.add(k)
        expected = tuple(0.8 if i == k else 1.0 for i in range(4))
        assert plant.calls == [expected]  # once, at the onset (5 s)
        assert active[0].onset_s == 5.0 and math.isinf(active[0].end_s)
        assert activate(faults, seed, 10.0)[0].rng.integers(4) == activate(faults, seed, 10.0)[0].rng.integers(4)
    assert len(motors) >= 3  # the motor is drawn, not fixed
    chosen, = activate(parse_faults("motor-degraded:motor=2:scale=0.5"), 0, 10.0)
    plant_disturbance([chosen])
    assert chosen.detail == {"motor": 2}
    assert plant_disturbance(activate(parse_faults("frame-drop"), 0, 10.0)) is None


@needs_core
def test_a_degraded_motor_is_taken_up_by_the_rate_loop_and_the_other_motors():
    """Hovering (height hold, attitude hold), motor 0 falls to 80 % at 1 s: the tilt it causes (4° here) is taken
    back by the rate loop's integrators (a time constant of ≈ 5 s with this test's attitude hold; the yaw torque the
    weak motor's drag leaves is taken up with it), and motor 0 then runs faster to give its share of the torque."""
    from nova.config import NovaConfig
    from nova.sim.config import InnerLoopConfig
    from nova.sim.vehicle import flight_vehicle, mixer_matrix
    from test_sim_plant_profiles import _attitude_hold_rates, _calm

    model = NovaConfig().control.vehicle
    plant, inner = flight_vehicle(model, _calm("nominal"), InnerLoopConfig(), [0.0, 0.0, 2.0], 0.0,
                                  np.random.default_rng(0), ground_z=-50.0)
    with pytest.raises(ValueError, match="4 numbers"):
        plant.set_motor_scales([1.0, 1.0])
    with pytest.raises(ValueError, match="finite and in"):
        plant.set_motor_scales([1.0, float("nan"), 1.0, 1.0])
    tilt, integral = [], 0.0
    for k in range(12 * 200):
        if k == 200:
            plant.set_motor_scales([0.8, 1.0, 1.0, 1.0])
        st = plant.state
        e = 2.0 - st.p_W[2]
        integral += e / 200
        thrust = model.mass_kg * (9.81 + 48.0 * e - 12.0 * st.v_W[2] + 64.0 * integral)
        plant.advance(5, 1e-3, inner, thrust, _attitude_hold_rates(st.q_WB))
        q = plant.state.q_WB
        tilt.append(math.degrees(2 * math.asin(min(1.0, math.hypot(q[1], q[2])))))
    st = plant.state
    assert np.allclose(plant._A[:, 0], 0.8 * mixer_matrix(model)[:, 0]) and plant.motor_scales[0] == 0.8
    assert max(tilt[200:]) > 10 * max(tilt[:200]) + 0.1  # the fault is felt
    assert max(tilt[-200:]) < min(1.0, 0.2 * max(tilt)) and abs(st.p_W[2] - 2.0) < 0.05  # taken up: level, at 2 m
    u = st.u
    assert u[0] ** 2 == pytest.approx(u[1] ** 2 / 0.8, rel=0.05)  # motor 0 gives its share: u0² · 0.8 ≈ u1²


# ------------------------------------------------------------------------------------ real campaigns

DURATION = 1.5


def _specs(out, seeds=(0, 1), faults=""):
    return [RunSpec(scenario="urban-maze", seed=s, out=str(out), fast=True, duration_s=DURATION, faults=faults)
            for s in seeds]


def _metrics(out, seed):
    m = json.loads((out / f"s{seed}" / "urban-maze" / "metrics.json").read_text())
    return {k: v for k, v in m.items() if k not in TIMING}


@pytest.fixture(scope="module")
def local_campaign(tmp_path_factory):
    if importlib.util.find_spec("nova._core") is None:
        pytest.skip("nova._core is not built")
    out = tmp_path_factory.mktemp("campaign")
    done = run_campaign(_specs(out), backend="local", workers=2)
    return out, done


def test_local_backend_writes_the_run_folders_and_the_table(local_campaign, capsys):
    from nova.campaigns.cli import write_outputs

    out, done = local_campaign
    assert sorted(r["seed"] for r in done["results"]) == [0, 1] and not done["skipped"]
    assert not any("error" in r for r in done["results"])
    for s in (0, 1):
        d = out / f"s{s}" / "urban-maze"
        assert {"metrics.json", "table.md", "profile.json", "campaign_run.json"} <= {p.name for p in d.iterdir()}
        run = json.loads((d / "campaign_run.json").read_text())
        assert run["command"] == (f"nova sim --scenario urban-maze --seed {s} --fast --duration 1.5 --no-plots "
                                  f"--out {out}-rerun/s{s}")
        assert _metrics(out, s)["sim_seconds"] == pytest.approx(DURATION)
    assert not (out / ".partial").exists()
    text = write_outputs(out, "nova campaign run …")
    assert "| urban-maze | 6 |" in text and "| urban-maze | collision-free |" in text and " / 2 |" in text
    assert (out / "runs.csv").read_text().count("\n") == 3
    if importlib.util.find_spec("matplotlib") is not None:
        png = (out / "distributions.png").read_bytes()
        assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 5000  # an image, not an empty canvas


def test_a_campaign_run_is_the_run_nova_sim_flies(local_campaign, tmp_path, capsys):
    from nova.cli import main

    out, _ = local_campaign
    assert main(["sim", "--scenario", "urban-maze", "--seed", "1", "--fast", "--duration", str(DURATION),
                 "--no-plots", "--no-progress", "--out", str(tmp_path)]) == 0
    alone = json.loads((tmp_path / "metrics.json").read_text())
    assert {k: v for k, v in alone.items() if k not in TIMING} == _metrics(out, 1)


def test_resume_skips_finished_runs_and_reruns_missing_ones(local_campaign):
    import shutil

    out, _ = local_campaign
    specs = _specs(out)
    assert pending_runs(specs) == []
    done = run_campaign(specs, backend="local", workers=2)
    assert done["results"] == [] and len(done["skipped"]) == 2
    before = _metrics(out, 0)
    shutil.rmtree(out / "s0" / "urban-maze")
    (out / "s0" / "urban-maze").mkdir()  # an unfinished folder (no metrics.json) is not a finished run
    done = run_campaign(specs, backend="local", workers=1)
    assert [r["seed"] for r in done["results"]] == [0] and _metrics(out, 0) == before


def test_a_detector_blackout_changes_the_flown_run(tmp_path, local_campaign):
    out, _ = local_campaign
    spec = _specs(tmp_path, seeds=(0,), faults="detector-blackout:onset_frac=0/0:duration_s=600")
    done = run_campaign(spec, backend="local", workers=1)
    assert not any("error" in r for r in done["results"])
    blind = json.loads((tmp_path / "s0" / "urban-maze" / "profile.json").read_text())["counters"]
    seen = json.loads((out / "s0" / "urban-maze" / "profile.json").read_text())["counters"]
    assert seen["accepted"] > 0 and blind["accepted"] == 0 and blind["frames"] == seen["frames"]
    fault, = json.loads((tmp_path / "s0" / "urban-maze" / "campaign_run.json").read_text())["faults"]
    assert fault["name"] == "detector-blackout" and fault["onset_s"] == 0.0
    assert json.loads((tmp_path / "s0" / "urban-maze" / "campaign_run.json").read_text())["command"].startswith(
        "nova campaign run --scenario urban-maze --seeds 0 --fast --duration 1.5 --faults detector-blackout")


def test_ray_backend_gives_the_local_backends_metrics(tmp_path, local_campaign):
    ray = pytest.importorskip("ray")
    out, _ = local_campaign
    done = run_campaign(_specs(tmp_path), backend="ray", workers=2)
    assert not ray.is_initialized()  # the Ray it started is shut down
    assert sorted(r["seed"] for r in done["results"]) == [0, 1]
    for s in (0, 1):
        assert _metrics(tmp_path, s) == _metrics(out, s)


def test_the_ray_backend_without_ray_says_how_to_get_it(tmp_path, monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "ray", None)  # import ray → ImportError
    with pytest.raises(ValueError, match=r"nova-autonomy\[campaign\]"):
        run_campaign(_specs(tmp_path, seeds=(0,)), backend="ray", workers=1)
    with pytest.raises(ValueError, match="backend"):
        run_campaign(_specs(tmp_path), backend="slurm")
    with pytest.raises(ValueError, match="unknown fault"):
        run_campaign(_specs(tmp_path, faults="nope"), backend="local")


def test_a_worker_killed_mid_campaign_still_gives_every_run(tmp_path, local_campaign):
    """The Ray task of a killed worker is retried (max_retries): the campaign ends with every run, same metrics."""
    pytest.importorskip("ray")
    import os
    import signal
    import subprocess
    import threading
    import time

    out, _ = local_campaign
    done = {}
    thread = threading.Thread(target=lambda: done.update(run_campaign(_specs(tmp_path), backend="ray", workers=2)))
    thread.start()
    killed = None
    deadline = time.monotonic() + 120
    while killed is None and thread.is_alive() and time.monotonic() < deadline:
        pids = subprocess.run(["pgrep", "-f", "ray::run_one"], capture_output=True, text=True).stdout.split()
        if pids:
            killed = int(pids[0])
            os.kill(killed, signal.SIGKILL)
        time.sleep(0.2)
    thread.join(timeout=300)
    assert killed is not None, "no Ray worker ran a task while the campaign was running"
    assert sorted(r["seed"] for r in done["results"]) == [0, 1] and not any("error" in r for r in done["results"])
    for s in (0, 1):
        assert _metrics(tmp_path, s) == _metrics(out, s)


def test_the_command_line_rejects_bad_seeds_faults_and_a_directory_of_another_campaign(tmp_path, capsys):
    from nova.cli import main

    base = ["campaign", "run", "--scenario", "urban-maze", "--fast", "--duration", "1", "--backend", "local"]
    assert main(base + ["--seeds", "3-1", "--out", str(tmp_path)]) == 2
    assert main(base + ["--seeds", "0", "--faults", "thrust-scale:scale=9", "--out", str(tmp_path)]) == 2
    assert "fault 'thrust-scale': scale" in capsys.readouterr().err
    (tmp_path / "campaign.json").write_text(json.dumps({"fast": True, "duration_s": 1.0, "config": None,
                                                        "plant": None, "faults": ""}))
    assert main(base + ["--seeds", "0", "--faults", "mass", "--out", str(tmp_path)]) == 2  # nothing flown
    assert "faults: '' there, 'mass' now" in capsys.readouterr().err
    assert not (tmp_path / "s0").exists()


def test_a_campaign_flies_a_sensing_profile_and_keeps_it_apart(tmp_path, capsys):
    from nova.campaigns.runs import RunSpec
    from nova.cli import main

    spec = RunSpec(scenario="urban-maze", seed=4, out="camp", sensing="realistic")
    assert "--sensing realistic" in spec.command() and "--sensing" not in RunSpec("urban-maze", 4, "c").command()
    base = ["campaign", "run", "--scenario", "urban-maze", "--fast", "--duration", "1", "--backend", "local",
            "--seeds", "0", "--out", str(tmp_path)]
    assert main(base + ["--sensing", "bogus"]) == 2
    assert "neither a sensing profile" in capsys.readouterr().err
    (tmp_path / "campaign.json").write_text(json.dumps({"fast": True, "duration_s": 1.0, "config": None,
                                                        "plant": None, "faults": ""}))
    assert main(base + ["--sensing", "realistic"]) == 2  # an ideal campaign's directory: nothing flown
    assert "sensing: None there, 'realistic' now" in capsys.readouterr().err
    assert not (tmp_path / "s0").exists()


def test_a_campaign_flies_changed_sim_ukf_noise_and_keeps_it_apart(tmp_path, capsys):
    """--sim-ukf KEY=VALUE: in each run's rerun command, checked before anything flies, and a campaign directory
    flown without it is not resumed with it."""
    from nova.campaigns.runs import RunSpec
    from nova.cli import main

    spec = RunSpec(scenario="urban-maze", seed=4, out="camp", sim_ukf=("vision_depth_noise_coeff=0.002",))
    assert spec.command().startswith("nova sim ") and "--sim-ukf vision_depth_noise_coeff=0.002" in spec.command()
    assert "--sim-ukf" not in RunSpec("urban-maze", 4, "c").command()
    base = ["campaign", "run", "--scenario", "urban-maze", "--fast", "--duration", "1", "--backend", "local",
            "--seeds", "0", "--out", str(tmp_path)]
    assert main(base + ["--sim-ukf", "bogus=1"]) == 2
    assert "expected KEY=VALUE with KEY one of" in capsys.readouterr().err
    assert main(base + ["--sim-ukf", "vision_noise_floor=-1"]) == 2
    assert "vision_noise_floor" in capsys.readouterr().err
    (tmp_path / "campaign.json").write_text(json.dumps({"fast": True, "duration_s": 1.0, "config": None,
                                                        "plant": None, "faults": ""}))
    assert main(base + ["--sim-ukf", "vision_depth_noise_coeff=0.002"]) == 2  # nothing flown
    assert "sim_ukf" in capsys.readouterr().err
    assert not (tmp_path / "s0").exists()
    sim = ["sim", "--scenario", "urban-maze", "--fast", "--duration", "1", "--no-plots", "--out", str(tmp_path / "x")]
    assert main(sim + ["--sim-ukf", "bogus=1"]) == 2  # nova sim's flag, the same check
    assert "expected KEY=VALUE with KEY one of" in capsys.readouterr().err
    assert main(sim + ["--sim-ukf", "vision_noise_floor=0.2", "--seed-ukf-noise"]) == 2
    assert "needs tuned_ukf_noise" in capsys.readouterr().err
