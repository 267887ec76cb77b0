"""The simulator's sensing profiles (issue 15): configuration, and the statistics each model generates against the
configuration it was given (fixed seeds, bounds several standard errors wide)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydantic import ValidationError

from nova.config.base import ConfigError
from nova.sim.config import SimConfig
from nova.sim.fc_attitude import FlightControllerAttitude, yaw_error_rad
from nova.sim.processes import BurstChain, EpisodeChain, GaussMarkov
from nova.sim.sensing import DetectorFailureConfig, FcAttitudeConfig, SensingConfig, TimingConfig
from nova.sim.timing import SensorTiming


def _runs(flags):
    """Lengths of the runs of True in a boolean sequence."""
    out, n = [], 0
    for f in flags:
        if f:
            n += 1
        elif n:
            out.append(n)
            n = 0
    if n:
        out.append(n)
    return np.array(out)


# -- configuration ---------------------------------------------------------------------------------------------------


def test_the_default_profile_is_ideal_and_realistic_turns_every_model_on():
    assert SimConfig().sensing.is_ideal and SimConfig().sensing == SensingConfig.profile("ideal")
    real = SimConfig(sensing="realistic").sensing
    assert real.attitude == FcAttitudeConfig() and real.timing == TimingConfig()
    assert real.detector == DetectorFailureConfig()
    alone = SensingConfig.profile("realistic-timing")
    assert alone.timing == TimingConfig() and alone.attitude is None and alone.detector is None
    assert SimConfig(sensing={"attitude": {"yaw_drift_deg_per_min": 3.0}}).sensing.attitude.yaw_drift_deg_per_min == 3


@pytest.mark.parametrize("sensing, words", [
    ("bogus", "unknown sensing profile 'bogus'; valid names: ideal, realistic"),
    ({"timing": {"latency_s": [0.07, 0.03]}}, "timing.latency_s must be [low, high]"),
    ({"timing": {"latency_mode_s": 0.1}}, "latency_mode_s (0.1) must lie in latency_s"),
    ({"timing": {"frame_drop_rate": 0.9, "frame_drop_burst_frames": 1.0}}, "cannot be reached with bursts"),
    ({"timing": {"frame_drop_rate": 1.5}}, "less than 1"),
    ({"attitude": {"latency_s": [0.02, 0.005]}}, "attitude.latency_s must be [low, high]"),
    ({"attitude": {"rate_hz": 2.0}}, "greater than or equal to 10"),
    ({"detector": {"fp_height_frac": [0.0, 0.5]}}, "fp_height_frac must be [min, max] with 0 < min"),
    ({"detector": {"true_confidence": [1.2, 0.1]}}, "true_confidence must be [mean, std]"),
    ({"detector": {"miss_episode_fraction": 1.0}}, "less than 1"),
    ({"attitude": {"yaw_drift": 2.0}}, "Extra inputs are not permitted"),
])
def test_bad_values_are_rejected_with_a_message_naming_them(sensing, words):
    with pytest.raises(ValidationError) as err:
        SimConfig(sensing=sensing)
    assert words in str(err.value)


def test_cli_selects_a_profile_or_reads_a_yaml_section(tmp_path):
    from nova.sim.cli import sensing_config

    assert sensing_config("realistic") == SensingConfig.profile("realistic")
    f = tmp_path / "s.yaml"
    f.write_text("attitude: {yaw_drift_deg_per_min: 10.0}\ntiming: {}\n")
    s = sensing_config(str(f))
    assert s.attitude.yaw_drift_deg_per_min == 10.0 and s.timing == TimingConfig() and s.detector is None
    f.write_text("timing: {frame_drop_rate: 2}\n")
    with pytest.raises(ConfigError, match="timing.frame_drop_rate"):
        sensing_config(str(f))
    with pytest.raises(ValueError, match="neither a sensing profile"):
        sensing_config(str(tmp_path / "missing.yaml"))


# -- random processes ------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("rate, burst", [(0.02, 1.0), (0.02, 3.0), (0.2, 5.0)])
def test_burst_chain_has_its_rate_and_mean_burst(rate, burst):
    chain = BurstChain(rate, burst, np.random.default_rng(1))
    bad = np.array([chain.step() for _ in range(200_000)])
    runs = _runs(bad)
    assert bad.mean() == pytest.approx(rate, rel=0.1)
    assert runs.mean() == pytest.approx(burst, rel=0.1)


def test_episode_chain_has_its_fraction_and_mean_length_at_any_sampling_rate():
    for dt in (1 / 30, 1 / 60):
        chain = EpisodeChain(0.1, 0.5, np.random.default_rng(2))
        bad = np.array([chain.at(k * dt) for k in range(int(4000 / dt * 0.05))])  # 200 s of samples
        bad = np.array([chain.at(k * dt) for k in range(len(bad), len(bad) + int(3000 / dt))])  # 3000 s more
        assert bad.mean() == pytest.approx(0.1, rel=0.12)
        assert (_runs(bad).mean() * dt) == pytest.approx(0.5, rel=0.12)  # episodes of 0.5 s


def test_gauss_markov_has_its_std_and_correlation_time():
    gm = GaussMarkov(2, 0.3, 2.0, np.random.default_rng(3))
    dt = 0.1
    x = np.array([gm.at(k * dt).copy() for k in range(100_000)])
    assert np.std(x, axis=0) == pytest.approx([0.3, 0.3], rel=0.1)
    lag = int(2.0 / dt)  # one correlation time: ρ = e^{-1}
    rho = np.mean([np.corrcoef(x[:-lag, i], x[lag:, i])[0, 1] for i in range(2)])
    assert rho == pytest.approx(math.exp(-1), abs=0.05)


# -- flight-controller attitude --------------------------------------------------------------------------------------


def _fc_errors(cfg, seed, duration_s=60.0):
    """(t, yaw error (rad), tilt angle (rad), latencies) of the FC messages for a level, slowly yawing vehicle."""
    fc = FlightControllerAttitude(cfg, np.random.default_rng(seed))
    ts = np.arange(0.0, duration_s, 1.0 / cfg.rate_hz)
    yaw_err, tilt, lat = [], [], []
    for t in ts:
        psi = 0.3 * math.sin(0.2 * t)
        q_true = np.array([math.cos(psi / 2), 0.0, 0.0, math.sin(psi / 2)])
        q, latency = fc.publish(float(t), q_true)
        yaw_err.append(yaw_error_rad(q, q_true))
        z_B = np.array([2 * (q[1] * q[3] + q[0] * q[2]), 2 * (q[2] * q[3] - q[0] * q[1]),
                        1 - 2 * (q[1] ** 2 + q[2] ** 2)])  # body z in W: the estimated tilt (true one is 0)
        tilt.append(math.acos(min(1.0, z_B[2])))
        lat.append(latency)
    return ts, np.array(yaw_err), np.array(tilt), np.array(lat), fc


def test_fc_yaw_drifts_at_its_configured_rate_with_a_random_sign():
    cfg = FcAttitudeConfig(white_noise_rad=0.0)
    rates, signs = [], []
    for seed in range(8):
        ts, yaw_err, _, _, _ = _fc_errors(cfg, seed)
        slope = np.polyfit(ts, yaw_err, 1)[0]  # rad/s
        rates.append(abs(math.degrees(slope)) * 60.0)
        signs.append(np.sign(slope))
    # The bias walk (1e-5 rad/s/√s) moves a minute's mean drift by ≈ 0.15 °/min (1σ): 2 ± 0.6 °/min.
    assert np.all(np.abs(np.array(rates) - 2.0) < 0.6), rates
    assert 0 < sum(s > 0 for s in signs) < 8  # both signs occur


def test_fc_drift_scales_with_the_configuration_and_ideal_has_none():
    ts, yaw_err, _, _, _ = _fc_errors(FcAttitudeConfig(yaw_drift_deg_per_min=20.0, white_noise_rad=0.0), 4, 30.0)
    assert abs(math.degrees(yaw_err[-1])) == pytest.approx(10.0, abs=1.0)  # 20 °/min × 0.5 min
    ts, yaw_err, tilt, _, _ = _fc_errors(FcAttitudeConfig(yaw_drift_deg_per_min=0.0, yaw_bias_walk_rps_per_sqrt_s=0.0,
                                                          tilt_error_deg=0.0, white_noise_rad=0.0), 4, 5.0)
    assert np.max(np.abs(yaw_err)) < 1e-9 and np.max(tilt) < 1e-6


def test_fc_roll_pitch_errors_have_their_std_and_vary_slowly():
    cfg = FcAttitudeConfig(white_noise_rad=0.0, yaw_drift_deg_per_min=0.0)
    tilts = np.concatenate([_fc_errors(cfg, seed, 120.0)[2] for seed in range(4)])
    # tilt = |(e_x, e_y)|, a Rayleigh variable of σ = tilt_error_deg: its rms is √2 σ.
    assert math.degrees(np.sqrt(np.mean(tilts ** 2))) == pytest.approx(math.sqrt(2) * 0.7, rel=0.2)
    one = _fc_errors(cfg, 9, 20.0)[2]
    # Gauss–Markov: the rms change over one 10 ms message is σ √(2 (1 − e^{−dt/τ})) ≈ 0.03 σ, not a fresh draw.
    assert np.sqrt(np.mean(np.diff(one) ** 2)) < 0.1 * math.radians(0.7)


def test_fc_latency_is_uniform_on_its_range():
    lat = _fc_errors(FcAttitudeConfig(), 5, 60.0)[3]
    assert lat.min() >= 0.005 and lat.max() <= 0.020
    assert lat.mean() == pytest.approx(0.0125, abs=3e-4)
    assert np.std(lat) == pytest.approx(0.015 / math.sqrt(12), rel=0.05)


# -- camera and IMU timing ---------------------------------------------------------------------------------------------


def _frames(cfg, n=60_000, seed=6):
    st = SensorTiming(cfg, np.random.default_rng(seed), np.random.default_rng(seed + 100))
    ts = np.arange(n) / 30.0
    return ts, [st.frame(float(t)) for t in ts], st


def test_frames_drop_at_their_rate_in_bursts_of_their_mean_length():
    _, fr, _ = _frames(TimingConfig())
    dropped = np.array([f.dropped for f in fr])
    assert dropped.mean() == pytest.approx(0.02, rel=0.15)
    assert _runs(dropped).mean() == pytest.approx(2.0, rel=0.15)


def test_stamps_carry_jitter_and_the_clock_offset():
    ts, fr, _ = _frames(TimingConfig(), 20_000)
    err = np.array([f.stamp_s for f in fr]) - ts
    assert np.all(np.abs(err - 0.003) <= 0.002 + 1e-12)
    assert err.mean() == pytest.approx(0.003, abs=1e-4)
    assert np.std(err) == pytest.approx(0.004 / math.sqrt(12), rel=0.05)


def test_latency_follows_its_triangular_distribution():
    _, fr, _ = _frames(TimingConfig(), 20_000)
    lat = np.array([f.latency_s for f in fr])
    assert lat.min() >= 0.030 and lat.max() <= 0.070
    assert lat.mean() == pytest.approx((0.030 + 0.040 + 0.070) / 3, abs=5e-4)
    hist, edges = np.histogram(lat, bins=8, range=(0.03, 0.07))
    assert np.argmax(hist) == 2  # the 40–45 ms bin (mode 40 ms); the tail to 70 ms is long
    assert np.mean(lat > 0.06) == pytest.approx(0.01 ** 2 / (0.04 * 0.03), rel=0.15)  # (b − x)² / ((b − a)(b − c))


def test_imu_samples_are_lost_at_their_rate():
    st = SensorTiming(TimingConfig(imu_loss_rate=0.01), np.random.default_rng(7), np.random.default_rng(8))
    lost = np.array([st.imu_lost() for _ in range(100_000)])
    assert lost.mean() == pytest.approx(0.01, rel=0.1)


# -- detector failure model ------------------------------------------------------------------------------------------

H, W = 480, 640
FX, FY = 325.2, 430.9  # the D455 model's focal lengths (nova.config.CameraConfig)
TARGET_H_M, TARGET_W_M = 2.75, 1.1  # the ATV with its rider, from behind


def _scene(distance_m):
    """A frame with the target (label 1) centred, a wall (finite depth, unlabelled) on the left half of the image
    and open sky (inf) on the right; the crop 2.5× the target's box at the detector's 320×256 aspect."""
    from nova.sensors import CameraFrame, SimTruth

    h, w = FY * TARGET_H_M / distance_m, FX * TARGET_W_M / distance_m
    x0, x1 = int(round(W / 2 - w / 2)), int(round(W / 2 + w / 2))
    y0, y1 = int(round(H / 2 - h / 2)), int(round(H / 2 + h / 2))
    seg = np.zeros((H, W), np.int32)
    seg[y0:y1, x0:x1] = 1
    depth = np.full((H, W), np.inf, np.float32)
    depth[:, : W // 2] = 20.0
    depth[y0:y1, x0:x1] = distance_m
    ch = min(H, 2.5 * h)
    cw = min(W, ch * 320 / 256)
    crop = (int(W / 2 - cw / 2), int(H / 2 - ch / 2), int(cw), int(ch))
    truth_box = ((x0 + x1) / 2, (y0 + y1) / 2, x1 - x0, y1 - y0)
    return (lambda t: CameraFrame(t, None, depth, SimTruth(depth, seg, 1.0))), crop, truth_box


def _iou(a, b):
    ax0, ax1, ay0, ay1 = a[0] - a[2] / 2, a[0] + a[2] / 2, a[1] - a[3] / 2, a[1] + a[3] / 2
    bx0, bx1, by0, by1 = b[0] - b[2] / 2, b[0] + b[2] / 2, b[1] - b[3] / 2, b[1] + b[3] / 2
    iw, ih = max(0.0, min(ax1, bx1) - max(ax0, bx0)), max(0.0, min(ay1, by1) - max(ay0, by0))
    inter = iw * ih
    return inter / (a[2] * a[3] + b[2] * b[3] - inter)


def _stand_alone(distance_m, n=6000, seed=11, cfg=DetectorFailureConfig(), min_confidence=0.25):
    """The detector on n frames at 30 Hz of a static scene: per frame the best-IoU box (a hit at IoU ≥ 0.5), every
    other box above min_confidence (false), and each hit's centre error."""
    from nova.detection import SimulatedDetector

    det = SimulatedDetector(seed=seed, failures=cfg)
    make, crop, truth = _scene(distance_m)
    hits, false_boxes, conf_true, conf_false, err_x = [], [], [], [], []
    for k in range(n):
        dets = [d for d in det.detect(make(k / 30.0), crop) if d.confidence >= min_confidence]
        ious = [_iou(d.box, truth) for d in dets]
        best = int(np.argmax(ious)) if dets else -1
        hit = best >= 0 and ious[best] >= 0.5
        hits.append(hit)
        err_x.append((dets[best].box[0] - truth[0]) / truth[2] if hit else np.nan)
        for j, d in enumerate(dets):
            if hit and j == best:
                conf_true.append(d.confidence)
            else:
                false_boxes.append(d.box)
                conf_false.append(d.confidence)
    return (np.array(hits), false_boxes, np.array(conf_true), np.array(conf_false), np.array(err_x), det, truth)


