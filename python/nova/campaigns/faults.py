"""Faults injected into a simulated mission: named, typed, seeded (docs/simulation.md, "Campaigns and faults").

A fault list is written ``NAME[:key=value[:key=value…]]`` joined by commas, e.g.
``detector-blackout:duration_s=2,imu-bias:gyro_bias_rps=0/0/0.05``; vectors are written with ``/``. Each name is
a :class:`Fault` subclass with documented defaults (:data:`FAULTS`). Two kinds:

* plant faults (``thrust-scale``, ``mass``, ``gust-storm``) change the simulated vehicle for the whole run
  (:func:`apply_plant_faults`); ``motor-degraded`` changes it from an onset on (:func:`plant_disturbance`, through
  ``run_mission``'s ``disturb`` hook);
* world faults (``decoy-crossing``) add to the simulated world (:func:`crossing_walks`, a walking decoy);
* sensor faults act from an onset drawn per seed uniformly in ``onset_frac`` × the run's duration, through
  :class:`FaultyPipeline`, a proxy around the onboard pipeline that alters what reaches it (frames, IMU samples,
  the flight controller's attitude, the detector's output). The stack itself is not changed.

Everything is drawn from ``numpy.random.default_rng([seed, 2101, k])`` (k: the fault's place in the list), so a
run with faults is as deterministic per seed as one without.
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque
from typing import Any, ClassVar, Dict, List, Optional, Sequence, Tuple

import numpy as np
from pydantic import Field, ValidationError, model_validator

from nova.config.base import Section, vector

__all__ = ["FAULTS", "ActiveFault", "Fault", "FaultyPipeline", "activate", "apply_plant_faults", "crossing_walks",
           "parse_faults", "plant_disturbance"]


class Fault(Section):
    """A fault's typed configuration. ``NAME``: its name in a fault list; ``PLANT``: a plant fault (whole run)."""

    NAME: ClassVar[str] = ""
    PLANT: ClassVar[bool] = False


class _Timed(Fault):
    onset_frac: vector(2, "the onset is drawn uniformly in [a, b] × the run's duration (per seed)") = [0.25, 0.75]

    @model_validator(mode="after")
    def _onset_range(self):
        a, b = self.onset_frac
        if not 0.0 <= a <= b <= 1.0:
            raise ValueError(f"onset_frac must be [a, b] with 0 ≤ a ≤ b ≤ 1, got {self.onset_frac}")
        return self


class FrameDrop(_Timed):
    """Frame-drop burst: each camera frame of the burst is lost with probability ``p`` (the pipeline never sees it)."""

    NAME: ClassVar[str] = "frame-drop"
    duration_s: float = Field(1.0, gt=0, le=600, description="length of the burst (s)")
    p: float = Field(1.0, gt=0, le=1, description="probability that a frame of the burst is dropped")


class LatencySpike(_Timed):
    """Latency spike: during the spike every frame reaches the pipeline ``extra_s`` late (frames are held; those
    still held when it ends are dropped, the pipeline then sees current frames again)."""

    NAME: ClassVar[str] = "latency-spike"
    extra_s: float = Field(0.2, gt=0, le=5, description="added capture → pipeline delay (s)")
    duration_s: float = Field(1.0, gt=0, le=600, description="length of the spike (s)")


class DetectorBlackout(_Timed):
    """Detector blackout: the detector returns nothing for ``duration_s``."""

    NAME: ClassVar[str] = "detector-blackout"
    duration_s: float = Field(2.0, gt=0, le=600, description="length of the blackout (s; the issue: 1–3 s)")


class DepthLoss(_Timed):
    """Whole-frame stereo depth loss: every depth pixel invalid (0) for ``duration_s``."""

    NAME: ClassVar[str] = "depth-loss"
    duration_s: float = Field(1.0, gt=0, le=600, description="length of the loss (s)")


class StereoHoles(_Timed):
    """Stereo holes: a random ``fraction`` of the depth pixels of each frame invalid (0) for ``duration_s``."""

    NAME: ClassVar[str] = "stereo-holes"
    fraction: float = Field(0.5, gt=0, lt=1, description="fraction of pixels lost per frame (the issue: 0.3–0.7)")
    duration_s: float = Field(3.0, gt=0, le=600, description="length of the fault (s)")


class ImuBias(_Timed):
    """IMU bias step: constant biases added to every IMU sample from the onset to the end of the run."""

    NAME: ClassVar[str] = "imu-bias"
    gyro_bias_rps: vector(3, "gyro bias step in B (rad/s)") = [0.0, 0.0, 0.05]
    accel_bias_mps2: vector(3, "accelerometer bias step in B (m/s²)") = [0.2, 0.0, 0.0]


