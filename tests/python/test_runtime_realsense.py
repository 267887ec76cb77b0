"""RealSenseSource without hardware: each test writes its own recording with pyrealsense2's software device and
recorder (a rosbag2 .db3 file, which librealsense plays back frame for frame through load_device), then reads it
through the source as `nova run --camera realsense:FILE` would: frame shapes, depth aligned to colour in metres,
the device's colour intrinsics over the configured ones (with a warning), hardware timestamps, the gyroscope and
accelerometer merged at the gyroscope's 200 Hz in the body frame, dropped frames counted, and the bad inputs."""

from __future__ import annotations

import gc
import logging
import time

import numpy as np
import pytest

rs = pytest.importorskip("pyrealsense2", reason="pyrealsense2 (the realsense extra) is not installed")

from nova.config import NovaConfig  # noqa: E402
from nova.rotations import rotation_matrix  # noqa: E402
from nova.runtime.realsense import RealSenseSource  # noqa: E402

W, H, FPS = 640, 480, 30
DEPTH_K = (390.0, 390.0, 320.0, 240.0)
COLOR_K = (380.5, 381.0, 321.0, 242.0)
T0_MS = 1000.0


def accel_C(t_s):
    """The recording's accelerometer (m/s², camera axes): linear in time, so interpolation is exact."""
    return np.array([0.5 * t_s, -9.81, 0.02 * t_s])


def gyro_C(t_s):
    return np.array([0.1, -0.2 * t_s, 0.3])


def _intr(k):
    i = rs.intrinsics()
    i.width, i.height = W, H
    i.fx, i.fy, i.ppx, i.ppy = k
    i.model = rs.distortion.brown_conrady
    i.coeffs = [0.0] * 5
    return i


