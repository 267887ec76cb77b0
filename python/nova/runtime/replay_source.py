"""``nova run --camera replay:LOG [--fc replay]``: a run log played back in real time as a camera source (and, with
``--fc replay``, as the flight controller's attitude), through the same runtime that flies a drone.

:class:`ReplaySource` has the interface of :class:`~nova.runtime.camera_stream.CameraStreamClient`: a reader thread
calls ``on_imu`` with every logged IMU sample at its logged time (sensor clock → wall clock from the first sample,
``speed`` × real time) and keeps only the newest logged frame. Its ``hello`` is the logged camera source's, with
the logged configuration as its ``config_updates``, so ``nova run`` builds the pipeline the log was made with.

:class:`ReplayLink` is a flight controller that is only a log: its attitude is the logged one, at its logged time
(``fc_time: sensor_clock``); it is always connected and on the ground, accepts arming, land and mode commands, and
records the setpoints it is given (``sent``). Nothing reaches a vehicle. Unlike :func:`nova.runtime.replay.replay`
the order of the inputs is the threads' of this run, so the commands are close to, not identical with, the log's.
"""

from __future__ import annotations

import threading
import time
from typing import Any, Callable, Dict, List, Optional, Tuple

import numpy as np

from nova.runtime.px4_offboard import FcAttitude, FcStatus
from nova.runtime.replay import RunLogReader
from nova.sensors import CameraFrame, ImuSample

__all__ = ["ReplayLink", "ReplaySource"]


class ReplaySource:
    """A run log as a real-time camera + IMU source (module docstring). ValueError for a log without frames."""

    def __init__(self, path, speed: float = 1.0) -> None:
        if not speed > 0:
            raise ValueError(f"replay speed must be > 0, got {speed}")
        self.log = RunLogReader(path)
        topics = self.log.topics
        if topics.get("/camera/depth", ("", 0))[1] == 0 or topics.get("/imu", ("", 0))[1] == 0:
            raise ValueError(f"run log {self.log.path}: no depth frames or no IMU samples to replay (runtime.log.depth "
                             "was off, or the run saw no sensor data)")
        self.speed = float(speed)
        src = dict(self.log.metadata.get("source", {}))
        src.pop("fc_time", None)  # the logged run's flight controller; --fc replay declares its own
        self.hello: Dict[str, Any] = dict(src, config_updates=self.log.metadata["config"], replay=str(self.log.path))
        inputs = self.log.inputs()
        self._imu = [r for _, topic, r in inputs if topic == "/imu"]
        self.attitudes: List[Tuple[float, np.ndarray]] = [(float(r["t"]), np.asarray(r["q_TB"], float))
                                                          for _, topic, r in inputs if topic == "/attitude"]
        self.t_first = float(self._imu[0]["t"])
        self.on_imu: Optional[Callable[[ImuSample], None]] = None
        self.ended = threading.Event()
        self.frames_received = 0
        self.frames_dropped = 0
        self.last_frame_wall_s: Optional[float] = None
        self._cv = threading.Condition()
        self._frame: Optional[Tuple[CameraFrame, float]] = None
        self._stop = threading.Event()
        self._thread: Optional[threading.Thread] = None
        self._wall0: Optional[float] = None
        self.telemetry: List[Dict[str, Any]] = []

    def connect(self) -> "ReplaySource":
        return self

    def sensor_time(self) -> Optional[float]:
        """The playback's sensor time now (s); None before :meth:`start`."""
        if self._wall0 is None:
            return None
        return self.t_first + (time.monotonic() - self._wall0) * self.speed

    def start(self) -> "ReplaySource":
        self._frames = self.log.frames()
        self._first = next(self._frames, None)  # the first chunk decoded before the clock starts
        self._wall0 = time.monotonic()
        self._thread = threading.Thread(target=self._play, name="nova-replay-source", daemon=True)
        self._thread.start()
        return self

    def latest_frame(self, timeout_s: float) -> Optional[Tuple[CameraFrame, float]]:
        with self._cv:
            if self._frame is None:
                self._cv.wait(timeout_s)
            frame, self._frame = self._frame, None
            return frame

    def send_telemetry(self, header: Dict[str, Any]) -> None:
        if len(self.telemetry) < 100_000:
            self.telemetry.append(header)

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        self.ended.set()
        with self._cv:
            self._cv.notify_all()

    def _wait_until(self, t: float) -> bool:
        delay = self._wall0 + (t - self.t_first) / self.speed - time.monotonic()
        return not (delay > 0 and self._stop.wait(delay))

    def _play(self) -> None:
        frames, nxt = self._frames, self._first
        try:
            for rec in self._imu:
                t = float(rec["t"])
                while nxt is not None and nxt[0] <= t:
                    if not self._wait_until(nxt[0]):
                        return
                    self._deliver(nxt[1])
                    nxt = next(frames, None)
                if not self._wait_until(t):
                    return
                if self.on_imu is not None:
                    self.on_imu(ImuSample(t=t, accel_B=np.asarray(rec["accel_B"], float),
                                          gyro_B=np.asarray(rec["gyro_B"], float)))
            while nxt is not None and not self._stop.is_set():
                if self._wait_until(nxt[0]):
                    self._deliver(nxt[1])
                nxt = next(frames, None)
        finally:
            self.ended.set()
            with self._cv:
                self._cv.notify_all()

    def _deliver(self, frame: CameraFrame) -> None:
        with self._cv:
            if self._frame is not None:
                self.frames_dropped += 1
            self.last_frame_wall_s = time.monotonic()
            self._frame = (frame, self.last_frame_wall_s)
            self.frames_received += 1
            self._cv.notify_all()


