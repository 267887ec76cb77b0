"""A camera + IMU stream over a local TCP socket: what ``nova sitl``'s camera server sends and ``nova run --camera
sitl`` reads, as a RealSense would over USB.

Each message is a 4-byte big-endian header length, a JSON header, then the raw bytes of the header's arrays
(``arrays``: name, dtype, shape, in order). Server → client:

* ``hello``: the camera (``width``, ``height``, ``rate_hz``), the IMU rate, the scenario, ``fc_time``
  ("sensor_clock" when the flight controller's ``time_boot_ms`` is this stream's clock, as in a lockstep SITL) and
  the mission's configuration changes (``config_updates``: d_safe, vertical offset, a tilted camera's extrinsics, as the mission
  file of a real flight would give them);
* ``imu``: ``t`` (s, the camera's clock), ``accel_B``, ``gyro_B``;
* ``frame``: ``t`` (capture time, s), ``depth_m`` (float32, 0 = invalid), ``rgb`` (uint8, rendered mode only)
  and, from a simulator, ``sim_depth_m`` and ``sim_seg`` with ``illumination``: the input of the *simulated*
  detector and mono-depth backends (:class:`nova.sensors.SimTruth`), as in ``nova sim``;
* ``end``: the server stops.

Client → server (telemetry the simulator scores the mission with, as a ground station would log it): ``report``
(a processed frame: ``t``, ``accepted``, ``box``) and ``status`` (a control tick: ``t``, ``acquired``,
``t_acquired``, ``stale``, ``action``).
"""

from __future__ import annotations

import json
import logging
import socket
import struct
import threading
import time
from collections import deque
from typing import Any, Callable, Dict, List, Optional, Tuple

import numpy as np

from nova.sensors import CameraFrame, ImuSample, SimTruth

__all__ = ["CameraStreamClient", "CameraStreamServer", "parse_stream_address", "recv_message", "send_message"]

_log = logging.getLogger(__name__)
_LEN = struct.Struct(">I")
_MAX_HEADER = 1 << 20


def parse_stream_address(address: str) -> Tuple[str, int]:
    """``HOST:PORT`` → (host, port); ValueError naming what was wrong."""
    if not isinstance(address, str):
        raise TypeError(f"camera stream address must be a str, got {type(address).__name__}")
    host, sep, port = address.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 <= int(port) <= 65535:
        raise ValueError(f"camera stream address {address!r} must be HOST:PORT, e.g. 127.0.0.1:14600")
    return host, int(port)


def send_message(sock: socket.socket, header: Dict[str, Any], arrays: Tuple[Tuple[str, np.ndarray], ...] = ()) -> None:
    """One message: header (JSON) + arrays (C-contiguous, sent without a copy)."""
    bufs = []
    meta = []
    for name, a in arrays:
        a = np.ascontiguousarray(a)
        meta.append([name, a.dtype.str, list(a.shape)])
        bufs.append(memoryview(a).cast("B"))
    head = json.dumps(dict(header, arrays=meta)).encode()
    sock.sendall(_LEN.pack(len(head)) + head)
    for b in bufs:
        sock.sendall(b)


def _recv_exact(sock: socket.socket, n: int) -> Optional[bytearray]:
    buf = bytearray(n)
    view = memoryview(buf)
    got = 0
    while got < n:
        k = sock.recv_into(view[got:], n - got)
        if k == 0:
            return None
        got += k
    return buf


def recv_message(sock: socket.socket) -> Optional[Tuple[Dict[str, Any], Dict[str, np.ndarray]]]:
    """(header, arrays) of the next message; None when the peer closed the stream."""
    raw = _recv_exact(sock, _LEN.size)
    if raw is None:
        return None
    (n,) = _LEN.unpack(raw)
    if n > _MAX_HEADER:
        raise ValueError(f"camera stream: a {n}-byte header is not a NOVA camera stream (limit {_MAX_HEADER})")
    head = _recv_exact(sock, n)
    if head is None:
        return None
    header = json.loads(head.decode())
    arrays = {}
    for name, dtype, shape in header.pop("arrays", []):
        dt = np.dtype(dtype)
        size = int(np.prod(shape)) * dt.itemsize
        data = _recv_exact(sock, size)
        if data is None:
            return None
        arrays[name] = np.frombuffer(data, dtype=dt).reshape(shape)
    return header, arrays


