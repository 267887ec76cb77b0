"""The run log of ``nova run --log DIR``: one MCAP file (``DIR/run.mcap``) that Foxglove opens without a plugin, and
that ``nova replay`` re-runs the pipeline on.

Writing: :class:`RunLog`'s methods are called by the runtime at the pipeline's call sites, under its lock, and only
enqueue references (no encoding, no copy, never a wait); one writer thread encodes (JPEG, protobuf, JSON) and
writes with foxglove-sdk's MCAP writer (zstd chunks). The queue is bounded by the bytes of the images in it
(``runtime.log.queue_mb``); an item that does not fit is dropped and counted per topic (:meth:`RunLog.stats`,
and the ``nova.log.stats`` metadata record written at the end). Small records (IMU, attitude, commands, ...) are
bounded by count (:data:`MAX_SMALL_ITEMS`).

Channels (frames: ``T`` the target frame, ``B`` body FLU, ``camera_C`` the camera's optical frame; log time = the
sensor clock in ns, the clock the pipeline runs on). Foxglove's own schemas (protobuf, from foxglove-sdk) where one
fits, JSON schemas (``nova.*``) otherwise:

====================================  ===========================  ==================================================
topic                                 schema                       what
====================================  ===========================  ==================================================
``/imu``                              nova.Imu (JSON)              every IMU sample the pipeline took (seq, t, accel_B, gyro_B)
``/attitude``                         nova.Attitude (JSON)         every flight-controller attitude it took (seq, t, q_TB)
``/camera/frame``                     nova.Frame (JSON)            every processed frame (seq, t, size, illumination)
``/camera/depth``                     foxglove.RawImage            its stereo depth, 32FC1 metres (0 invalid)
``/camera/rgb``                       foxglove.CompressedImage     its colour image, JPEG (``rgb: raw``: RawImage rgb8)
``/camera/calibration``               foxglove.CameraCalibration   the pinhole intrinsics the pipeline uses
``/sim/truth/depth``, ``/sim/truth/seg``  foxglove.RawImage        a simulator frame's truth (32FC1, 16UC1 labels)
``/perception/report``                nova.FrameReport (JSON)      detections (box, score), crop, chosen box, target depth, accepted, reason
``/perception/annotations``           foxglove.ImageAnnotations    the crop (blue), detections (yellow), chosen (green)
``/perception/obstacles``             foxglove.PointCloud          the frame's obstacle points in T
``/control/command``                  nova.Command (JSON)          each control tick: the pipeline's command and the failsafe's action
``/control/plan``                     foxglove.PosesInFrame        the NMPC's planned positions in T
``/estimate/ukf``                     nova.UkfState (JSON)         state, biases, 18×18 covariance (tangent order), σ
``/estimate/pose``                    foxglove.PoseInFrame         the drone in T (UKF)
``/failsafe``                         foxglove.Log                 each change of the failsafe's action, with its reason
====================================  ===========================  ==================================================

``seq`` numbers the pipeline's inputs (``/imu``, ``/attitude``, ``/camera/frame``, ``/control/command``) in the order
the pipeline took them: replaying them in that order is replaying the run (:mod:`nova.runtime.replay`). Metadata
record ``nova``: the resolved configuration, the camera source's description (``source``), the log settings.
"""

from __future__ import annotations

import json
import logging
import threading
import time
from collections import deque
from pathlib import Path
from typing import Any, Dict, Optional, Tuple

import numpy as np

__all__ = ["ControllerTap", "MAX_SMALL_ITEMS", "RunLog", "TOPICS", "ns", "write_trace_log"]

_log = logging.getLogger(__name__)

MAX_SMALL_ITEMS = 100_000
"""Bound of the queue's small records (IMU, attitude, commands, reports): about 8 minutes of the writer stalled."""

TOPICS = ("/imu", "/attitude", "/camera/frame", "/camera/depth", "/camera/rgb", "/camera/calibration",
          "/sim/truth/depth", "/sim/truth/seg", "/perception/report", "/perception/annotations",
          "/perception/obstacles", "/control/command", "/control/plan", "/estimate/ukf", "/estimate/pose", "/failsafe")