@pytest.fixture(scope="module")
def at10():
    return _stand_alone(10.0)


def test_stand_alone_recall_is_a_small_networks_and_falls_with_distance(at10):
    # 20 000 frames (11 min at 30 Hz): the episodes (≈ 0.4 s every ≈ 8 s) make the recall of a short run vary by
    # ± 0.02; over this many its standard deviation is ≈ 0.007 around ≈ 0.93.
    recall10 = _stand_alone(10.0, n=20_000, seed=12)[0].mean()
    assert 0.90 <= recall10 <= 0.95, recall10
    # The fall with distance, without the episodes' variance: binomial, std ≈ 0.004.
    steady = DetectorFailureConfig(miss_episode_fraction=0.0)
    near, far = (_stand_alone(d, n=6000, seed=14, cfg=steady)[0].mean() for d in (10.0, 25.0))
    assert far < near - 0.02, (near, far)
    hits, false_boxes = at10[0], at10[1]
    precision = hits.sum() / (hits.sum() + len(false_boxes))
    assert precision < 0.97, precision  # duplicates, split parts and false boxes


def test_misses_come_in_episodes(at10):
    miss = ~at10[0]
    runs = _runs(miss)
    # Independent misses at this rate (≈ 7 %) would have no lag-1 correlation and put ≈ p⁴ ≈ 2e-5 of the missed
    # frames in runs of 5 or more; the floor's and the box errors' single misses dilute the episodes' long runs.
    assert np.corrcoef(miss[:-1], miss[1:])[0, 1] > 0.3
    assert runs[runs >= 5].sum() / runs.sum() > 0.3
    ep = at10[5].stats["episode_misses"]
    assert ep > 0.5 * miss.sum()