class CameraStreamServer:
    """The server side (``nova sitl``): one client at a time. :meth:`send_imu` and :meth:`send_frame` queue; a
    sender thread writes, IMU samples in order, frames newest-first (an unsent older frame is dropped and counted,
    as a camera's driver would). Telemetry from the client goes to ``on_telemetry(header)``."""

    def __init__(self, bind: Tuple[str, int] = ("127.0.0.1", 0), hello: Optional[Dict[str, Any]] = None,
                 on_telemetry: Optional[Callable[[Dict[str, Any]], None]] = None) -> None:
        self._listen = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self._listen.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            self._listen.bind(bind)
        except OSError as exc:
            self._listen.close()
            raise ValueError(f"camera server: cannot bind {bind[0]}:{bind[1]} ({exc})") from exc
        self._listen.listen(1)
        self.hello = dict(hello or {})
        self._on_telemetry = on_telemetry
        self._conn: Optional[socket.socket] = None
        self._cv = threading.Condition()
        self._imu: deque = deque()
        self._frame: Optional[Tuple[Dict[str, Any], tuple]] = None
        self._stop = False
        self._threads: List[threading.Thread] = []
        self.frames_dropped = 0
        self.frames_sent = 0
        self.connected = threading.Event()

    @property
    def address(self) -> Tuple[str, int]:
        return self._listen.getsockname()

    def start(self) -> "CameraStreamServer":
        t = threading.Thread(target=self._serve, name="nova-camera-server", daemon=True)
        t.start()
        self._threads.append(t)
        return self

    def wait_for_client(self, timeout_s: float) -> bool:
        return self.connected.wait(timeout_s)

    def send_imu(self, sample: ImuSample) -> None:
        with self._cv:
            if self._conn is None:
                return
            self._imu.append({"type": "imu", "t": float(sample.t), "accel_B": [float(c) for c in sample.accel_B],
                              "gyro_B": [float(c) for c in sample.gyro_B]})
            self._cv.notify()

    def send_frame(self, frame: CameraFrame) -> None:
        header: Dict[str, Any] = {"type": "frame", "t": float(frame.t)}
        arrays = [("depth_m", np.asarray(frame.depth_m, dtype=np.float32))]
        if frame.rgb is not None:
            arrays.append(("rgb", np.asarray(frame.rgb, dtype=np.uint8)))
        if frame.sim_truth is not None:
            header["illumination"] = float(frame.sim_truth.illumination)
            arrays += [("sim_depth_m", np.asarray(frame.sim_truth.depth_m, dtype=np.float32)),
                       ("sim_seg", np.asarray(frame.sim_truth.seg, dtype=np.int32))]
        with self._cv:
            if self._conn is None:
                return
            if self._frame is not None:
                self.frames_dropped += 1
            self._frame = (header, tuple(arrays))
            self._cv.notify()

    def close(self) -> None:
        """Stop serving: the client sees the stream end (``end``, then the socket closes)."""
        with self._cv:
            self._stop = True
            self._cv.notify_all()
        for t in self._threads:
            t.join(timeout=2.0)
        self._listen.close()

    def _serve(self) -> None:
        self._listen.settimeout(0.1)
        while not self._stop:
            try:
                conn, _ = self._listen.accept()
            except socket.timeout:
                continue
            except OSError:
                return
            conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            try:
                send_message(conn, dict(self.hello, type="hello"))
            except OSError:
                conn.close()
                continue
            with self._cv:
                self._conn = conn
            self.connected.set()
            rx = threading.Thread(target=self._receive, args=(conn,), name="nova-camera-server-rx", daemon=True)
            rx.start()
            self._send_loop(conn)
            rx.join(timeout=2.0)
            return  # one client per run

    def _send_loop(self, conn: socket.socket) -> None:
        try:
            while True:
                with self._cv:
                    while not self._stop and not self._imu and self._frame is None:
                        self._cv.wait(0.1)
                    if self._stop:
                        break
                    imu = list(self._imu)
                    self._imu.clear()
                    frame, self._frame = self._frame, None
                for h in imu:
                    send_message(conn, h)
                if frame is not None:
                    send_message(conn, frame[0], frame[1])
                    self.frames_sent += 1
            send_message(conn, {"type": "end"})
        except OSError:
            pass  # the client went away
        finally:
            with self._cv:
                self._conn = None
            try:
                conn.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass
            conn.close()

    def _receive(self, conn: socket.socket) -> None:
        while True:
            try:
                msg = recv_message(conn)
            except (OSError, ValueError):
                return
            if msg is None:
                return
            if self._on_telemetry is not None:
                try:
                    self._on_telemetry(msg[0])
                except Exception:  # the server must survive its simulator's callback
                    _log.exception("on_telemetry raised")


