"""The run log (nova run --log DIR → DIR/run.mcap) and its replay: the MCAP file read back with the mcap reader
(channels, schemas, message counts against the runtime's own counts), the pipeline's inputs exact, the queue's
bound, `nova replay` reproducing the commands of a logged `nova sitl` run, `--camera replay:LOG --fc replay` in
real time, and the bad inputs. No timing is asserted."""

from __future__ import annotations

import json
import threading

import numpy as np
import pytest

pytest.importorskip("mcap")
pytest.importorskip("mcap_protobuf")
pytest.importorskip("foxglove")

from nova.cli import main  # noqa: E402
from nova.config import LogConfig, NovaConfig  # noqa: E402
from nova.runtime.mcap_log import RunLog  # noqa: E402
from nova.runtime.replay import RunLogReader, replay  # noqa: E402
from nova.sensors import CameraFrame, ImuSample, SimTruth  # noqa: E402

FOXGLOVE_SCHEMAS = {
    "/camera/depth": "foxglove.RawImage", "/camera/calibration": "foxglove.CameraCalibration",
    "/sim/truth/depth": "foxglove.RawImage", "/sim/truth/seg": "foxglove.RawImage",
    "/perception/annotations": "foxglove.ImageAnnotations", "/control/plan": "foxglove.PosesInFrame",
    "/estimate/pose": "foxglove.PoseInFrame", "/failsafe": "foxglove.Log",
    "/imu": "nova.Imu", "/attitude": "nova.Attitude", "/camera/frame": "nova.Frame",
    "/perception/report": "nova.FrameReport", "/control/command": "nova.Command", "/estimate/ukf": "nova.UkfState",
}


@pytest.fixture(scope="module")
def logged_run(tmp_path_factory):
    """A 5 s urban-maze `nova sitl` (fast mode, in a thread) flown by `nova run --arm --yes --log DIR`'s own code."""
    pytest.importorskip("pymavlink")
    pytest.importorskip("mujoco")
    from nova.runtime.cli import fly
    from nova.sitl import Sitl

    out = tmp_path_factory.mktemp("run")
    sitl = Sitl("urban-maze", seed=0, fast=True, duration_s=5.0)
    th = threading.Thread(target=lambda: sitl.run(realtime=True, wait_for_client_s=10.0), daemon=True)
    th.start()
    (h, p), (ch, cp) = sitl.fc_address, sitl.camera_address
    code, summary = fly(f"sitl:{ch}:{cp}", f"udpout:{h}:{p}", NovaConfig(), True, True, 15.0, log_dir=str(out))
    th.join(60)
    assert code == 0
    return out / "run.mcap", summary


def test_log_opens_with_the_mcap_reader_with_foxglove_and_nova_schemas(logged_run):
    path, summary = logged_run
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        s = make_reader(f).get_summary()
    schema_of = {c.topic: s.schemas[c.schema_id] for c in s.channels.values()}
    counts = {s.channels[cid].topic: n for cid, n in s.statistics.channel_message_counts.items()}
    for topic, name in FOXGLOVE_SCHEMAS.items():
        assert schema_of[topic].name == name, topic
        assert schema_of[topic].encoding == ("protobuf" if name.startswith("foxglove.") else "jsonschema")
    stats = summary["log"]
    assert stats["dropped_total"] == 0 and stats["errors"] == {}
    assert counts == {k: v for k, v in stats["written"].items() if v}  # the file holds what the writer wrote
    frames = summary["frames_processed"]
    assert frames > 50
    for topic in ("/camera/frame", "/camera/depth", "/camera/calibration", "/sim/truth/depth", "/sim/truth/seg",
                  "/perception/report", "/perception/annotations"):
        assert counts[topic] == frames, topic
    assert counts["/control/command"] == summary["control_tick_jitter_ms"]["n"]  # one record per control tick
    assert counts["/imu"] >= 4 * frames  # 200 Hz IMU against a 30 Hz camera
    assert counts["/control/plan"] > 0 and counts["/estimate/ukf"] > 0
    assert counts["/failsafe"] == len(summary["failsafe_events"])