class GyroSaturation(_Timed):
    """Gyro saturation: each gyro axis clipped to ±``limit_rps`` for ``duration_s``."""

    NAME: ClassVar[str] = "gyro-saturation"
    limit_rps: float = Field(0.5, gt=0, le=50, description="saturation of each axis (rad/s)")
    duration_s: float = Field(2.0, gt=0, le=600, description="length of the fault (s)")


class YawJump(_Timed):
    """Attitude-estimate yaw jump: the flight controller's attitude turned by ``yaw_deg`` about the world's z axis
    from the onset on."""

    NAME: ClassVar[str] = "yaw-jump"
    yaw_deg: float = Field(10.0, ge=-180, le=180, description="yaw step of the attitude estimate (deg)")


class ThrustScale(Fault):
    """All motors' thrust × ``scale`` for the whole run (PlantConfig.thrust_scale; the flight controller does
    not know it). Not the issue's one motor at 80 %: the plant has one thrust scale for its four motors."""

    NAME: ClassVar[str] = "thrust-scale"
    PLANT: ClassVar[bool] = True
    scale: float = Field(0.8, ge=0.1, le=2.0, description="thrust scale of the four motors")


class Mass(Fault):
    """The true mass × ``scale`` for the whole run (over the plant's own mass error)."""

    NAME: ClassVar[str] = "mass"
    PLANT: ClassVar[bool] = True
    scale: float = Field(1.2, ge=0.5, le=1.45, description="true mass factor")


class DecoyCrossing(_Timed):
    """A decoy crossing between drone and target: a mannequin (the target's class, as the missions' decoys) stands
    ``lateral_m`` beside the target's path and walks across it at ``speed_mps``, passing the path at the onset, at
    ``lead`` × d_safe behind the target, where the line of sight of a drone following at d_safe runs. It is in the
    world: the camera sees it, the detector boxes it, the clearance counts it."""

    NAME: ClassVar[str] = "decoy-crossing"
    speed_mps: float = Field(1.5, gt=0, le=15, description="walking speed (m/s)")
    lateral_m: float = Field(4.0, ge=0.5, le=30, description="where it starts (and stops), beside the path (m)")
    lead: float = Field(0.5, ge=0, le=1.5, description="where it crosses, × d_safe behind the target")
    side: int = Field(0, ge=-1, le=1, description="the side it starts on: 1 left of the target's heading, -1 "
                                                  "right, 0 drawn per seed")


class MotorDegraded(_Timed):
    """One motor degraded: its thrust (and drag torque) × ``scale`` from the onset to the end of the run. The flight
    controller is not told: its rate integrators take up the roll, pitch and yaw torque the weak motor leaves, the
    thrust margin falls by (1 − scale)/4 of the total."""

    NAME: ClassVar[str] = "motor-degraded"
    motor: int = Field(-1, ge=-1, le=3,
                       description="which motor (0–3 in nova.sim.vehicle.mixer_matrix's order: front-right, "
                                   "rear-left, front-left, rear-right); -1: drawn per seed")
    scale: float = Field(0.8, ge=0.0, le=1.0, description="the motor's thrust factor (the issue: 80 %)")


class GustStorm(Fault):
    """Gust storm: the plant's Ornstein-Uhlenbeck gust std and mean wind set for the whole run."""

    NAME: ClassVar[str] = "gust-storm"
    PLANT: ClassVar[bool] = True
    gust_std_mps: float = Field(3.0, ge=0, le=30, description="gust std per axis (m/s)")
    wind_mean_mps: vector(3, "mean wind in W (m/s)") = [3.0, 1.5, 0.0]


FAULTS: Dict[str, type] = {c.NAME: c for c in (FrameDrop, LatencySpike, DetectorBlackout, DepthLoss, StereoHoles,
                                               ImuBias, GyroSaturation, YawJump, DecoyCrossing, MotorDegraded,
                                               ThrustScale, Mass, GustStorm)}
"""Every fault by name."""


def _value(text: str) -> Any:
    parts = text.split("/")
    try:
        vals = [int(p) if p.strip().lstrip("+-").isdigit() else float(p) for p in parts]
    except ValueError:
        raise ValueError(f"{text!r} is not a number (vectors: a/b/c)") from None
    return vals if len(parts) > 1 else vals[0]