class _Settings:
    prestream_s = 0.0


class ReplayLink:
    """The log's attitude as a flight controller that flies nothing (module docstring)."""

    def __init__(self, source: ReplaySource) -> None:
        self.source = source
        self.settings = _Settings()
        self._armed = False
        self._mode = "POSCTL"
        self._setpoint = "idle"
        self._t0 = time.monotonic()
        self.sent: List[Tuple[float, str, Any]] = []
        """(time.monotonic(), kind, payload) of every setpoint and command given."""
        self.hover_thrust_N: Optional[float] = None  # the last set_hover_thrust
        self._k = 0

    def start(self) -> "ReplayLink":
        return self

    def close(self) -> None:
        pass

    @property
    def attitude(self) -> Optional[FcAttitude]:
        t_now = self.source.sensor_time()
        att = self.source.attitudes
        if t_now is None or not att:
            return None
        while self._k + 1 < len(att) and att[self._k + 1][0] <= t_now:
            self._k += 1
        t, q = att[self._k]
        if t > t_now:
            return None
        return FcAttitude(t_s=time.monotonic(), time_boot_ms=int(round(t * 1000)), q_WB=q, omega_B=np.zeros(3))

    @property
    def heartbeat_lost(self) -> bool:
        return False

    def status(self) -> FcStatus:
        armed = self._armed and not self.source.ended.is_set()  # the log is over: disarmed, the run ends
        return FcStatus(heartbeat_age_s=0.0, heartbeat_lost=False, armed=armed, mode=self._mode,
                        landed_state="in_air" if armed else "on_ground", setpoint=self._setpoint,
                        stream_s=time.monotonic() - self._t0,
                        attitude=self.attitude)

    def _record(self, kind: str, payload: Any = None) -> None:
        if len(self.sent) < 1_000_000:
            self.sent.append((time.monotonic(), kind, payload))

    def send_rates(self, body_rates_B, thrust_N: float) -> None:
        self._setpoint = "rates"
        self._record("rates", ([float(c) for c in body_rates_B], float(thrust_N)))

    def hold(self, accel_W=None, thrust_scale: float = 1.0) -> None:
        if accel_W is None and thrust_scale == 1.0:
            self._setpoint = "hold"
            self._record("hold")
        else:
            self._setpoint = "hold (brake)"
            self._record("hold (brake)", (None if accel_W is None else [float(c) for c in accel_W],
                                          float(thrust_scale)))

    def set_hover_thrust(self, hover_N) -> None:
        """The hold's thrust (N) a flight controller would be given (Px4Offboard.set_hover_thrust); kept, not
        recorded: replay compares the commands."""
        self.hover_thrust_N = None if hover_N is None else float(hover_N)

    def idle(self) -> None:
        self._setpoint = "idle"
        self._record("idle")

    def arm(self, confirm: Callable[[str], bool]) -> None:
        from nova.runtime.px4_offboard import FlightControllerRefused

        if not confirm("Arm the replayed log's flight controller (nothing flies)? "):
            raise FlightControllerRefused("arming refused: not confirmed; nothing was sent")
        self._armed, self._mode = True, "OFFBOARD"
        self._record("arm")

    def land(self) -> None:
        self._mode = "LAND"
        self._record("land")

    def set_mode(self, mode: str) -> None:
        self._mode = mode
        self._record("mode", mode)

    def disarm(self, force: bool = False) -> None:
        self._armed = False
        self._record("disarm")