def test_logged_records_hold_detections_estimate_and_commands(logged_run):
    path, _ = logged_run
    log = RunLogReader(path)
    assert log.metadata["source"]["scenario"] == "urban-maze" and log.metadata["source"]["seed"] == 0
    assert log.config().runtime.log == LogConfig()
    from mcap.reader import make_reader

    seen = {}
    with open(path, "rb") as f:
        for _, ch, msg in make_reader(f).iter_messages(topics=["/perception/report", "/estimate/ukf",
                                                               "/control/command"]):
            seen.setdefault(ch.topic, []).append(json.loads(msg.data))
    accepted = [r for r in seen["/perception/report"] if r["accepted"]]
    assert accepted and all(r["chosen"] is not None and r["target_depth_m"] > 0 for r in accepted)
    assert all(0 < d["score"] <= 1 and len(d["box"]) == 4 for r in accepted for d in r["detections"])
    ukf = seen["/estimate/ukf"][-1]
    P = np.array(ukf["covariance"]).reshape(18, 18)
    np.testing.assert_allclose(P, P.T, atol=1e-12)
    np.testing.assert_allclose(ukf["sigma"], np.sqrt(np.diag(P)))
    modes = {c["mode"] for c in seen["/control/command"]}
    assert "track" in modes and {c["action"] for c in seen["/control/command"]} >= {"track"}


def test_replay_reproduces_the_logged_commands_exactly(logged_run, capsys):
    path, _ = logged_run
    res = replay(path)
    assert res.commands > 100 and res.frames > 50 and res.frames_missing == 0 and res.errors == []
    assert res.identical == res.commands, res.first_difference
    assert res.max_thrust_diff_N == 0.0 and res.max_rate_diff_radps == 0.0
    assert main(["replay", str(path.parent)]) == 0
    assert f"{res.commands} control ticks, {res.commands} identical" in capsys.readouterr().out


def test_replay_source_flies_the_log_in_real_time(logged_run, tmp_path):
    """`nova run --camera replay:LOG --fc replay --arm --yes --log DIR`: every logged frame arrives, the pipeline
    tracks (rate setpoints reach the log's stand-in flight controller), and its own log replays exactly."""
    path, _ = logged_run
    from nova.runtime.cli import fly

    code, summary = fly(f"replay:{path}", "replay", NovaConfig(), True, True, 30.0, log_dir=str(tmp_path))
    assert code == 0
    n_logged = RunLogReader(path).topics["/camera/depth"][1]
    assert summary["frames_received"] == n_logged
    assert summary["frames_processed"] > 0
    assert any(e[1] == "track" for e in summary["failsafe_events"])
    res = replay(tmp_path / "run.mcap")
    assert res.commands > 0 and res.identical == res.commands


def _frame(t, rng):
    depth = rng.uniform(0.5, 20, (48, 64)).astype(np.float32)
    depth[0, :5] = 0.0
    truth_d = depth.copy()
    truth_d[1, :3] = np.inf
    seg = rng.integers(0, 4, (48, 64)).astype(np.int32)
    rgb = rng.integers(0, 256, (48, 64, 3)).astype(np.uint8)
    return CameraFrame(t=t, rgb=rgb, depth_m=depth, sim_truth=SimTruth(depth_m=truth_d, seg=seg, illumination=0.7))


def test_log_round_trip_is_exact_for_the_pipeline_inputs(tmp_path):
    """IMU floats, attitude, frame times, depth (0 = invalid), the truth's inf and labels come back bit for bit;
    raw RGB too (JPEG is lossy by design and not asserted here)."""
    rng = np.random.default_rng(3)
    log = RunLog(tmp_path / "run.mcap", LogConfig(rgb="raw"), {"config": NovaConfig().model_dump(mode="json"),
                                                               "source": {"seed": 1}}).start()
    imu = [ImuSample(t=0.1 + k / 200 + 1e-13, accel_B=rng.standard_normal(3), gyro_B=rng.standard_normal(3))
           for k in range(5)]
    frames = [_frame(0.123456789012 + k / 30, rng) for k in range(3)]
    q = rng.standard_normal(4)
    for s in imu:
        log.imu(s)
    log.attitude(0.11, q / np.linalg.norm(q))
    for fr in frames:
        log.frame(fr)
    stats = log.close()
    assert stats["dropped_total"] == 0
    r = RunLogReader(tmp_path / "run.mcap")
    assert r.stats["written"]["/camera/depth"] == 3
    recs = r.inputs()
    assert [s for s, _, _ in recs] == list(range(1, 10))
    got_imu = [rec for _, topic, rec in recs if topic == "/imu"]
    for s, rec in zip(imu, got_imu):
        assert rec["t"] == s.t and rec["accel_B"] == list(s.accel_B) and rec["gyro_B"] == list(s.gyro_B)
    got = list(r.frames())
    assert len(got) == 3
    for fr, (t, back) in zip(frames, got):
        assert t == fr.t and back.t == fr.t
        assert back.depth_m.dtype == np.float32 and np.array_equal(back.depth_m, fr.depth_m)
        assert np.array_equal(back.rgb, fr.rgb)
        assert np.array_equal(back.sim_truth.depth_m, fr.sim_truth.depth_m)  # inf included
        assert back.sim_truth.seg.dtype == np.int32 and np.array_equal(back.sim_truth.seg, fr.sim_truth.seg)
        assert back.sim_truth.illumination == 0.7