_VEC3 = {"type": "array", "items": {"type": "number"}, "minItems": 3, "maxItems": 3}
_QUAT = {"type": "array", "items": {"type": "number"}, "minItems": 4, "maxItems": 4,
         "description": "[w, x, y, z], Hamilton"}
_TIME = {"type": "object", "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}},
         "description": "the sensor clock (Foxglove's plots use it)"}


def _schema(title: str, props: Dict[str, Any]) -> Dict[str, Any]:
    return {"title": title, "type": "object", "properties": dict(props, timestamp=_TIME)}


JSON_SCHEMAS: Dict[str, Tuple[str, Dict[str, Any]]] = {
    "/imu": ("nova.Imu", _schema("nova.Imu", {
        "seq": {"type": "integer"}, "t": {"type": "number", "description": "s, sensor clock"},
        "accel_B": dict(_VEC3, description="specific force, m/s², FLU"),
        "gyro_B": dict(_VEC3, description="angular rate, rad/s, FLU")})),
    "/attitude": ("nova.Attitude", _schema("nova.Attitude", {
        "seq": {"type": "integer"}, "t": {"type": "number"}, "q_TB": _QUAT})),
    "/camera/frame": ("nova.Frame", _schema("nova.Frame", {
        "seq": {"type": "integer"}, "t": {"type": "number", "description": "capture time, s"},
        "width": {"type": "integer"}, "height": {"type": "integer"}, "rgb": {"type": "boolean"},
        "sim_truth": {"type": "boolean"}, "illumination": {"type": "number"}})),
    "/perception/report": ("nova.FrameReport", _schema("nova.FrameReport", {
        "t": {"type": "number"}, "crop": {"type": "array", "description": "x0, y0, w, h px"},
        "detections": {"type": "array", "items": {"type": "object", "properties": {
            "box": {"type": "array", "description": "cx, cy, w, h px"}, "score": {"type": "number"}}}},
        "chosen": {"type": ["array", "null"]}, "target_depth_m": {"type": ["number", "null"]},
        "p_T_measured": {"type": ["array", "null"]}, "accepted": {"type": "boolean"},
        "reason": {"type": "string"}, "odometry": {"type": "string"}, "n_obstacles": {"type": "integer"},
        "v_W_est": {"type": ["array", "null"]}})),
    "/control/command": ("nova.Command", _schema("nova.Command", {
        "seq": {"type": "integer"}, "t": {"type": "number"}, "thrust_N": {"type": "number"},
        "thrust_normalized": {"type": "number"}, "body_rates_B": dict(_VEC3, description="rad/s, FLU"),
        "armed": {"type": "boolean"}, "mode": {"type": "string"}, "nmpc_status": {"type": "string"},
        "solve_us": {"type": "number"}, "action": {"type": "string", "description": "the failsafe's decision"},
        "reason": {"type": "string"}, "error": {"type": "string", "description": "the pipeline raised"}})),
    "/estimate/ukf": ("nova.UkfState", _schema("nova.UkfState", {
        "t": {"type": "number"}, "p_T": _VEC3, "v_T": _VEC3, "q_TB": _QUAT, "omega_B": _VEC3,
        "accel_bias": _VEC3, "gyro_bias": _VEC3,
        "sigma": {"type": "array", "description": "√diag(P), tangent order p, v, θ, ω, b_a, b_g"},
        "covariance": {"type": "array", "description": "18×18 row-major, tangent order"}})),
}


def ns(t_s: float) -> int:
    """Seconds → integer nanoseconds (≥ 0: MCAP's log times are unsigned)."""
    return max(0, int(round(float(t_s) * 1e9)))


class _Item:
    __slots__ = ("topic", "t", "payload", "nbytes")

    def __init__(self, topic: str, t: float, payload: Any, nbytes: int) -> None:
        self.topic, self.t, self.payload, self.nbytes = topic, t, payload, nbytes


