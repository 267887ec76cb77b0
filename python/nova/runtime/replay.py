"""Reading a run log (:mod:`nova.runtime.mcap_log`) and re-running the pipeline on it: ``nova replay LOG``.

:class:`RunLogReader` gives the log's metadata, its pipeline inputs in the order the pipeline took them (``seq``:
IMU samples, attitudes, frames, control ticks) and the frames' images. :func:`replay` rebuilds the pipeline from the
logged configuration and camera source, feeds it the inputs in that order and compares each control tick's command
with the logged one. The pipeline is deterministic for a given order of inputs (the simulated detector and
mono-depth are seeded from the source's seed), so a complete log is reproduced exactly; a log with dropped items
(``nova.log.stats``) is replayed as far as it goes and says so.

Reading needs ``mcap`` and, for the images (foxglove's protobuf schemas), ``mcap-protobuf-support``.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Dict, Iterator, List, Optional, Tuple

import numpy as np

from nova.sensors import CameraFrame, ImuSample, SimTruth

__all__ = ["ReplayResult", "RunLogReader", "replay"]

_INPUTS = ("/imu", "/attitude", "/camera/frame", "/control/command")
_IMAGES = ("/camera/depth", "/camera/rgb", "/sim/truth/depth", "/sim/truth/seg")
_RAW_DTYPES = {"32FC1": (np.float32, 1), "16UC1": (np.uint16, 1), "mono16": (np.uint16, 1), "rgb8": (np.uint8, 3),
               "mono8": (np.uint8, 1)}


def _ns(t: float) -> int:
    return max(0, int(round(float(t) * 1e9)))


def _raw_image(msg) -> np.ndarray:
    if msg.encoding not in _RAW_DTYPES:
        raise ValueError(f"RawImage encoding {msg.encoding!r} is not one NOVA logs ({', '.join(_RAW_DTYPES)})")
    dt, ch = _RAW_DTYPES[msg.encoding]
    a = np.frombuffer(msg.data, dtype=dt)
    row = msg.step // np.dtype(dt).itemsize
    a = a.reshape(msg.height, row)[:, : msg.width * ch]
    return a.reshape(msg.height, msg.width, ch) if ch > 1 else a.reshape(msg.height, msg.width)


class RunLogReader:
    """A run log opened for reading. ValueError for a file that is missing, not MCAP, or not a NOVA run log."""

    def __init__(self, path) -> None:
        try:
            from mcap.reader import make_reader
        except ImportError as exc:
            raise ImportError("reading a run log needs the mcap package (pip install 'nova-autonomy[flight]')") \
                from exc
        self.path = Path(path)
        if not self.path.is_file():
            raise ValueError(f"run log {self.path}: no such file")
        self._make_reader = make_reader
        try:
            with open(self.path, "rb") as f:
                r = make_reader(f)
                self.summary = r.get_summary()
                meta = {m.name: m.metadata for m in r.iter_metadata()}
        except Exception as exc:
            raise ValueError(f"run log {self.path}: not a readable MCAP file ({exc})") from exc
        if self.summary is None or "nova" not in meta:
            raise ValueError(f"run log {self.path}: no 'nova' metadata record; not a log written by nova run")
        self.metadata: Dict[str, Any] = {k: json.loads(v) for k, v in meta["nova"].items()}
        self.stats: Optional[Dict[str, Any]] = (
            {k: json.loads(v) for k, v in meta["nova.log.stats"].items()} if "nova.log.stats" in meta else None)
        """The writer's counts (queued, written, dropped per topic); None when the run did not end cleanly."""

    @property
    def topics(self) -> Dict[str, Tuple[str, int]]:
        """{topic: (schema name, message count)}."""
        s = self.summary
        counts = s.statistics.channel_message_counts if s.statistics is not None else {}
        return {c.topic: (s.schemas[c.schema_id].name if c.schema_id in s.schemas else "", counts.get(cid, 0))
                for cid, c in s.channels.items()}

    def config(self):
        from nova.config import NovaConfig

        return NovaConfig.from_dict(self.metadata["config"])

    def _messages(self, topics) -> Iterator[Tuple[Any, Any, Any]]:
        """(schema, channel, message) of the topics, in file order, one chunk in memory at a time (mcap's
        StreamReader: its indexed reader held every image of a run log in memory, 2.6 GB for a 30 s log)."""
        from mcap.records import Channel, Message, Schema
        from mcap.stream_reader import StreamReader

        wanted = set(topics)
        schemas: Dict[int, Any] = {}
        channels: Dict[int, Any] = {}
        with open(self.path, "rb") as f:
            for rec in StreamReader(f).records:
                if isinstance(rec, Message):
                    ch = channels.get(rec.channel_id)
                    if ch is not None and ch.topic in wanted:
                        yield schemas.get(ch.schema_id), ch, rec
                elif isinstance(rec, Channel):
                    channels[rec.id] = rec
                elif isinstance(rec, Schema):
                    schemas[rec.id] = rec

    def inputs(self) -> List[Tuple[int, str, Dict[str, Any]]]:
        """(seq, topic, record) of every pipeline input and control tick, in the order the pipeline took them."""
        out = []
        for _, channel, message in self._messages(_INPUTS):
            rec = json.loads(message.data)
            out.append((int(rec["seq"]), channel.topic, rec))
        out.sort(key=lambda r: r[0])
        return out

    def frames(self) -> Iterator[Tuple[float, CameraFrame]]:
        """(capture time, frame) of every logged frame whose depth was written, in the order they were processed;
        the frame's time is its record's (exact), the images are matched to it by log time."""
        from mcap_protobuf.decoder import DecoderFactory

        factory = DecoderFactory()
        decoders: Dict[int, Any] = {}
        pending: Dict[int, Dict[str, Any]] = {}
        for schema, channel, message in self._messages(list(_IMAGES) + ["/camera/frame"]):
            if channel.topic != "/camera/frame":
                if schema.id not in decoders:
                    decoders[schema.id] = factory.decoder_for(channel.message_encoding, schema)
                pending.setdefault(message.log_time, {})[channel.topic] = decoders[schema.id](message.data)
                continue
            rec = json.loads(message.data)
            imgs = pending.pop(message.log_time, {})
            for old in [k for k in pending if k < message.log_time]:  # images of a frame whose record was dropped
                del pending[old]
            if "/camera/depth" not in imgs:
                continue
            truth = None
            if "/sim/truth/seg" in imgs and "/sim/truth/depth" in imgs:
                truth = SimTruth(depth_m=_raw_image(imgs["/sim/truth/depth"]),
                                 seg=_raw_image(imgs["/sim/truth/seg"]).astype(np.int32),
                                 illumination=float(rec.get("illumination", 1.0)))
            rgb = None
            if "/camera/rgb" in imgs:
                m = imgs["/camera/rgb"]
                if hasattr(m, "encoding"):
                    rgb = _raw_image(m)
                else:
                    import cv2

                    bgr = cv2.imdecode(np.frombuffer(m.data, np.uint8), cv2.IMREAD_COLOR)
                    rgb = np.ascontiguousarray(bgr[:, :, ::-1])
            t = float(rec["t"])
            yield t, CameraFrame(t=t, rgb=rgb, depth_m=_raw_image(imgs["/camera/depth"]), sim_truth=truth)