def test_false_boxes_sit_off_the_target_at_their_rate_mostly_on_structures(at10):
    hits, false_boxes, truth = at10[0], at10[1], at10[6]
    centres = np.array([b[:2] for b in false_boxes])
    off = [c for c in centres
           if not (abs(c[0] - truth[0]) <= truth[2] / 2 and abs(c[1] - truth[1]) <= truth[3] / 2)]
    per_100 = 100.0 * len(off) / len(hits)
    cfg = DetectorFailureConfig()
    expected = 100.0 * cfg.false_positives_per_frame / (1.0 - cfg.fp_persist_prob)  # 4 per 100 frames emitted
    assert 0.6 * expected <= per_100 <= 1.1 * expected, per_100  # most pass the 0.25 threshold
    on_wall = np.mean([c[0] < W / 2 for c in off])  # the wall (finite depth) is the left half
    assert 0.55 <= on_wall <= 0.85, on_wall


def test_true_and_false_confidences_overlap(at10):
    conf_true, conf_false = at10[2], at10[3]
    assert np.percentile(conf_false, 90) > np.percentile(conf_true, 10)
    assert np.median(conf_true) > np.median(conf_false)


def test_box_errors_are_correlated_from_frame_to_frame(at10):
    e = at10[4]
    ok = np.isfinite(e[:-1]) & np.isfinite(e[1:])
    rho = np.corrcoef(e[:-1][ok], e[1:][ok])[0, 1]
    assert rho > 0.7, rho  # e^{−(1/30)/0.3} ≈ 0.89 for the Gauss–Markov error
    assert 0.02 < np.nanstd(e) < 0.12