class RunLog:
    """One run's MCAP log (module docstring). ``settings``: :class:`nova.config.LogConfig`; ``metadata``: written
    as the ``nova`` record (values JSON-encoded). Call :meth:`start`, then the recording methods from the runtime,
    then :meth:`close`."""

    def __init__(self, path, settings, metadata: Optional[Dict[str, Any]] = None, camera=None) -> None:
        import foxglove

        from nova.config import LogConfig

        if not isinstance(settings, LogConfig):
            raise TypeError(f"settings must be a nova.config.LogConfig, got {type(settings).__name__}")
        self.path = Path(path)
        if self.path.exists():
            raise ValueError(f"log {self.path} exists already: a run log is never overwritten")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.settings = settings
        self._camera = camera  # nova.config.CameraConfig: the calibration channel
        comp = {"zstd": foxglove.mcap.MCAPCompression.Zstd, "lz4": foxglove.mcap.MCAPCompression.Lz4,
                "none": None}[settings.compression]
        self._ctx = foxglove.Context()
        self._writer = foxglove.open_mcap(
            str(self.path), context=self._ctx,
            writer_options=foxglove.mcap.MCAPWriteOptions(compression=comp, compression_level=settings.compression_level,
                                                          profile="nova"))
        self._writer.write_metadata("nova", {k: json.dumps(v) for k, v in (metadata or {}).items()})
        self._channels = self._open_channels()
        self._q: deque = deque()
        self._cv = threading.Condition()
        self._bytes = 0
        self._max_bytes = int(settings.queue_mb * 1e6)
        self._small = 0
        self._seq = 0
        self._stop = False
        self._thread: Optional[threading.Thread] = None
        self.queued: Dict[str, int] = {}
        self.written: Dict[str, int] = {}
        self.dropped: Dict[str, int] = {}
        self.errors: Dict[str, str] = {}
        self.queue_bytes_max = 0
        self.write_s = 0.0

    def _open_channels(self) -> Dict[str, Any]:
        import foxglove
        from foxglove import channels as fc

        ch: Dict[str, Any] = {}
        for topic, (name, schema) in JSON_SCHEMAS.items():
            ch[topic] = foxglove.Channel(topic, schema=foxglove.Schema(name=name, encoding="jsonschema",
                                                                       data=json.dumps(schema).encode()),
                                         message_encoding="json", context=self._ctx)
        raw = fc.RawImageChannel
        ch["/camera/depth"] = raw("/camera/depth", context=self._ctx)
        ch["/camera/rgb"] = (raw if self.settings.rgb == "raw" else fc.CompressedImageChannel)("/camera/rgb",
                                                                                             context=self._ctx)
        ch["/camera/calibration"] = fc.CameraCalibrationChannel("/camera/calibration", context=self._ctx)
        ch["/sim/truth/depth"] = raw("/sim/truth/depth", context=self._ctx)
        ch["/sim/truth/seg"] = raw("/sim/truth/seg", context=self._ctx)
        ch["/perception/annotations"] = fc.ImageAnnotationsChannel("/perception/annotations", context=self._ctx)
        ch["/perception/obstacles"] = fc.PointCloudChannel("/perception/obstacles", context=self._ctx)
        ch["/control/plan"] = fc.PosesInFrameChannel("/control/plan", context=self._ctx)
        ch["/estimate/pose"] = fc.PoseInFrameChannel("/estimate/pose", context=self._ctx)
        ch["/failsafe"] = fc.LogChannel("/failsafe", context=self._ctx)
        return ch

    # ---- lifetime -----------------------------------------------------------------------------------------------
    def start(self) -> "RunLog":
        self._thread = threading.Thread(target=self._write_loop, name="nova-log-writer", daemon=True)
        self._thread.start()
        return self

    def close(self, timeout_s: float = 30.0) -> Dict[str, Any]:
        """Write what is queued (at most ``timeout_s``), the ``nova.log.stats`` record, and close the file; the
        stats."""
        with self._cv:
            self._stop = True
            self._cv.notify_all()
        if self._thread is not None:
            self._thread.join(timeout_s)
        with self._cv:  # what the writer did not get to
            for it in self._q:
                self.dropped[it.topic] = self.dropped.get(it.topic, 0) + 1
            self._q.clear()
        stats = self.stats()
        self._writer.write_metadata("nova.log.stats", {k: json.dumps(v) for k, v in stats.items()})
        self._writer.close()
        return stats

    def stats(self) -> Dict[str, Any]:
        """Per topic: queued, written, dropped; the queue's largest size (MB) and the writer's busy time (s)."""
        return {"path": str(self.path), "queued": dict(self.queued), "written": dict(self.written),
                "dropped": dict(self.dropped), "dropped_total": sum(self.dropped.values()),
                "queue_mb_max": round(self.queue_bytes_max / 1e6, 3), "writer_busy_s": round(self.write_s, 3),
                "errors": dict(self.errors)}

    # ---- recording (the runtime's threads; never blocks) -------------------------------------------------------
    def _put(self, topic: str, t: float, payload: Any, nbytes: int = 0) -> bool:
        with self._cv:
            if self._stop:
                return False
            if (nbytes and self._bytes + nbytes > self._max_bytes) or (not nbytes and self._small >= MAX_SMALL_ITEMS):
                self.dropped[topic] = self.dropped.get(topic, 0) + 1
                return False
            self._q.append(_Item(topic, t, payload, nbytes))
            if nbytes:
                self._bytes += nbytes
                self.queue_bytes_max = max(self.queue_bytes_max, self._bytes)
            else:
                self._small += 1
            self.queued[topic] = self.queued.get(topic, 0) + 1
            self._cv.notify()
            return True

    def _next_seq(self) -> int:
        self._seq += 1
        return self._seq

    def imu(self, sample) -> None:
        """An IMU sample the pipeline takes now (``pipeline.on_imu``)."""
        self._put("/imu", float(sample.t), (self._next_seq(), sample))

    def attitude(self, t: float, q_TB) -> None:
        """An attitude the pipeline takes now (``pipeline.on_attitude``)."""
        self._put("/attitude", float(t), (self._next_seq(), np.asarray(q_TB, dtype=float)))

    def frame(self, frame) -> None:
        """A frame the pipeline processes now (``pipeline.on_frame``): its images, then its record (an image may be
        dropped alone; replay then reports the frame as incomplete)."""
        t = float(frame.t)
        truth = frame.sim_truth if self.settings.sim_truth else None
        if self.settings.depth:
            self._put("/camera/depth", t, frame.depth_m, frame.depth_m.nbytes)
        if frame.rgb is not None and self.settings.rgb != "off":
            self._put("/camera/rgb", t, frame.rgb, frame.rgb.nbytes)
        if self._camera is not None:
            self._put("/camera/calibration", t, None)
        if truth is not None:
            self._put("/sim/truth/depth", t, truth.depth_m, truth.depth_m.nbytes)
            self._put("/sim/truth/seg", t, truth.seg, truth.seg.nbytes)
        self._put("/camera/frame", t, (self._next_seq(), frame))

    def report(self, rep) -> None:
        """The :class:`nova.pipeline.FrameReport` of the frame just processed."""
        t = float(rep.t)
        self._put("/perception/report", t, rep)
        self._put("/perception/annotations", t, rep)
        if len(rep.obstacles_T):
            self._put("/perception/obstacles", t, np.asarray(rep.obstacles_T, dtype=np.float32))

    def reserve_seq(self) -> int:
        """The sequence number of a control tick, taken where the pipeline is called (under the runtime's lock);
        :meth:`control` records it later, once the failsafe has decided."""
        return self._next_seq()

    @staticmethod
    def snapshot(pipeline) -> Optional[Tuple]:
        """(state, biases, covariance, plan) of the pipeline just after its control tick, read under the runtime's
        lock: the UKF's (p_T, v_T, q_TB, ω_B), (b_a, b_g), 18×18 covariance, and the NMPC's plan of this tick
        ((N + 1, 3) positions in T, node spacing s) when the controller is a :class:`ControllerTap`; None before
        acquisition. A pipeline without these (a test double) gives what it has."""
        plan = getattr(pipeline.controller, "take_plan", lambda: None)()
        if not pipeline.acquired:
            return None
        est = pipeline.estimator
        try:  # a log must never take the tick down
            state = tuple(np.array(a, dtype=float) for a in est.state())
            biases = tuple(np.array(a, dtype=float) for a in est.biases())
            P = getattr(getattr(est, "ukf", None), "covariance", None)
            P = None if P is None else np.array(P, dtype=float)
        except Exception:
            return None
        return state, biases, P, plan

    def control(self, t: float, cmd, decision=None, error: str = "", *, seq: Optional[int] = None,
                snapshot: Optional[Tuple] = None) -> None:
        """A control tick at t (``pipeline.control(t)``): its command (None when it raised: ``error``), the
        failsafe's decision and the pipeline's :meth:`snapshot` of then."""
        self._put("/control/command", float(t), (self._next_seq() if seq is None else seq, cmd, decision, error))
        if snapshot is not None:
            state, biases, P, plan = snapshot
            self._put("/estimate/ukf", float(t), (state, biases, P))
            self._put("/estimate/pose", float(t), state)
            if plan is not None:
                self._put("/control/plan", float(t), plan)

    def failsafe(self, t: float, action: str, reason: str) -> None:
        self._put("/failsafe", float(t), (action, reason))

    # ---- the writer thread --------------------------------------------------------------------------------------
    def _write_loop(self) -> None:
        while True:
            with self._cv:
                while not self._q and not self._stop:
                    self._cv.wait(0.2)
                if not self._q:
                    return
                it = self._q.popleft()
                if it.nbytes:
                    self._bytes -= it.nbytes
                else:
                    self._small -= 1
            t0 = time.perf_counter()
            try:
                self._write(it)
                self.written[it.topic] = self.written.get(it.topic, 0) + 1
            except Exception as exc:  # a log must never take the runtime down
                self.dropped[it.topic] = self.dropped.get(it.topic, 0) + 1
                if it.topic not in self.errors:
                    self.errors[it.topic] = repr(exc)
                    _log.exception("run log: writing %s failed", it.topic)
            self.write_s += time.perf_counter() - t0

    def _write(self, it: _Item) -> None:
        from foxglove import messages as M

        topic, t, p = it.topic, it.t, it.payload
        log_time = ns(t)
        ts = M.Timestamp(log_time // 1_000_000_000, log_time % 1_000_000_000)
        stamp = {"sec": log_time // 1_000_000_000, "nsec": log_time % 1_000_000_000}
        ch = self._channels[topic]
        msg: Any
        if topic == "/imu":
            seq, s = p
            msg = {"seq": seq, "t": t, "accel_B": [float(c) for c in s.accel_B],
                   "gyro_B": [float(c) for c in s.gyro_B], "timestamp": stamp}
        elif topic == "/attitude":
            seq, q = p
            msg = {"seq": seq, "t": t, "q_TB": [float(c) for c in q], "timestamp": stamp}
        elif topic == "/camera/frame":
            seq, f = p
            msg = {"seq": seq, "t": t, "width": int(f.width), "height": int(f.height), "rgb": f.rgb is not None,
                   "sim_truth": f.sim_truth is not None and self.settings.sim_truth, "timestamp": stamp}
            if f.sim_truth is not None:
                msg["illumination"] = float(f.sim_truth.illumination)
        elif topic in ("/camera/depth", "/sim/truth/depth"):
            a = np.ascontiguousarray(p, dtype=np.float32)
            msg = M.RawImage(timestamp=ts, frame_id="camera_C", width=a.shape[1], height=a.shape[0],
                             encoding="32FC1", step=4 * a.shape[1], data=a.tobytes())
        elif topic == "/sim/truth/seg":
            if p.size and (p.min() < 0 or p.max() > 65535):
                raise ValueError(f"segmentation labels must lie in [0, 65535] for 16UC1, got {p.min()}..{p.max()}")
            a = np.ascontiguousarray(p, dtype=np.uint16)
            msg = M.RawImage(timestamp=ts, frame_id="camera_C", width=a.shape[1], height=a.shape[0],
                             encoding="16UC1", step=2 * a.shape[1], data=a.tobytes())
        elif topic == "/camera/rgb":
            a = np.ascontiguousarray(p, dtype=np.uint8)
            if self.settings.rgb == "raw":
                msg = M.RawImage(timestamp=ts, frame_id="camera_C", width=a.shape[1], height=a.shape[0],
                                 encoding="rgb8", step=3 * a.shape[1], data=a.tobytes())
            else:
                import cv2

                ok, buf = cv2.imencode(".jpg", a[:, :, ::-1], [cv2.IMWRITE_JPEG_QUALITY, self.settings.jpeg_quality])
                if not ok:
                    raise ValueError("JPEG encoding failed")
                msg = M.CompressedImage(timestamp=ts, frame_id="camera_C", data=buf.tobytes(), format="jpeg")
        elif topic == "/camera/calibration":
            c = self._camera
            msg = M.CameraCalibration(timestamp=ts, frame_id="camera_C", width=c.width, height=c.height,
                                      distortion_model="plumb_bob", D=[0.0] * 5,
                                      K=[c.fx, 0.0, c.cx, 0.0, c.fy, c.cy, 0.0, 0.0, 1.0],
                                      R=[1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0],
                                      P=[c.fx, 0.0, c.cx, 0.0, 0.0, c.fy, c.cy, 0.0, 0.0, 0.0, 1.0, 0.0])
        elif topic == "/perception/report":
            msg = _report_json(p)
            msg["timestamp"] = stamp
        elif topic == "/perception/annotations":
            msg = _annotations(p, ts)
        elif topic == "/perception/obstacles":
            msg = M.PointCloud(timestamp=ts, frame_id="T", pose=_pose((0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0)),
                               point_stride=12, data=np.ascontiguousarray(p, dtype=np.float32).tobytes(),
                               fields=[M.PackedElementField(name=n, offset=4 * k,
                                                            type=M.PackedElementFieldNumericType.Float32)
                                       for k, n in enumerate("xyz")])
        elif topic == "/control/command":
            seq, cmd, decision, error = p
            msg = {"seq": seq, "t": t, "timestamp": stamp, "error": error,
                   "action": "" if decision is None else decision.action,
                   "reason": "" if decision is None else decision.reason}
            if cmd is not None:
                msg.update(thrust_N=float(cmd.thrust_N), thrust_normalized=float(cmd.thrust_normalized),
                           body_rates_B=[float(c) for c in cmd.body_rates], armed=bool(cmd.armed), mode=cmd.mode,
                           nmpc_status=str(cmd.nmpc_status), solve_us=float(cmd.solve_us))
        elif topic == "/estimate/ukf":
            (p_T, v_T, q_TB, w_B), (b_a, b_g), P = p
            msg = {"t": t, "timestamp": stamp, "p_T": _floats(p_T), "v_T": _floats(v_T), "q_TB": _floats(q_TB),
                   "omega_B": _floats(w_B), "accel_bias": _floats(b_a), "gyro_bias": _floats(b_g)}
            if P is not None:
                P = np.asarray(P, dtype=float)
                msg["sigma"] = _floats(np.sqrt(np.maximum(np.diag(P), 0.0)))
                if self.settings.covariance:
                    msg["covariance"] = _floats(P.ravel())
        elif topic == "/estimate/pose":
            p_T, _, q_TB, _ = p
            msg = M.PoseInFrame(timestamp=ts, frame_id="T", pose=_pose(p_T, q_TB))
        elif topic == "/control/plan":
            pts, _dt = p
            msg = M.PosesInFrame(timestamp=ts, frame_id="T",
                                 poses=[_pose(q, (1.0, 0.0, 0.0, 0.0)) for q in np.asarray(pts, dtype=float)])
        elif topic == "/failsafe":
            action, reason = p
            level = M.LogLevel.Info if action in ("idle", "track") else M.LogLevel.Warning
            msg = M.Log(timestamp=ts, level=level, message=f"{action}{': ' + reason if reason else ''}",
                        name="nova.runtime.failsafe")
        else:
            raise ValueError(f"run log: no channel {topic!r}")
        ch.log(msg, log_time=log_time)


class ControllerTap:
    """The pipeline's controller with its last plan kept for the log: ``command`` is the wrapped controller's,
    unchanged; :meth:`take_plan` gives the plan of the last call once ((N + 1, 3) positions in T, node spacing s).
    Every other attribute is the wrapped controller's."""

    def __init__(self, controller) -> None:
        self._inner = controller
        self._plan: Optional[Tuple[np.ndarray, float]] = None

    def command(self, inp):
        out = self._inner.command(inp)
        plan = getattr(out, "plan_p_T", None)
        self._plan = None if plan is None else (np.array(plan, dtype=float), float(getattr(out, "plan_dt_s", 0.0)))
        return out

    def take_plan(self) -> Optional[Tuple[np.ndarray, float]]:
        plan, self._plan = self._plan, None
        return plan

    def __getattr__(self, name: str):
        return getattr(self._inner, name)


def _floats(a) -> list:
    return [float(c) for c in np.asarray(a, dtype=float).ravel()]


def _pose(p, q):
    from foxglove import messages as M

    return M.Pose(position=M.Vector3(x=float(p[0]), y=float(p[1]), z=float(p[2])),
                  orientation=M.Quaternion(w=float(q[0]), x=float(q[1]), y=float(q[2]), z=float(q[3])))


def _report_json(rep) -> Dict[str, Any]:
    chosen = rep.chosen
    return {"t": float(rep.t), "crop": [int(c) for c in rep.crop],
            "detections": [{"box": [float(c) for c in d.box], "score": float(d.confidence)} for d in rep.detections],
            "chosen": None if chosen is None else [float(c) for c in chosen.box],
            "target_depth_m": None if rep.depth_m is None else float(rep.depth_m),
            "p_T_measured": None if rep.p_T_measured is None else _floats(rep.p_T_measured),
            "accepted": bool(rep.accepted), "reason": str(rep.reason), "odometry": str(rep.odometry),
            "n_obstacles": int(len(rep.obstacles_T)),
            "v_W_est": None if rep.v_W_est is None else _floats(rep.v_W_est)}


def _rect(x0: float, y0: float, x1: float, y1: float, color, ts):
    from foxglove import messages as M

    pts = [M.Point2(x=x0, y=y0), M.Point2(x=x1, y=y0), M.Point2(x=x1, y=y1), M.Point2(x=x0, y=y1)]
    return M.PointsAnnotation(timestamp=ts, type=M.PointsAnnotationType.LineLoop, points=pts,
                              outline_color=M.Color(r=color[0], g=color[1], b=color[2], a=1.0), thickness=2.0)


def _annotations(rep, ts):
    from foxglove import messages as M

    x0, y0, w, h = (float(c) for c in rep.crop)
    points = [_rect(x0, y0, x0 + w, y0 + h, (0.2, 0.4, 1.0), ts)]
    texts = []
    for d in rep.detections:
        cx, cy, bw, bh = (float(c) for c in d.box)
        chosen = rep.chosen is d and rep.accepted
        points.append(_rect(cx - bw / 2, cy - bh / 2, cx + bw / 2, cy + bh / 2,
                            (0.1, 0.9, 0.2) if chosen else (1.0, 0.85, 0.1), ts))
        label = f"{d.confidence:.2f}" + (f" {rep.depth_m:.1f} m" if chosen and rep.depth_m is not None else "")
        texts.append(M.TextAnnotation(timestamp=ts, position=M.Point2(x=cx - bw / 2, y=cy - bh / 2 - 4),
                                      text=label, font_size=12.0,
                                      text_color=M.Color(r=1.0, g=1.0, b=1.0, a=1.0),
                                      background_color=M.Color(r=0.0, g=0.0, b=0.0, a=0.6)))
    return M.ImageAnnotations(points=points, texts=texts)


def write_trace_log(path, trace: Dict[str, np.ndarray], metadata: Dict[str, Any],
                    events: Tuple[Tuple[float, str], ...] = ()) -> int:
    """A simulator's ground-truth trace (``nova sitl --log DIR`` → ``DIR/sitl.mcap``, written after the run, off
    the real-time path): ``/truth/tf`` (foxglove.FrameTransform W → B and W → target), ``/truth/state``
    (nova.SitlTruth JSON: positions, velocities, clearance, the rate loop's command) and ``/sitl/events``
    (foxglove.Log: the injected faults), at the trace's times (simulation clock = the sensor clock of the run log).
    The number of messages written."""
    import foxglove
    from foxglove import channels as fc
    from foxglove import messages as M

    path = Path(path)
    if path.exists():
        raise ValueError(f"log {path} exists already: a log is never overwritten")
    path.parent.mkdir(parents=True, exist_ok=True)
    ctx = foxglove.Context()
    w = foxglove.open_mcap(str(path), context=ctx, writer_options=foxglove.mcap.MCAPWriteOptions(profile="nova"))
    w.write_metadata("nova", {k: json.dumps(v) for k, v in metadata.items()})
    tf = fc.FrameTransformsChannel("/truth/tf", context=ctx)
    schema = _schema("nova.SitlTruth", {k: {"type": "array"} for k in ("p_W", "v_W", "target_p_W", "target_v_W",
                                                                       "rates_B")})
    state = foxglove.Channel("/truth/state", schema=foxglove.Schema(name="nova.SitlTruth", encoding="jsonschema",
                                                                     data=json.dumps(schema).encode()),
                             message_encoding="json", context=ctx)
    log = fc.LogChannel("/sitl/events", context=ctx)
    n = 0
    for i, t in enumerate(np.asarray(trace["t"], dtype=float)):
        lt = ns(t)
        ts = M.Timestamp(lt // 1_000_000_000, lt % 1_000_000_000)
        p, q, pt = trace["p_W"][i], trace["q_WB"][i], trace["target_p_W"][i]
        tf.log(M.FrameTransforms(transforms=[
            M.FrameTransform(timestamp=ts, parent_frame_id="W", child_frame_id="B",
                             translation=M.Vector3(x=float(p[0]), y=float(p[1]), z=float(p[2])),
                             rotation=M.Quaternion(w=float(q[0]), x=float(q[1]), y=float(q[2]), z=float(q[3]))),
            M.FrameTransform(timestamp=ts, parent_frame_id="W", child_frame_id="target",
                             translation=M.Vector3(x=float(pt[0]), y=float(pt[1]), z=float(pt[2])),
                             rotation=M.Quaternion(w=1.0, x=0.0, y=0.0, z=0.0))]), log_time=lt)
        rec = {"t": float(t), "timestamp": {"sec": lt // 1_000_000_000, "nsec": lt % 1_000_000_000}}
        for k in ("p_W", "v_W", "target_p_W", "target_v_W", "rates_B"):
            if k in trace:
                rec[k] = _floats(trace[k][i])
        for k in ("clearance_m", "thrust_N"):
            if k in trace:
                rec[k] = float(trace[k][i])
        for k in ("armed", "stale"):
            if k in trace:
                rec[k] = bool(trace[k][i])
        state.log(rec, log_time=lt)
        n += 2
    for t, what in events:
        lt = ns(t)
        log.log(M.Log(timestamp=M.Timestamp(lt // 1_000_000_000, lt % 1_000_000_000), level=M.LogLevel.Warning,
                      message=str(what), name="nova.sitl"), log_time=lt)
        n += 1
    w.close()
    return n