@dataclass
class ReplayResult:
    commands: int = 0
    """Control ticks replayed."""
    identical: int = 0
    """Of them, with exactly the logged thrust, body rates, mode and armed flag."""
    max_thrust_diff_N: float = 0.0
    max_rate_diff_radps: float = 0.0
    mode_mismatches: int = 0
    first_difference: Optional[Dict[str, Any]] = None
    frames: int = 0
    frames_missing: int = 0
    """Frame records without their depth image (dropped by the writer): replayed without that frame."""
    imu: int = 0
    attitudes: int = 0
    errors: List[str] = field(default_factory=list)
    log_dropped: Dict[str, int] = field(default_factory=dict)
    replayed: List[Dict[str, Any]] = field(default_factory=list)
    """Each replayed command: seq, t, thrust_N, body_rates_B, mode (for plots and tests)."""

    def as_dict(self) -> Dict[str, Any]:
        d = dict(vars(self))
        d.pop("replayed")
        return d


def _same(a: float, b: float) -> bool:
    return a == b or (math.isnan(a) and math.isnan(b))


def replay(path, keep_commands: bool = False) -> ReplayResult:
    """Re-run the pipeline on the log at ``path`` (module docstring) and compare its commands with the logged
    ones."""
    from nova.runtime.cli import build_pipeline

    log = RunLogReader(path)
    config = log.config()
    pipeline = build_pipeline(config, log.metadata["source"])
    res = ReplayResult(log_dropped=dict((log.stats or {}).get("dropped", {})))
    frames = log.frames()
    next_frame: Optional[Tuple[float, CameraFrame]] = next(frames, None)
    for seq, topic, rec in log.inputs():
        try:
            if topic == "/imu":
                res.imu += 1
                pipeline.on_imu(ImuSample(t=float(rec["t"]), accel_B=np.asarray(rec["accel_B"], dtype=float),
                                          gyro_B=np.asarray(rec["gyro_B"], dtype=float)))
            elif topic == "/attitude":
                res.attitudes += 1
                pipeline.on_attitude(float(rec["t"]), np.asarray(rec["q_TB"], dtype=float))
            elif topic == "/camera/frame":
                t = float(rec["t"])
                while next_frame is not None and _ns(next_frame[0]) < _ns(t):
                    next_frame = next(frames, None)  # an image whose record was dropped
                if next_frame is None or _ns(next_frame[0]) != _ns(t):
                    res.frames_missing += 1
                    continue
                res.frames += 1
                frame = next_frame[1]
                next_frame = next(frames, None)
                pipeline.on_frame(frame)
            elif topic == "/control/command":
                _compare(res, seq, rec, pipeline, keep_commands)
        except Exception as exc:  # as the runtime: the input is lost, the replay goes on
            if topic == "/control/command":
                res.commands += 1
                if rec.get("error"):
                    res.identical += 1
                elif res.first_difference is None:
                    res.first_difference = {"seq": seq, "t": rec["t"], "replay_error": repr(exc)}
            res.errors.append(f"seq {seq} {topic}: {exc!r}")
    return res