def test_duplicate_and_split_boxes_occur_at_their_rates(at10):
    stats, n_hits = at10[5].stats, at10[0].sum()
    assert stats["duplicates"] / n_hits == pytest.approx(0.03, abs=0.012)
    assert stats["splits"] / n_hits == pytest.approx(0.02, abs=0.01)
    quiet = _stand_alone(10.0, n=1500, seed=13, cfg=DetectorFailureConfig(
        false_positives_per_frame=0.0, duplicate_prob=0.0, split_prob=0.0))
    assert len(quiet[1]) == 0  # without them every box is the target's


def test_without_a_failure_model_the_detector_draws_as_before():
    from nova.detection import SimulatedDetector

    make, crop, _ = _scene(10.0)
    a, b = SimulatedDetector(seed=3), SimulatedDetector(seed=3, failures=None)
    for k in range(50):
        assert a.detect(make(k / 30), crop) == b.detect(make(k / 30), crop)


# -- in the runner (the analytic fake world and stack of test_pipeline.py) --------------------------------------------


def _recording_run(sensing, duration=6.0, seed=0):
    """A fake-stack mission that records what reaches the pipeline: (result, attitude calls (t_call, stamp), IMU
    sample times, frame stamps)."""
    from test_pipeline import FakeDetector, FakeMono, FakeWorld, fake_pipeline

    from nova.sim.runner import run_mission

    seen = {"attitude": [], "imu": [], "frames": []}
    clock = {"t": 0.0}

    def recording(config, detector, mono, settings):
        pl = fake_pipeline(config, detector, mono, settings)
        on_att, on_imu, on_frame, control = pl.on_attitude, pl.on_imu, pl.on_frame, pl.control
        pl.control = lambda t: clock.__setitem__("t", t) or control(t)
        pl.on_attitude = lambda t, q: seen["attitude"].append((t,)) or on_att(t, q)
        pl.on_imu = lambda s: seen["imu"].append(s.t) or on_imu(s)
        pl.on_frame = lambda f: seen["frames"].append(f.t) or on_frame(f)
        return pl

    r = run_mission(FakeWorld(speed=3.0), seed=seed, duration_s=duration, sim=SimConfig(sensing=sensing),
                    pipeline_factory=recording, detector=FakeDetector(), relative_disparity=FakeMono())
    return r, seen