def parse_faults(spec: Optional[str]) -> List[Fault]:
    """The faults of a list ``NAME[:key=value…],…`` (None or "" = none); ValueError naming the wrong part."""
    if spec is None:
        return []
    if not isinstance(spec, str):
        raise TypeError(f"a fault list is a string, got {type(spec).__name__}")
    if not spec.strip():
        return []
    faults = []
    for item in spec.split(","):
        name, *pairs = item.strip().split(":")
        if name not in FAULTS:
            raise ValueError(f"unknown fault {name!r} in {spec!r}; known faults: {', '.join(FAULTS)}")
        values = {}
        for pair in pairs:
            key, eq, text = pair.partition("=")
            if not eq or not key:
                raise ValueError(f"fault {name!r}: expected key=value, got {pair!r}")
            try:
                values[key] = _value(text)
            except ValueError as exc:
                raise ValueError(f"fault {name!r}, {key}: {exc}") from None
        try:
            faults.append(FAULTS[name](**values))
        except ValidationError as exc:
            msgs = "; ".join(f"{'.'.join(str(p) for p in e['loc']) or name}: "
                             + ("unknown key" if e["type"] == "extra_forbidden" else e["msg"]) for e in exc.errors())
            raise ValueError(f"fault {name!r}: {msgs}") from None
    if len({f.NAME for f in faults}) != len(faults):
        raise ValueError(f"a fault is named twice in {spec!r}")
    return faults


def apply_plant_faults(sim: Any, faults: Sequence[Fault]) -> Any:
    """``sim`` (a SimConfig) with the plant faults applied."""
    from nova.sim.config import PlantConfig

    data = sim.plant.model_dump()
    for f in faults:
        if isinstance(f, ThrustScale):
            data["thrust_scale"] = f.scale
        elif isinstance(f, Mass):
            data["mass_error"] = (1.0 + data["mass_error"]) * f.scale - 1.0
        elif isinstance(f, GustStorm):
            data["gust_std_mps"], data["wind_mean_mps"] = f.gust_std_mps, list(f.wind_mean_mps)
    if data["vehicle"] is None:
        data.pop("vehicle")
    return sim.model_copy(update={"plant": PlantConfig(**data)})


@dataclasses.dataclass
class ActiveFault:
    """A sensor fault of one run: its configuration, the drawn onset (s) and its random generator."""

    fault: Fault
    onset_s: float
    rng: np.random.Generator
    detail: Dict[str, Any] = dataclasses.field(default_factory=dict)
    """What the fault drew besides its onset (e.g. the degraded motor), for campaign_run.json."""

    @property
    def end_s(self) -> float:
        return self.onset_s + getattr(self.fault, "duration_s", math.inf)

    def active(self, t: float) -> bool:
        return self.onset_s <= t < self.end_s


def activate(faults: Sequence[Fault], seed: int, duration_s: float) -> List[ActiveFault]:
    """The sensor faults of a run of ``duration_s`` with seed ``seed``, each with its onset drawn."""
    out = []
    for k, f in enumerate(faults):
        if f.PLANT:
            continue
        rng = np.random.default_rng([int(seed), 2101, k])
        a, b = f.onset_frac
        out.append(ActiveFault(f, float(rng.uniform(a, b)) * float(duration_s), rng))
    return out


def plant_disturbance(active: Sequence[ActiveFault]) -> Optional[Any]:
    """``run_mission``'s ``disturb(t, plant)`` for the mid-run plant faults among ``active`` (None without any):
    at its onset a ``motor-degraded`` fault scales its motor (drawn from the fault's own generator when
    ``motor`` is −1; the drawn motor is kept in ``ActiveFault.detail``)."""
    motors = [a for a in active if isinstance(a.fault, MotorDegraded)]
    if not motors:
        return None
    for a in motors:
        a.detail["motor"] = int(a.rng.integers(4)) if a.fault.motor < 0 else int(a.fault.motor)
    applied = set()

    def disturb(t: float, plant: Any) -> None:
        for k, a in enumerate(motors):
            if k not in applied and t >= a.onset_s:
                applied.add(k)
                scales = list(plant.motor_scales)
                scales[a.detail["motor"]] *= a.fault.scale
                plant.set_motor_scales(scales)

    return disturb


def crossing_walks(active: Sequence[ActiveFault], mission: Any) -> List[Any]:
    """The walking decoys (:class:`nova.sim.world.DecoyWalk`) of the ``decoy-crossing`` faults among ``active``, placed
    on ``mission``'s target path; each fault's drawn side and crossing point go to its ``detail``."""
    from nova.sim.world import DecoyWalk

    walks = []
    for a in active:
        f = a.fault
        if not isinstance(f, DecoyCrossing):
            continue
        st = mission.trajectory.state(a.onset_s)
        heading = np.array([math.cos(st.yaw), math.sin(st.yaw)])
        left = np.array([-heading[1], heading[0]])
        side = f.side if f.side != 0 else (1 if a.rng.random() < 0.5 else -1)
        cross = np.asarray(st.p_W[:2], dtype=float) - f.lead * float(mission.d_safe_m) * heading
        half_s = f.lateral_m / f.speed_mps
        start = cross + side * f.lateral_m * left
        a.detail.update(side=int(side), crossing_xy=[round(float(c), 3) for c in cross])
        walks.append(DecoyWalk(start_xy=(float(start[0]), float(start[1])),
                               v_xy=tuple(float(c) for c in -side * f.speed_mps * left),
                               t_start=a.onset_s - half_s, t_end=a.onset_s + half_s))
    return walks