def _compare(res: ReplayResult, seq: int, rec: Dict[str, Any], pipeline, keep: bool) -> None:
    cmd = pipeline.control(float(rec["t"]))
    res.commands += 1
    rates = [float(c) for c in cmd.body_rates]
    if keep:
        res.replayed.append({"seq": seq, "t": float(rec["t"]), "thrust_N": float(cmd.thrust_N),
                             "body_rates_B": rates, "mode": cmd.mode})
    if "thrust_N" not in rec:  # the logged tick raised; this one did not
        if res.first_difference is None:
            res.first_difference = {"seq": seq, "t": rec["t"], "logged_error": rec.get("error", "")}
        return
    dthrust = abs(float(cmd.thrust_N) - float(rec["thrust_N"]))
    drates = max(abs(a - float(b)) for a, b in zip(rates, rec["body_rates_B"]))
    if not math.isnan(dthrust):
        res.max_thrust_diff_N = max(res.max_thrust_diff_N, dthrust)
    if not math.isnan(drates):
        res.max_rate_diff_radps = max(res.max_rate_diff_radps, drates)
    same_mode = cmd.mode == rec["mode"] and bool(cmd.armed) == bool(rec["armed"])
    res.mode_mismatches += 0 if same_mode else 1
    exact = same_mode and _same(float(cmd.thrust_N), float(rec["thrust_N"])) and all(
        _same(a, float(b)) for a, b in zip(rates, rec["body_rates_B"]))
    if exact:
        res.identical += 1
    elif res.first_difference is None:
        res.first_difference = {"seq": seq, "t": rec["t"], "logged": {k: rec[k] for k in ("thrust_N", "body_rates_B",
                                                                                          "mode")},
                                "replayed": {"thrust_N": float(cmd.thrust_N), "body_rates_B": rates,
                                             "mode": cmd.mode}}