def test_runner_delivers_frames_late_out_of_a_jittered_clock_and_drops_some():
    r, seen = _recording_run({"timing": {"frame_drop_rate": 0.1, "frame_drop_burst_frames": 2.0}}, duration=20.0)
    fr = r.frames
    dropped = [f for f in fr if f["reason"] == "dropped (sensing.timing)"]
    assert len(fr) == pytest.approx(20 * 30, abs=2)  # every camera tick is a frame record, lost or not
    assert len(dropped) / len(fr) == pytest.approx(0.1, abs=0.04)
    assert r.diagnostics["sensing_dropped_frames"] == len(dropped)
    arrived = [f for f in fr if f["t_arrival"] is not None]
    lat = np.array([f["t_arrival"] - f["t"] for f in arrived])
    assert lat.min() >= 0.030 - 5e-4 and lat.max() <= 0.070 + 0.034  # in order: at most a frame period more
    assert np.all(np.diff([f["t_arrival"] for f in arrived]) >= 0)
    # The pipeline sees stamps = true capture + jitter + offset, not the true capture times.
    stamp_err = np.array(seen["frames"]) - np.array([f["t"] for f in arrived])
    assert np.all(np.abs(stamp_err - 0.003) <= 0.002 + 1e-9) and np.std(stamp_err) > 5e-4
    lost = r.diagnostics["sensing_lost_imu_samples"]
    assert len(seen["imu"]) + lost == 20 * 200 + 1