def test_a_full_queue_drops_and_counts_instead_of_waiting(tmp_path):
    """With the writer not yet started and a 2 MB bound, the third 0.9 MB image does not fit: it is dropped and
    counted, the frame's record is kept; replay then counts the frame as missing."""
    log = RunLog(tmp_path / "run.mcap", LogConfig(queue_mb=2.0, rgb="off", sim_truth=False), {"source": {}})
    big = [CameraFrame(t=k * 0.05, rgb=None, depth_m=np.full((480, 480), 3.0, np.float32)) for k in range(3)]
    for fr in big:
        log.frame(fr)
    assert log.dropped == {"/camera/depth": 1} and log.queued["/camera/frame"] == 3
    log.start()
    stats = log.close()
    assert stats["written"] == {"/camera/depth": 2, "/camera/frame": 3} and stats["dropped_total"] == 1
    assert len(list(RunLogReader(tmp_path / "run.mcap").frames())) == 2


def test_bad_logs_are_named(tmp_path):
    with pytest.raises(ValueError, match="no such file"):
        RunLogReader(tmp_path / "none.mcap")
    (tmp_path / "junk.mcap").write_bytes(b"not an mcap file at all")
    with pytest.raises(ValueError, match="not a readable MCAP"):
        RunLogReader(tmp_path / "junk.mcap")
    import foxglove

    ctx = foxglove.Context()
    w = foxglove.open_mcap(str(tmp_path / "other.mcap"), context=ctx)
    foxglove.Channel("/x", context=ctx).log({"a": 1}, log_time=1)
    w.close()
    with pytest.raises(ValueError, match="no 'nova' metadata"):
        RunLogReader(tmp_path / "other.mcap")
    log = RunLog(tmp_path / "run.mcap", LogConfig(), {})
    log.close()
    with pytest.raises(ValueError, match="never overwritten"):
        RunLog(tmp_path / "run.mcap", LogConfig(), {})
    with pytest.raises(TypeError, match="LogConfig"):
        RunLog(tmp_path / "b.mcap", {"depth": True}, {})


def test_nova_run_and_replay_refuse_bad_logs_before_anything_opens(tmp_path, capsys):
    assert main(["run", "--camera", f"replay:{tmp_path / 'none.mcap'}", "--fc", "replay"]) == 2
    assert "no such file" in capsys.readouterr().err
    assert main(["run", "--camera", "sitl", "--fc", "replay"]) == 2
    assert "--fc replay plays a log's attitude" in capsys.readouterr().err
    assert main(["replay", str(tmp_path / "none.mcap")]) == 2
    log = RunLog(tmp_path / "run.mcap", LogConfig(), {"source": {}, "config": {}})
    log.close()
    assert main(["run", "--camera", f"replay:{tmp_path}", "--fc", "replay"]) == 2
    assert "no depth frames or no IMU samples" in capsys.readouterr().err


def test_sitl_trace_log_holds_the_ground_truth(tmp_path):
    """`nova sitl --log DIR` → DIR/sitl.mcap: one FrameTransforms and one nova.SitlTruth per trace row, one
    foxglove.Log per injected fault."""
    from mcap.reader import make_reader

    from nova.runtime.mcap_log import write_trace_log

    n = 5
    trace = {"t": np.arange(n) * 0.02, "p_W": np.ones((n, 3)), "v_W": np.zeros((n, 3)),
             "q_WB": np.tile([1.0, 0, 0, 0], (n, 1)), "target_p_W": np.zeros((n, 3)), "target_v_W": np.zeros((n, 3)),
             "clearance_m": np.full(n, 2.5), "thrust_N": np.full(n, 9.8), "rates_B": np.zeros((n, 3)),
             "armed": np.ones(n, bool), "stale": np.zeros(n, bool)}
    assert write_trace_log(tmp_path / "sitl.mcap", trace, {"scenario": "x"}, ((0.04, "hide-target"),)) == 2 * n + 1
    with open(tmp_path / "sitl.mcap", "rb") as f:
        s = make_reader(f).get_summary()
    counts = {s.channels[c].topic: k for c, k in s.statistics.channel_message_counts.items()}
    names = {c.topic: s.schemas[c.schema_id].name for c in s.channels.values()}
    assert counts == {"/truth/tf": n, "/truth/state": n, "/sitl/events": 1}
    assert names == {"/truth/tf": "foxglove.FrameTransforms", "/truth/state": "nova.SitlTruth",
                     "/sitl/events": "foxglove.Log"}
    with pytest.raises(ValueError, match="never overwritten"):
        write_trace_log(tmp_path / "sitl.mcap", trace, {})