def _yaw_quat(yaw_rad: float) -> np.ndarray:
    return np.array([math.cos(yaw_rad / 2), 0.0, 0.0, math.sin(yaw_rad / 2)])


class _FaultyDetector:
    """The detector, blind while a blackout is active."""

    def __init__(self, detector: Any, blackouts: List[ActiveFault]) -> None:
        self.detector, self.blackouts = detector, blackouts

    def detect(self, frame: Any, crop: Tuple[int, int, int, int]):
        if any(b.active(frame.t) for b in self.blackouts):
            return []
        return self.detector.detect(frame, crop)

    def __getattr__(self, name: str) -> Any:
        return getattr(self.detector, name)


class FaultyPipeline:
    """The onboard pipeline behind the sensor faults: frames, IMU samples and attitudes pass through them on the
    way in; everything else (state, control, counters) is the pipeline's own."""

    _OWN = ("_inner", "_faults", "_held", "dropped_frames")

    def __init__(self, pipeline: Any, faults: List[ActiveFault]) -> None:
        object.__setattr__(self, "_inner", pipeline)
        object.__setattr__(self, "_faults", faults)
        object.__setattr__(self, "_held", deque())
        object.__setattr__(self, "dropped_frames", 0)
        blackouts = [f for f in faults if isinstance(f.fault, DetectorBlackout)]
        if blackouts:
            pipeline.detector = _FaultyDetector(pipeline.detector, blackouts)
            if getattr(pipeline, "prompt_detector", None) is not None:  # a separate whole-frame model is blind too
                pipeline.prompt_detector = _FaultyDetector(pipeline.prompt_detector, blackouts)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._inner, name)

    def __setattr__(self, name: str, value: Any) -> None:
        if name in self._OWN:
            object.__setattr__(self, name, value)
        else:
            setattr(self._inner, name, value)

    def _on(self, kind: type, t: float) -> List[ActiveFault]:
        return [f for f in self._faults if isinstance(f.fault, kind) and f.active(t)]

    def on_imu(self, sample: Any) -> None:
        t = sample.t
        gyro, accel = np.asarray(sample.gyro_B, dtype=float), np.asarray(sample.accel_B, dtype=float)
        for f in self._on(ImuBias, t):
            gyro, accel = gyro + np.asarray(f.fault.gyro_bias_rps), accel + np.asarray(f.fault.accel_bias_mps2)
        for f in self._on(GyroSaturation, t):
            gyro = np.clip(gyro, -f.fault.limit_rps, f.fault.limit_rps)
        if gyro is not sample.gyro_B or accel is not sample.accel_B:
            sample = dataclasses.replace(sample, gyro_B=gyro, accel_B=accel)
        self._inner.on_imu(sample)

    def on_attitude(self, t: float, q_TB: Sequence[float]) -> None:
        from nova.rotations import quat_mul

        q = np.asarray(q_TB, dtype=float)
        for f in self._on(YawJump, t):
            q = quat_mul(_yaw_quat(math.radians(f.fault.yaw_deg)), q)
        self._inner.on_attitude(t, q)

    def _dropped(self, frame: Any, reason: str) -> Any:
        from nova.pipeline import FrameReport

        self.dropped_frames += 1
        inner = self._inner
        crop = inner.kernels.crop() if inner.acquired else inner.camera.full_frame()
        return FrameReport(t=frame.t, crop=crop, detections=[], reason=reason)

    def on_frame(self, frame: Any) -> Any:
        t = frame.t
        for f in self._on(FrameDrop, t):
            if f.rng.random() < f.fault.p:
                return self._dropped(frame, "dropped (fault frame-drop)")
        spikes = self._on(LatencySpike, t)
        if spikes:
            self._held.append(frame)
            extra = max(f.fault.extra_s for f in spikes)
            if self._held[0].t > t - extra + 1e-9:
                return self._dropped(frame, "held (fault latency-spike)")
            frame = self._held.popleft()
        else:
            self._held.clear()
        if self._on(DepthLoss, t):
            frame = dataclasses.replace(frame, depth_m=np.zeros_like(frame.depth_m))
        for f in self._on(StereoHoles, t):
            lost = f.rng.random(frame.depth_m.shape) < f.fault.fraction
            frame = dataclasses.replace(frame, depth_m=np.where(lost, np.float32(0), frame.depth_m))
        return self._inner.on_frame(frame)