def test_runner_sends_the_flight_controllers_attitude_at_its_rate_after_its_latency():
    r, seen = _recording_run({"attitude": {"rate_hz": 100.0}}, duration=3.0)
    stamps = np.array([a[0] for a in seen["attitude"]])
    assert np.allclose(np.diff(stamps), 0.01, atol=1e-9)  # published at 100 Hz, stamped with publication time
    assert len(stamps) == pytest.approx(3.0 * 100 - 2, abs=2)  # the last ≤ 20 ms are still in flight
    r0, seen0 = _recording_run({}, duration=3.0)
    assert np.allclose(np.diff([a[0] for a in seen0["attitude"]]), 0.02)  # ideal: rates.attitude_hz, no latency


def test_ideal_profile_runs_are_those_without_the_sensing_models():
    a, _ = _recording_run("ideal", duration=4.0, seed=3)
    b, _ = _recording_run({}, duration=4.0, seed=3)
    for k in a.metrics:
        if k not in ("wall_seconds", "realtime_factor"):
            assert a.metrics[k] == b.metrics[k], k
    assert np.array_equal(a.log["p_W"], b.log["p_W"]) and not np.any(a.log["fc_yaw_error"])


# -- the whole stack under a fast heading drift -----------------------------------------------------------------------


def test_the_drone_follows_while_its_heading_drifts_by_20_degrees():
    """60 °/min for 20 s: the flight controller's yaw ends ≈ 20° off. The target frame T turns with it; the
    object-centric stack should not care."""
    for mod in ("nova.control", "nova.estimation", "nova.perception", "nova.detection", "nova.depth",
                "nova.sim.world"):
        pytest.importorskip(mod)
    from nova.sim.runner import make_mission_world, run_mission

    world, config = make_mission_world("urban-maze", seed=0, render=False)
    sim = SimConfig(render=False, sensing={"attitude": {"yaw_drift_deg_per_min": 60.0}})
    r = run_mission(world, seed=0, duration_s=20.0, config=config, sim=sim)
    m = r.metrics
    assert abs(r.diagnostics["sensing_fc_yaw_error_deg"]) == pytest.approx(20.0, abs=2.0)
    assert m["collisions"] == 0 and m["identity_switches"] == 0
    assert m["distance_m_min"] > world.d_safe_m - 0.5
    assert m["detection_rate"] > 0.95 and m["lost_target_s"] == 0.0