def write_recording(path, frames=12, streams=("depth", "color", "gyro", "accel"), skip_depth=(), imu_rot=None,
                    depth_rot=None):
    """A .db3 recording of a D455-like device: depth z16 (a plane at 2.000 + k mm in frame k) and rgb8 (value k) at
    30 Hz, gyroscope at 200 Hz, accelerometer at 100 Hz (0.5 ms after the gyroscope's ticks); ``skip_depth``: depth
    frame numbers not recorded (a dropped frame); ``depth_rot`` / ``imu_rot``: a 3×3 rotation depth → colour / IMU →
    depth instead of the identity (the recorder keeps the first only: librealsense 2.59 writes no IMU extrinsics)."""
    dev = rs.software_device()
    sensors, profiles = {}, {}
    if "depth" in streams:
        sensors["depth"] = dev.add_sensor("Stereo Module")
        vs = rs.video_stream()
        vs.type, vs.index, vs.uid, vs.width, vs.height, vs.fps, vs.bpp = rs.stream.depth, 0, 0, W, H, FPS, 2
        vs.fmt, vs.intrinsics = rs.format.z16, _intr(DEPTH_K)
        profiles["depth"] = sensors["depth"].add_video_stream(vs, True)
        sensors["depth"].add_read_only_option(rs.option.depth_units, 0.001)
    if "color" in streams:
        sensors["color"] = dev.add_sensor("RGB Camera")
        cs = rs.video_stream()
        cs.type, cs.index, cs.uid, cs.width, cs.height, cs.fps, cs.bpp = rs.stream.color, 0, 1, W, H, FPS, 3
        cs.fmt, cs.intrinsics = rs.format.rgb8, _intr(COLOR_K)
        profiles["color"] = sensors["color"].add_video_stream(cs, True)
    motion = dev.add_sensor("Motion Module") if {"gyro", "accel"} & set(streams) else None
    for k, (stype, uid, fps) in {"gyro": (rs.stream.gyro, 2, 200), "accel": (rs.stream.accel, 3, 100)}.items():
        if k in streams:
            ms = rs.motion_stream()
            ms.type, ms.index, ms.uid, ms.fps, ms.fmt = stype, 0, uid, fps, rs.format.motion_xyz32f
            ms.intrinsics = rs.motion_device_intrinsic()
            profiles[k] = motion.add_motion_stream(ms, True)
            sensors[k] = motion
    if "depth" in profiles and "color" in profiles:
        e = rs.extrinsics()
        R = np.eye(3) if depth_rot is None else np.asarray(depth_rot)
        e.rotation, e.translation = [float(c) for c in R.T.ravel()], [-0.059, 0.0, 0.0]  # column-major
        profiles["depth"].register_extrinsics_to(profiles["color"], e)
    if "depth" in profiles:  # librealsense's extrinsics graph: depth is the reference of the others
        for k in ("gyro", "accel"):
            if k in profiles:
                e = rs.extrinsics()
                R = np.eye(3) if imu_rot is None else np.asarray(imu_rot)
                e.rotation, e.translation = [float(c) for c in R.T.ravel()], [0.03, 0.0, 0.0]
                profiles[k].register_extrinsics_to(profiles["depth"], e)
    rec = rs.recorder(str(path), dev)
    q = rs.frame_queue(1000)
    opened = []
    for k, s in sensors.items():
        if s in opened:
            continue
        mine = [profiles[j] for j in profiles if sensors[j] is s]
        s.open(mine if len(mine) > 1 else mine[0])
        s.start(q)
        opened.append(s)
    events = []
    for k in range(frames):
        events.append((T0_MS + k * 1000.0 / FPS, "video", k))
    n_imu = int(frames * 1000.0 / FPS / 5) + 2
    events += [(T0_MS + j * 5.0, "gyro", j) for j in range(n_imu)]
    events += [(T0_MS + 0.5 + i * 10.0, "accel", i) for i in range(n_imu // 2 + 1)]
    for t_ms, kind, n in sorted(events, key=lambda e: (e[0], e[1] != "video")):
        if kind == "video":
            if "depth" in profiles and n not in skip_depth:
                f = rs.software_video_frame()
                f.pixels = np.full((H, W), 2000 + n, np.uint16)
                f.stride, f.bpp, f.timestamp, f.frame_number = W * 2, 2, t_ms, n
                f.domain, f.profile = rs.timestamp_domain.hardware_clock, profiles["depth"].as_video_stream_profile()
                sensors["depth"].on_video_frame(f)
            if "color" in profiles:
                c = rs.software_video_frame()
                c.pixels = np.full((H, W, 3), n, np.uint8)
                c.stride, c.bpp, c.timestamp, c.frame_number = W * 3, 3, t_ms, n
                c.domain, c.profile = rs.timestamp_domain.hardware_clock, profiles["color"].as_video_stream_profile()
                sensors["color"].on_video_frame(c)
        elif kind in profiles:
            v = rs.vector()
            v.x, v.y, v.z = (gyro_C if kind == "gyro" else accel_C)(t_ms / 1000.0)
            m = rs.software_motion_frame()
            m.data, m.timestamp, m.frame_number = v, t_ms, n
            m.domain, m.profile = rs.timestamp_domain.hardware_clock, profiles[kind].as_motion_stream_profile()
            sensors[kind].on_motion_frame(m)
    for s in opened:
        s.stop()
        s.close()
    del rec, opened, sensors, profiles, dev
    gc.collect()
    return path


def read_all(source):
    imu = []
    frames = []
    source.on_imu = imu.append
    source.start()
    end = time.monotonic() + 20
    while time.monotonic() < end:
        got = source.latest_frame(0.05)
        if got is not None:
            frames.append(got[0])
        elif source.ended.is_set():
            break
    source.close()
    return frames, imu


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    return write_recording(tmp_path_factory.mktemp("rs") / "d455.db3", frames=12, skip_depth=(5,))


def test_frames_have_the_right_shapes_depth_aligned_in_metres_and_hardware_times(recording, caplog):
    with caplog.at_level(logging.WARNING, logger="nova.runtime.realsense"):
        src = RealSenseSource(NovaConfig(), file=recording, realtime=False)
    assert "intrinsics differ from the configured camera" in caplog.text
    # librealsense 2.59.0's rosbag2 recorder wrote the video streams' extrinsics only; later 2.59 builds also write
    # the IMU's. The source warns exactly when the recording lacks them (and checks them when it has them).
    try:
        src.profiles["gyro"].get_extrinsics_to(src.profiles["color"])
        has_imu_extrinsics = True
    except RuntimeError:
        has_imu_extrinsics = False
    assert ("carries no gyro → color extrinsics" in caplog.text) is not has_imu_extrinsics
    fx, fy, cx, cy = COLOR_K
    assert src.hello["config_updates"] == {"camera": {"fx": fx, "fy": fy, "cx": cx, "cy": cy}}
    assert src.depth_scale_m == pytest.approx(0.001)
    # the configuration nova run applies: the device's colour intrinsics over the configured ones
    cam = NovaConfig().updated(src.hello["config_updates"]).camera
    assert (cam.fx, cam.fy, cam.cx, cam.cy) == COLOR_K
    frames, _ = read_all(src)
    # every depth frame recorded (11 of 12: number 5 was dropped) paired with its colour frame, newest-only aside
    assert src.frames_received == 11 and src.frames_dropped_device["depth"] == 1 and src.frames_unpaired == 0
    assert len(frames) == src.frames_received - src.frames_dropped and len(frames) >= 1
    for fr in frames:
        k = int(round((fr.t * 1000.0 - T0_MS) * FPS / 1000.0))
        assert fr.t == pytest.approx((T0_MS + k * 1000.0 / FPS) / 1000.0, abs=1e-6)  # hardware clock, s
        assert fr.depth_m.shape == (H, W) and fr.depth_m.dtype == np.float32
        assert fr.rgb.shape == (H, W, 3) and fr.rgb.dtype == np.uint8 and np.all(fr.rgb == k)
        valid = fr.depth_m[fr.depth_m > 0]
        assert valid.size > 0.8 * H * W  # aligned to colour: the plane covers the image but the border
        np.testing.assert_allclose(valid, np.float32((2000 + k) * 0.001), rtol=1e-6)
    assert src.errors == []


def test_every_recorded_frame_reaches_a_consumer_that_keeps_up(recording):
    """Read without the newest-frame rule (a callback per frame): 11 frames at their 11 recorded times."""
    src = RealSenseSource(NovaConfig(), file=recording, realtime=False)
    times = []
    orig = src._deliver

    def spy(d, c):
        times.append(d.get_timestamp() / 1000.0)
        orig(d, c)

    src._deliver = spy
    read_all(src)
    expected = [(T0_MS + k * 1000.0 / FPS) / 1000.0 for k in range(12) if k != 5]
    np.testing.assert_allclose(times, expected, atol=1e-6)


def test_gyro_and_accel_merge_into_200_hz_body_frame_samples(recording):
    config = NovaConfig()
    src = RealSenseSource(config, file=recording, realtime=False)
    _, imu = read_all(src)
    t = np.array([s.t for s in imu])
    assert len(imu) > 50 and np.all(np.diff(t) > 0)
    np.testing.assert_allclose(np.diff(t), 0.005, atol=1e-6)  # the gyroscope's 200 Hz
    assert src.imu_samples == len(imu) and src.hello["imu_rate_hz"] == 200.0
    R_BC = rotation_matrix(config.extrinsics.q_BC)
    for s in imu:
        np.testing.assert_allclose(s.gyro_B, R_BC @ gyro_C(s.t), atol=2e-6)  # float32 in the recording
        np.testing.assert_allclose(s.accel_B, R_BC @ accel_C(s.t), atol=2e-5)  # interpolated at the gyro's time
    # at rest the specific force points up in B: NOVA's body frame is FLU
    assert imu[0].accel_B[2] == pytest.approx(9.81, abs=1e-4)


def test_missing_file_and_missing_streams_are_named(tmp_path):
    with pytest.raises(ValueError, match="no such file"):
        RealSenseSource(NovaConfig(), file=tmp_path / "none.db3")
    p = write_recording(tmp_path / "no_imu.db3", frames=3, streams=("depth", "color"))
    with pytest.raises(ValueError, match="has no gyro, accel stream"):
        RealSenseSource(NovaConfig(), file=p)
    p = write_recording(tmp_path / "no_color.db3", frames=3, streams=("depth", "gyro", "accel"))
    with pytest.raises(ValueError, match="has no color stream"):
        RealSenseSource(NovaConfig(), file=p)


def test_a_rate_or_extrinsics_that_disagree_are_errors_before_anything_starts(tmp_path, recording):
    with pytest.raises(ValueError, match="no depth stream 640x480 z16 at 60 Hz"):
        RealSenseSource(NovaConfig().updated({"camera": {"rate_hz": 60.0}}), file=recording)
    with pytest.raises(ValueError, match="must be 30 or 60 Hz"):
        RealSenseSource(NovaConfig().updated({"camera": {"rate_hz": 15.0}}), file=recording)
    with pytest.raises(ValueError, match="gyroscope streams at 200 Hz; imu.rate_hz is 400"):
        RealSenseSource(NovaConfig().updated({"imu": {"rate_hz": 400.0}}), file=recording)
    a = np.radians(10.0)
    R = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
    p = write_recording(tmp_path / "tilted_depth.db3", frames=3, depth_rot=R)
    with pytest.raises(ValueError, match=r"extrinsics depth → color rotate by 10.00°"):
        RealSenseSource(NovaConfig(), file=p)
    # within a configured tolerance it opens
    RealSenseSource(NovaConfig().updated({"runtime": {"realsense": {"extrinsics_tolerance_deg": 11.0}}}), file=p)


def test_nova_run_refuses_a_bad_recording_before_anything_arms(tmp_path, capsys):
    pytest.importorskip("pymavlink")
    from nova.cli import main

    p = write_recording(tmp_path / "no_imu.db3", frames=3, streams=("depth", "color"))
    assert main(["run", "--camera", f"realsense:{p}", "--fc", "udp:127.0.0.1:0", "--arm", "--yes"]) == 2
    assert "has no gyro, accel stream" in capsys.readouterr().err
