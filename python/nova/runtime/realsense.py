"""``nova run --camera realsense[:SERIAL|:FILE.db3]``: an Intel RealSense D455 (or a recording of one) as the camera
and IMU source of the onboard runtime (pyrealsense2).

:class:`RealSenseSource` has the interface of :class:`~nova.runtime.camera_stream.CameraStreamClient`. It opens the
device's sensors itself (not ``rs.pipeline``: its syncer drops frames when a recording is played faster than real
time, and the IMU streams are better taken one by one):

* **depth** z16 and **colour** rgb8 at ``camera.width × camera.height`` (640×480) and ``camera.rate_hz`` (30 or
  60 Hz); each depth frame is paired with the colour frame of the same capture (timestamps within
  ``runtime.realsense.pair_tolerance_s``) and **aligned to colour** with ``rs.align`` (the pipeline's camera C is
  the colour camera); ``depth_m`` = z16 × the device's depth scale (float32, 0 = invalid). On a live device the
  depth sensor's visual preset is set (``preset``, High Accuracy by default).
* **intrinsics** are the colour stream's, read from the device: they replace ``camera.fx/fy/cx/cy`` (``hello``'s
  ``config_updates``), with a warning when they differ from the configured ones by more than
  ``intrinsics_tolerance_px``.
* **extrinsics**: NOVA takes the IMU's axes to be the camera's optical axes (as on the D435i / D455); the device's
  rotations depth → colour and IMU → colour must be the identity within ``extrinsics_tolerance_deg``, else a
  ValueError before anything starts. A recording made by librealsense 2.59's rosbag2 recorder carries the video
  streams' extrinsics only: the IMU's are then assumed, with a warning. The camera → body extrinsics (``extrinsics.q_BC``) are the configuration's:
  the device cannot know how it is mounted.
* **IMU**: the gyroscope and accelerometer streams merged into one sample per gyroscope sample (200 Hz on a D455:
  ``imu.rate_hz``), the accelerometer linearly interpolated at the gyroscope's time (a gyroscope sample waits for
  the next accelerometer sample, at most one accelerometer period), rotated into B with ``extrinsics.q_BC``
  (ω_B = R_BC ω_C; the accelerometer's lever arm is neglected).
* **time**: the frames' own timestamps (the device's hardware clock, or librealsense's global time), in seconds;
  every stream must be in the same domain. Frame-number gaps are counted (``frames_dropped_device``), as are depth
  frames without a colour partner (``frames_unpaired``) and frames the runtime did not take in time
  (``frames_dropped``, the newest-frame rule).

Bad input — no device, a missing file, a recording without one of the four streams, a size or rate that is not
the configured one, extrinsics that disagree — raises ValueError naming what was wrong, from the constructor.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections import deque
from pathlib import Path
from typing import Any, Callable, Dict, List, Optional, Tuple

import numpy as np

from nova.rotations import rotation_matrix
from nova.sensors import CameraFrame, ImuSample

__all__ = ["RealSenseSource", "open_realsense"]

_log = logging.getLogger(__name__)
_STREAMS = ("depth", "color", "gyro", "accel")


def _rs():
    try:
        import pyrealsense2 as rs
    except ImportError as exc:  # a ValueError: `nova run` names it and exits 2 before anything opens
        raise ValueError("the RealSense source needs pyrealsense2 (pip install 'nova-autonomy[realsense]'; on a "
                          f"Jetson, librealsense built with its Python bindings): {exc}") from exc
    return rs


def _angle_deg(R: np.ndarray) -> float:
    """The rotation angle of a 3×3 rotation matrix (deg)."""
    return math.degrees(math.acos(max(-1.0, min(1.0, (float(np.trace(R)) - 1.0) / 2.0))))


def open_realsense(spec: str, config) -> "RealSenseSource":
    """``realsense`` (the only device, or ``runtime.realsense.serial``), ``realsense:SERIAL`` or
    ``realsense:FILE`` (a librealsense recording, ``.db3`` / ``.bag``, played back in real time)."""
    arg = spec[len("realsense"):].lstrip(":")
    if arg and (arg.endswith((".db3", ".bag")) or "/" in arg):
        return RealSenseSource(config, file=arg, realtime=True)
    return RealSenseSource(config, serial=arg or config.runtime.realsense.serial)


class RealSenseSource:
    """A RealSense device or recording as the runtime's camera + IMU source (module docstring). ``realtime``: a
    recording is played at its own pace (False: as fast as it is read, every frame, for tests)."""

    def __init__(self, config, serial: str = "", file=None, realtime: bool = True) -> None:
        rs = _rs()
        from nova.config import NovaConfig

        if not isinstance(config, NovaConfig):
            raise TypeError(f"config must be a nova.config.NovaConfig, got {type(config).__name__}")
        self.rs = rs
        self.config = config
        self.settings = config.runtime.realsense
        cam = config.camera
        if cam.rate_hz not in (30.0, 60.0):
            raise ValueError(f"camera.rate_hz must be 30 or 60 Hz for a RealSense D455, got {cam.rate_hz}")
        self._ctx = rs.context()
        self.file = None if file is None else Path(file)
        if self.file is not None:
            if not self.file.is_file():
                raise ValueError(f"RealSense recording {self.file}: no such file")
            try:
                self.device = self._ctx.load_device(str(self.file))
            except RuntimeError as exc:
                raise ValueError(f"RealSense recording {self.file}: librealsense cannot read it ({exc})") from exc
            self.playback = self.device.as_playback()
            self.playback.set_real_time(bool(realtime))
        else:
            devices = list(self._ctx.query_devices())
            if serial:
                devices = [d for d in devices if d.get_info(rs.camera_info.serial_number) == serial]
            if len(devices) != 1:
                what = f"with serial {serial!r}" if serial else "connected"
                raise ValueError(f"RealSense: {len(devices)} devices {what}; expected exactly one (give its serial: "
                                 "--camera realsense:SERIAL or runtime.realsense.serial)")
            self.device = devices[0]
            self.playback = None
        self.profiles, self.sensors = self._select_profiles()
        self.depth_scale_m = self._depth_scale()
        self.intrinsics = self._check_intrinsics()
        self._check_extrinsics()
        self.imu_rate_hz = float(self.profiles["gyro"].fps())
        if abs(self.imu_rate_hz - config.imu.rate_hz) > 1e-6:
            raise ValueError(f"RealSense gyroscope streams at {self.imu_rate_hz:g} Hz; imu.rate_hz is "
                             f"{config.imu.rate_hz:g} Hz (the merged IMU samples come at the gyroscope's rate)")
        self.R_BC = rotation_matrix(config.extrinsics.q_BC)
        info = rs.camera_info
        name = self.device.get_info(info.name) if self.device.supports(info.name) else "RealSense"
        self.hello: Dict[str, Any] = {
            "source": "realsense", "name": name, "file": None if self.file is None else str(self.file),
            "serial": self.device.get_info(info.serial_number) if self.device.supports(info.serial_number) else "",
            "width": cam.width, "height": cam.height, "rate_hz": cam.rate_hz, "imu_rate_hz": self.imu_rate_hz,
            "depth_scale_m": self.depth_scale_m, "intrinsics": dict(self.intrinsics),
            "config_updates": {"camera": dict(self.intrinsics)}}
        self.on_imu: Optional[Callable[[ImuSample], None]] = None
        self.ended = threading.Event()
        self.frames_received = 0
        self.frames_dropped = 0
        self.frames_dropped_device = {"depth": 0, "color": 0}
        self.frames_unpaired = 0
        self.imu_samples = 0
        self.imu_dropped = 0
        """Gyroscope samples without accelerometer samples around them (the first ones of a stream)."""
        self._deliver_lock = threading.Lock()
        self.last_frame_wall_s: Optional[float] = None
        self.errors: List[str] = []
        self._cv = threading.Condition()
        self._frame: Optional[Tuple[CameraFrame, float]] = None
        self._pair_lock = threading.Lock()
        self._depth_q: deque = deque()
        self._color_q: deque = deque()
        self._last_number: Dict[str, int] = {}
        self._domain: Optional[Any] = None
        self._imu_lock = threading.Lock()
        self._accel: deque = deque(maxlen=4)  # (t, accel_C)
        self._gyro: deque = deque()  # (t, gyro_C) waiting for an accelerometer sample at or after t
        self._t_imu_last = -math.inf
        self._align = rs.align(rs.stream.color)
        self._compose_q = rs.frame_queue(4, keep_frames=True)
        self._pending_pair: Optional[Tuple[Any, Any]] = None
        self._composer = rs.processing_block(self._compose)
        self._composer.start(self._compose_q)
        self._started = False
        self._watch: Optional[threading.Thread] = None

    # ---- opening ----------------------------------------------------------------------------------------------
    def _select_profiles(self):
        rs, cam = self.rs, self.config.camera
        found: Dict[str, List[Tuple[Any, Any]]] = {k: [] for k in _STREAMS}
        for sensor in self.device.query_sensors():
            for p in sensor.get_stream_profiles():
                name = p.stream_type().name
                if name in found:
                    found[name].append((sensor, p))
        missing = [k for k in _STREAMS if not found[k]]
        where = f"recording {self.file}" if self.file is not None else "device"
        if missing:
            raise ValueError(f"RealSense {where} has no {', '.join(missing)} stream (NOVA needs depth, color, gyro "
                             "and accel)")
        want_fmt = {"depth": rs.format.z16, "color": rs.format.rgb8}
        chosen: Dict[str, Any] = {}
        sensors: Dict[str, Any] = {}
        for k in ("depth", "color"):
            ok = [(s, p) for s, p in found[k] if p.format() == want_fmt[k] and abs(p.fps() - cam.rate_hz) < 1e-6
                  and p.as_video_stream_profile().width() == cam.width
                  and p.as_video_stream_profile().height() == cam.height]
            if not ok:
                have = sorted({f"{p.as_video_stream_profile().width()}x{p.as_video_stream_profile().height()} "
                               f"{p.format().name} {p.fps()} Hz" for _, p in found[k]})
                raise ValueError(f"RealSense {where}: no {k} stream {cam.width}x{cam.height} "
                                 f"{want_fmt[k].name} at {cam.rate_hz:g} Hz (camera.width/height/rate_hz); it has "
                                 f"{', '.join(have)}")
            sensors[k], chosen[k] = ok[0]
        for k in ("gyro", "accel"):
            # the configured IMU rate for the gyroscope when offered, else the fastest; the fastest accelerometer
            opts = sorted(found[k], key=lambda sp: (abs(sp[1].fps() - self.config.imu.rate_hz) > 1e-6
                                                    if k == "gyro" else 0, -sp[1].fps()))
            sensors[k], chosen[k] = opts[0]
        return chosen, sensors

    def _depth_scale(self) -> float:
        s = self.sensors["depth"]
        try:
            return float(s.as_depth_sensor().get_depth_scale())
        except RuntimeError:
            return float(s.get_option(self.rs.option.depth_units))

    def _check_intrinsics(self) -> Dict[str, float]:
        i = self.profiles["color"].as_video_stream_profile().get_intrinsics()
        dev = {"fx": float(i.fx), "fy": float(i.fy), "cx": float(i.ppx), "cy": float(i.ppy)}
        cam = self.config.camera
        diff = {k: v - getattr(cam, k) for k, v in dev.items()}
        if max(abs(d) for d in diff.values()) > self.settings.intrinsics_tolerance_px:
            _log.warning("RealSense colour intrinsics differ from the configured camera (device %s, configured %s); "
                         "the device's are used", {k: round(v, 3) for k, v in dev.items()},
                         {k: getattr(cam, k) for k in dev})
        if any(abs(c) > 1e-9 for c in i.coeffs):
            _log.warning("RealSense colour stream has distortion coefficients %s; NOVA's camera model is a pinhole "
                         "(they are ignored)", list(i.coeffs))
        return dev

    def _check_extrinsics(self) -> None:
        tol = self.settings.extrinsics_tolerance_deg
        color = self.profiles["color"]
        for k in ("depth", "gyro", "accel"):
            try:
                e = self.profiles[k].get_extrinsics_to(color)
            except RuntimeError as exc:
                if self.file is not None and k != "depth":
                    # librealsense 2.59's rosbag2 recorder writes the video streams' extrinsics only
                    _log.warning("RealSense recording %s carries no %s → color extrinsics; the IMU's axes are taken "
                                 "to be the colour camera's", self.file, k)
                    continue
                raise ValueError(f"RealSense: no extrinsics {k} → color on the device ({exc})") from exc
            R = np.asarray(e.rotation, dtype=float).reshape(3, 3)  # column-major in librealsense: R.T, same angle
            ang = _angle_deg(R)
            if not ang <= tol:
                raise ValueError(f"RealSense extrinsics {k} → color rotate by {ang:.2f}° (rotation "
                                 f"{np.round(R.T, 4).tolist()}); NOVA takes the depth and IMU axes to be the colour "
                                 f"camera's (within runtime.realsense.extrinsics_tolerance_deg = {tol}°)")

    # ---- lifetime ---------------------------------------------------------------------------------------------
    def connect(self) -> "RealSenseSource":
        return self

    def start(self) -> "RealSenseSource":
        if self._started:
            return self
        rs = self.rs
        if self.playback is None and self.settings.preset != "keep":
            depth = self.sensors["depth"]
            if depth.supports(rs.option.visual_preset):
                preset = {"high_accuracy": rs.rs400_visual_preset.high_accuracy,
                          "default": rs.rs400_visual_preset.default}[self.settings.preset]
                depth.set_option(rs.option.visual_preset, float(preset))
        by_sensor: Dict[int, List[Any]] = {}
        keys: Dict[int, Any] = {}
        for k in _STREAMS:
            s = self.sensors[k]
            key = id(s)  # gyro and accel come from one sensor object (_select_profiles)
            keys[key] = s
            by_sensor.setdefault(key, []).append(self.profiles[k])
        self._opened = []
        if self.playback is not None:
            self.playback.pause()  # a recording starts playing with its first sensor: hold it until all are started
        for key, profs in by_sensor.items():
            s = keys[key]
            s.open(profs if len(profs) > 1 else profs[0])
            s.start(self._on_frame)
            self._opened.append(s)
        self._started = True
        if self.playback is not None:
            self.playback.resume()
            self._watch = threading.Thread(target=self._watch_playback, name="nova-realsense-playback", daemon=True)
            self._watch.start()
        return self

    def _watch_playback(self) -> None:
        while not self.ended.is_set():
            if self.playback.current_status() == self.rs.playback_status.stopped:
                time.sleep(0.1)  # the sensors' last callbacks
                self._flush_pairs()
                self._end()
                return
            time.sleep(0.02)

    def _end(self) -> None:
        self.ended.set()
        with self._cv:
            self._cv.notify_all()

    def close(self) -> None:
        for s in getattr(self, "_opened", []):
            try:
                s.stop()
                s.close()
            except RuntimeError:
                pass
        self._opened = []
        self._end()

    def latest_frame(self, timeout_s: float) -> Optional[Tuple[CameraFrame, float]]:
        """(the newest unread frame, time.monotonic() of its arrival), waiting up to timeout_s; None on timeout."""
        with self._cv:
            if self._frame is None:
                self._cv.wait(timeout_s)
            frame, self._frame = self._frame, None
            return frame

    def send_telemetry(self, header: Dict[str, Any]) -> None:
        """A camera has no ground station: telemetry goes nowhere (the run log keeps it)."""

    def stats(self) -> Dict[str, Any]:
        return {"frames_received": self.frames_received, "frames_dropped": self.frames_dropped,
                "frames_dropped_device": dict(self.frames_dropped_device), "frames_unpaired": self.frames_unpaired,
                "imu_samples": self.imu_samples, "imu_dropped": self.imu_dropped, "errors": self.errors[:10]}

    # ---- librealsense's callbacks -----------------------------------------------------------------------------
    def _on_frame(self, f) -> None:
        try:
            kind = f.profile.stream_type().name
            domain = f.get_frame_timestamp_domain()
            if self._domain is None:
                self._domain = domain
            elif domain != self._domain:
                raise ValueError(f"{kind} timestamps in {domain.name}, the others in {self._domain.name}")
            t = f.get_timestamp() / 1000.0
            if kind in ("gyro", "accel"):
                m = f.as_motion_frame().get_motion_data()
                self._on_motion(kind, t, np.array([m.x, m.y, m.z], dtype=float))
                return
            n = int(f.get_frame_number())
            last = self._last_number.get(kind)
            if last is not None and n > last + 1:
                self.frames_dropped_device[kind] += n - last - 1
            self._last_number[kind] = n
            f.keep()
            with self._pair_lock:
                (self._depth_q if kind == "depth" else self._color_q).append((t, f))
                pairs = self._pairs()
            for pair in pairs:
                self._deliver(*pair)
        except Exception as exc:  # a callback must not throw into librealsense
            if len(self.errors) < 100:
                self.errors.append(repr(exc))
            _log.error("RealSense callback: %r", exc)

    def _on_motion(self, kind: str, t: float, v_C: np.ndarray) -> None:
        out: List[ImuSample] = []
        with self._imu_lock:
            if kind == "accel":
                self._accel.append((t, v_C))
            else:
                self._gyro.append((t, v_C))
            while self._gyro and len(self._accel) >= 1:
                tg, g = self._gyro[0]
                a = self._accel_at(tg)
                if a is None:
                    break
                self._gyro.popleft()
                if a is False or tg <= self._t_imu_last:
                    continue  # before the first accelerometer sample, or not after the last sample
                self._t_imu_last = tg
                out.append(ImuSample(t=tg, accel_B=self.R_BC @ a, gyro_B=self.R_BC @ g))
        for s in out:
            self.imu_samples += 1
            if self.on_imu is not None:
                self.on_imu(s)

    def _accel_at(self, t: float):
        """The accelerometer at t, interpolated between its samples around t; None: wait for a later sample;
        False: t is before the samples kept (the stream's start, or a gyroscope sample late by > 3 periods)."""
        acc = self._accel
        if t < acc[0][0]:
            self.imu_dropped += 1
            return False
        for (t0, a0), (t1, a1) in zip(list(acc)[:-1], list(acc)[1:]):
            if t0 <= t <= t1:
                return a0 + (a1 - a0) * ((t - t0) / (t1 - t0)) if t1 > t0 else a1
        return acc[-1][1] if t == acc[-1][0] else None

    def _pairs(self) -> List[Tuple[Any, Any]]:
        """Depth frames matched to a colour frame of the same capture (with the pair lock held)."""
        tol = self.settings.pair_tolerance_s
        out = []
        dq, cq = self._depth_q, self._color_q
        while dq and cq:
            td, d = dq[0]
            tc, c = cq[0]
            if abs(td - tc) <= tol:
                dq.popleft()
                cq.popleft()
                out.append((d, c))
            elif tc < td:
                cq.popleft()  # a colour frame without depth
            else:
                dq.popleft()
                self.frames_unpaired += 1
        while len(dq) > 2:  # colour frames stopped coming
            dq.popleft()
            self.frames_unpaired += 1
        return out

    def _flush_pairs(self) -> None:
        with self._pair_lock:
            self.frames_unpaired += len(self._depth_q)
            self._depth_q.clear()
            self._color_q.clear()

    def _compose(self, f, src) -> None:
        d, c = self._pending_pair
        src.frame_ready(src.allocate_composite_frame([d, c]))

    def _deliver(self, depth, color) -> None:
        with self._deliver_lock:  # the depth and the colour sensor call back on their own threads
            self._pending_pair = (depth, color)
            self._composer.invoke(depth)  # → _compose: the pair as one frameset, which rs.align takes
            fs = self._compose_q.wait_for_frame(1000).as_frameset()
            aligned = self._align.process(fs)
            d = aligned.get_depth_frame()
            c = aligned.get_color_frame()
            z16 = np.asanyarray(d.get_data())
            depth_m = z16.astype(np.float32) * np.float32(self.depth_scale_m)
            rgb = np.array(np.asanyarray(c.get_data()), dtype=np.uint8)
        frame = CameraFrame(t=depth.get_timestamp() / 1000.0, rgb=rgb, depth_m=depth_m)
        with self._cv:
            if self._frame is not None:
                self.frames_dropped += 1
            self.last_frame_wall_s = time.monotonic()
            self._frame = (frame, self.last_frame_wall_s)
            self.frames_received += 1
            self._cv.notify_all()