class CameraStreamClient:
    """The client side (``nova run --camera sitl:HOST:PORT``): a reader thread calls ``on_imu(ImuSample)`` for every
    sample as it arrives and keeps only the newest frame (:meth:`latest_frame`; older unread ones are counted in
    ``frames_dropped``). ``hello`` is the server's first message. Connection errors are ValueErrors naming the
    address."""

    def __init__(self, address: str, timeout_s: float = 5.0) -> None:
        self.host, self.port = parse_stream_address(address)
        self.timeout_s = float(timeout_s)
        self._sock: Optional[socket.socket] = None
        self._send_lock = threading.Lock()
        self._cv = threading.Condition()
        self._frame: Optional[Tuple[CameraFrame, float]] = None
        self._thread: Optional[threading.Thread] = None
        self.on_imu: Optional[Callable[[ImuSample], None]] = None
        self.hello: Dict[str, Any] = {}
        self.ended = threading.Event()
        self.frames_received = 0
        self.frames_dropped = 0
        self.last_frame_wall_s: Optional[float] = None
        """time.monotonic() when the newest frame arrived."""

    def connect(self) -> "CameraStreamClient":
        end = time.monotonic() + self.timeout_s
        last_exc: Optional[Exception] = None
        while time.monotonic() < end:
            try:
                sock = socket.create_connection((self.host, self.port), timeout=max(0.1, end - time.monotonic()))
                break
            except OSError as exc:
                last_exc = exc
                time.sleep(0.1)
        else:
            raise ValueError(f"camera stream {self.host}:{self.port}: no camera server answered within "
                             f"{self.timeout_s} s ({last_exc}); start `nova sitl` first")
        sock.settimeout(self.timeout_s)
        msg = recv_message(sock)
        if msg is None or msg[0].get("type") != "hello":
            sock.close()
            raise ValueError(f"camera stream {self.host}:{self.port}: the server did not say hello; not a NOVA "
                             "camera server")
        sock.settimeout(None)
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.hello = msg[0]
        self._sock = sock
        return self

    def start(self) -> "CameraStreamClient":
        if self._sock is None:
            self.connect()
        self._thread = threading.Thread(target=self._read_loop, name="nova-camera-rx", daemon=True)
        self._thread.start()
        return self

    def latest_frame(self, timeout_s: float) -> Optional[Tuple[CameraFrame, float]]:
        """(the newest unread frame, time.monotonic() of its arrival), waiting up to timeout_s for one; None on
        timeout or at the end."""
        with self._cv:
            if self._frame is None:
                self._cv.wait(timeout_s)
            frame, self._frame = self._frame, None
            return frame

    def send_telemetry(self, header: Dict[str, Any]) -> None:
        """A report / status message to the server (dropped silently when the stream is gone)."""
        if self._sock is None:
            return
        try:
            with self._send_lock:
                send_message(self._sock, header)
        except OSError:
            pass

    def close(self) -> None:
        if self._sock is not None:
            try:
                self._sock.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass
            self._sock.close()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        self.ended.set()

    def _read_loop(self) -> None:
        try:
            while True:
                msg = recv_message(self._sock)
                if msg is None or msg[0].get("type") == "end":
                    break
                header, arrays = msg
                kind = header.get("type")
                if kind == "imu":
                    if self.on_imu is not None:
                        self.on_imu(ImuSample(t=float(header["t"]), accel_B=np.asarray(header["accel_B"], float),
                                              gyro_B=np.asarray(header["gyro_B"], float)))
                elif kind == "frame":
                    truth = None
                    if "sim_seg" in arrays:
                        truth = SimTruth(depth_m=arrays["sim_depth_m"], seg=arrays["sim_seg"],
                                         illumination=float(header.get("illumination", 1.0)))
                    frame = CameraFrame(t=float(header["t"]), rgb=arrays.get("rgb"), depth_m=arrays["depth_m"],
                                        sim_truth=truth)
                    with self._cv:
                        if self._frame is not None:
                            self.frames_dropped += 1
                        self.last_frame_wall_s = time.monotonic()
                        self._frame = (frame, self.last_frame_wall_s)
                        self.frames_received += 1
                        self._cv.notify_all()
        except (OSError, ValueError) as exc:
            _log.warning("camera stream ended: %s", exc)
        except Exception:  # the IMU callback raised: the runtime records it; the stream ends here
            _log.exception("camera stream reader failed")
        finally:
            self.ended.set()
            with self._cv:
                self._cv.notify_all()
