"""The closed-loop mission runner: world + plant + inner loop + IMU around the onboard :class:`nova.pipeline.Pipeline`.

One integer clock at the plant rate (1 kHz, :class:`Clock`) schedules everything, so a run is deterministic for a
seed; the camera, IMU and control rates are the stack's configuration (``camera.rate_hz``, ``imu.rate_hz``,
``control.rate_hz``):

    every plant tick      inner rate loop → motor commands → plant step
    every IMU tick        IMU sample (true state + noise + bias) → pipeline.on_imu (unless lost: sensing.timing)
    every attitude tick   flight-controller attitude (true + noise; sensing.attitude: PX4-like drift, tilt
                          errors, delivered after its latency) → pipeline.on_attitude
    every camera tick     world.observe(pose) → frame queued; delivered to pipeline.on_frame after the latency
                          (sensing.timing: per-frame latency, jittered and offset stamps, frames lost in bursts)
    every control tick    pipeline.control(t) → (thrust, body rates) held until the next tick
    every record tick     ground-truth log for the metrics

Ground truth leaves this module only through the metrics, the plots and the simulated sensors' own inputs
(``frame.sim_truth``, read by the simulated detector and mono-depth backends).
"""

from __future__ import annotations

import json
import math
import time
from collections import deque
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, Dict, List, Optional

import numpy as np

from nova.config import NovaConfig
from nova.pipeline import Command, Pipeline, PipelineSettings
from nova.rotations import quat_mul, rotation_matrix
from nova.sim.config import PlantConfig, SimConfig, with_sim_ukf_noise
from nova.sim.fc_attitude import FlightControllerAttitude
from nova.sim.imu import SimulatedImu
from nova.sim.metrics import compute_metrics, markdown_table
from nova.sim.timing import SensorTiming
from nova.sim.vehicle import InnerLoop, Plant, flight_vehicle

__all__ = ["Clock", "MissionResult", "frame_identity", "make_mission_world", "run_mission"]


@dataclass
class MissionResult:
    """Everything a run produced: metrics (the metrics.json fields), the log, per-frame records and a profile."""

    name: str
    seed: int
    metrics: Dict[str, float]
    log: Dict[str, np.ndarray]
    frames: List[dict]
    profile: Dict[str, float]
    d_safe_m: float
    world: Any = None
    counters: Dict[str, int] = field(default_factory=dict)
    diagnostics: Dict[str, Any] = field(default_factory=dict)
    """Ground-truth checks of the stack's estimates (not metrics of the mission), e.g. ``v_W_rmse_mps``."""
    recording: Any = None
    """The run's :class:`nova.sim.postmortem.FlightRecorder` when one was given (the post-mortem's input)."""

    def write(self, out_dir: Path, plots: bool = True) -> None:
        """DIR/metrics.json, DIR/table.md, DIR/profile.json and the PNG plots."""
        out_dir = Path(out_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
        (out_dir / "metrics.json").write_text(json.dumps(self.metrics, indent=2) + "\n")
        (out_dir / "table.md").write_text(markdown_table([(self.name, self.metrics)]))
        (out_dir / "profile.json").write_text(json.dumps({"profile_s": self.profile, "counters": self.counters,
                                                          "diagnostics": self.diagnostics},
                                                         indent=2) + "\n")
        if plots:
            from nova.sim.plots import write_plots

            write_plots(self, out_dir)


def frame_identity(frame: Any, box: Any) -> Optional[int]:
    """Ground-truth identity of a detection (metrics only): the labelled object (1 = the target, 2.. = decoys) whose
    segmentation bounding box overlaps the detection box best (IoU, so an overlapping decoy behind the target does
    not steal it); 0 when no labelled pixel lies in the box (an occluder), None without ground truth."""
    truth = getattr(frame, "sim_truth", None)
    if truth is None or box is None:
        return None
    seg = truth.seg
    h, w = seg.shape
    cx, cy, bw, bh = (float(c) for c in box)
    bx0, bx1, by0, by1 = cx - bw / 2, cx + bw / 2, cy - bh / 2, cy + bh / 2
    x0, x1 = int(max(0, bx0)), int(min(w, bx1 + 1))
    y0, y1 = int(max(0, by0)), int(min(h, by1 + 1))
    if x1 <= x0 or y1 <= y0:
        return None
    from nova.detection.simulated import _label_boxes

    labels = np.flatnonzero(np.bincount(seg[y0:y1, x0:x1].ravel()))
    labels = labels[labels > 0]
    if labels.size == 0:
        return 0
    if labels.size == 1:  # the only candidate wins whatever its IoU: no need for its full-image bounds
        return int(labels[0])
    _, bounds = _label_boxes(seg)
    best, best_iou = 0, -1.0
    for lab in labels:
        lx0, lx1, ly0, ly1 = (int(b) for b in bounds[lab])
        iw = max(0.0, min(bx1, lx1) - max(bx0, lx0))
        ih = max(0.0, min(by1, ly1) - max(by0, ly0))
        inter = iw * ih
        union = bw * bh + (lx1 - lx0) * (ly1 - ly0) - inter
        iou = inter / union if union > 0 else 0.0
        if iou > best_iou:
            best, best_iou = int(lab), iou
    return best


def camera_tilt_deg(vertical_offset_m: float, d_safe_m: float) -> float:
    """Downward camera tilt for a mission flown above the target (deg): half of atan(offset / d_safe), so the
    target stays inside the ±29° vertical field of view both from the ground at take-off (target slightly above
    the horizon) and from the offset (target atan(offset / d_safe) below it); 0 at the target's height."""
    return 0.0 if vertical_offset_m <= 0 else 0.5 * math.degrees(math.atan2(vertical_offset_m, d_safe_m))


def make_mission_world(name: str, seed: int = 0, render: bool = True, config: Optional[NovaConfig] = None,
                       render_rgb: bool = True, render_scale: float = 1.0, walking_decoys: Any = None):
    """(world, config) for a mission. The elevated mission (6 m above the target at d_safe 8 m) puts the target
    37° below the horizon, outside the forward camera's ±29° vertical field of view, so it flies with the camera
    tilted down by :func:`camera_tilt_deg` (18.4°) about the body y axis; the tilt goes into both the world's camera
    and the stack's extrinsics. Its reference ramp is stretched to offset / (2 m/s) = 3 s. Other missions keep the
    configured extrinsics and ramp. ``walking_decoys``: as :func:`nova.sim.world.make_world`'s."""
    from nova.sim.world import make_world

    config = config or NovaConfig()
    world = make_world(name, seed=seed, render=render, camera=config.camera, extrinsics=config.extrinsics,
                       render_rgb=render_rgb, render_scale=render_scale, walking_decoys=walking_decoys)
    tilt = camera_tilt_deg(world.vertical_offset_m, world.d_safe_m)
    if tilt == 0.0:
        return world, config
    a = math.radians(tilt) / 2
    q_tilt = np.array([math.cos(a), 0.0, math.sin(a), 0.0])  # about body y (FLU): forward axis pitches down
    q_BC = quat_mul(q_tilt, np.asarray(config.extrinsics.q_BC, dtype=float)).tolist()
    n = math.sqrt(sum(c * c for c in q_BC))
    data = config.model_dump(mode="json")
    data["extrinsics"]["q_BC"] = [c / n for c in q_BC]
    # A 6 m climb ramped over the default 1 s overshoots and drops the target out of the view: ramp at ≈ 2 m/s.
    data["control"]["reference"]["ramp_s"] = max(float(data["control"]["reference"]["ramp_s"]),
                                                 world.vertical_offset_m / 2.0)
    config = NovaConfig.from_dict(data)
    world = make_world(name, seed=seed, render=render, camera=config.camera, extrinsics=config.extrinsics,
                       render_rgb=render_rgb, render_scale=render_scale, walking_decoys=walking_decoys)
    return world, config


def _noisy_attitude(q: np.ndarray, sigma: float, rng: np.random.Generator) -> np.ndarray:
    """The flight controller's attitude: the true q_WB turned by a random rotation vector of std sigma (rad)."""
    if sigma <= 0:
        return q.copy()
    r = rng.normal(0.0, sigma, 3)
    a = float(np.linalg.norm(r))
    dq = np.array([1.0, 0.0, 0.0, 0.0]) if a < 1e-12 else np.concatenate([[math.cos(a / 2)],
                                                                          math.sin(a / 2) * r / a])
    out = quat_mul(q, dq)
    return out / np.linalg.norm(out)


def default_sensors(world: Any, config: NovaConfig, seed: int, detector_failures: Any = None):
    """The detector (the simulated one, or the configured network: ``perception.detector.backend``) and the
    relative-disparity backend (the simulated one, the configured network or None: ``perception.depth_network``) of
    :mod:`nova.detection` / :mod:`nova.depth`; ``detector_failures``: the
    simulated detector's failure model (:class:`nova.sim.sensing.DetectorFailureConfig`) or None (a network has
    its own failures)."""
    from nova.depth import SimulatedRelativeDisparity
    from nova.detection import SimulatedDetector

    ss = np.random.SeedSequence([seed, 7])
    det_seed, mono_seed = (int(s.generate_state(1)[0]) for s in ss.spawn(2))
    pc = config.perception.detector
    if pc.backend == "onnx":  # a real network on the rendered RGB (needs render_rgb)
        from nova.detection import neural_detector

        detector = neural_detector(pc)
    else:
        detector = SimulatedDetector(input_size=(pc.input_width, pc.input_height), seed=det_seed,
                                     failures=detector_failures)
    dn = config.perception.depth_network
    if dn.backend == "simulated":
        mono = SimulatedRelativeDisparity(seed=mono_seed)
    else:  # a real network on the rendered RGB (needs render_rgb), or none (the stereo depth alone)
        from nova.depth import depth_network

        mono = depth_network(dn)
    return detector, mono


PipelineFactory = Callable[[NovaConfig, Any, Any, PipelineSettings], Pipeline]


def _mission_pipeline(world: Any, config: NovaConfig, seed: int, factory: Optional[PipelineFactory],
                      detector: Any, relative_disparity: Any, detector_failures: Any = None) -> Pipeline:
    """The onboard stack for the mission: d_safe and the vertical offset are the world's; sensors default to the
    simulated ones."""
    if detector is None or relative_disparity is None:
        d, m = default_sensors(world, config, seed, detector_failures)
        detector = detector or d
        relative_disparity = relative_disparity or m
    settings = config.pipeline.model_copy(update={"d_safe_m": float(world.d_safe_m),
                                                  "vertical_offset_m": float(world.vertical_offset_m)})
    factory = factory or (lambda c, det, mono, s: Pipeline(c, det, mono, s))
    return factory(config, detector, relative_disparity, settings)


def _every(rate_hz: float, plant_hz: float) -> int:
    return max(1, int(round(plant_hz / rate_hz)))


@dataclass(frozen=True)
class Clock:
    """Every loop's period in ticks of the integer plant clock: the stack's rates (camera, IMU, control) are its
    configuration's, the simulator's own (plant, attitude messages, recording) are :class:`SimConfig`'s."""

    plant_hz: float
    camera_hz: float
    imu: int
    attitude: int
    control: int
    clearance: int
    record: int
    latency: int
    """The perception latency (ticks)."""

    @staticmethod
    def of(config: NovaConfig, sim: SimConfig) -> "Clock":
        plant_hz = sim.rates.plant_hz
        imu = _every(config.imu.rate_hz, plant_hz)
        fc = sim.sensing.attitude
        attitude_hz = sim.rates.attitude_hz if fc is None else fc.rate_hz
        return Clock(plant_hz=plant_hz, camera_hz=config.camera.rate_hz, imu=imu,
                     attitude=_every(attitude_hz, plant_hz), control=_every(config.control.rate_hz, plant_hz),
                     clearance=imu, record=_every(sim.rates.record_hz, plant_hz),
                     latency=int(round(sim.perception_latency_s * plant_hz)))

    @property
    def dt(self) -> float:
        return 1.0 / self.plant_hz

    def camera_tick(self, k: int) -> int:
        """The tick of the k-th camera frame."""
        return int(round(k * self.plant_hz / self.camera_hz))

    def ticks(self, seconds: float) -> int:
        """A delay (s) in plant ticks, rounded."""
        return int(round(seconds * self.plant_hz))

    def next_periodic(self, i: int) -> int:
        """The first tick after i on which a periodic loop runs."""
        return min((i // e + 1) * e for e in (self.imu, self.attitude, self.control, self.clearance, self.record))


class _Delayed:
    """Messages delivered in order at their arrival tick (a message never overtakes the one before it)."""

    def __init__(self) -> None:
        self.pending: deque = deque()

    def push(self, tick: int, item: Any) -> None:
        if self.pending:
            tick = max(tick, self.pending[-1][0])
        self.pending.append((tick, item))

    def arrivals(self, i: int):
        while self.pending and self.pending[0][0] <= i:
            yield self.pending.popleft()[1]

    def next_event(self, i: int) -> Optional[int]:
        return max(self.pending[0][0], i + 1) if self.pending else None


class _Camera:
    """Frames captured at the camera rate, delivered to the pipeline after the perception latency (the clock's,
    or one per frame with ``sensing.timing``), in order."""

    def __init__(self, clock: Clock) -> None:
        self.clock = clock
        self.k = 0
        self.next_tick = 0
        self.pending: deque = deque()

    def capture(self, i: int, frame: Any, truth_p_T: np.ndarray, latency_ticks: Optional[int] = None,
                t_capture: Optional[float] = None) -> None:
        arrival = i + (self.clock.latency if latency_ticks is None else latency_ticks)
        if self.pending:
            arrival = max(arrival, self.pending[-1][0])
        self.pending.append((arrival, frame, truth_p_T, frame.t if t_capture is None else t_capture))
        self.skip()

    def skip(self) -> None:
        """The frame of this camera tick was lost (or is queued): schedule the next one."""
        self.k += 1
        self.next_tick = self.clock.camera_tick(self.k)

    def arrivals(self, i: int):
        """(frame, true p_T at its capture, true capture time) of the frames that have arrived by tick i."""
        while self.pending and self.pending[0][0] <= i:
            _, frame, truth_p_T, t_capture = self.pending.popleft()
            yield frame, truth_p_T, t_capture

    def next_event(self, i: int) -> Optional[int]:
        """The next tick after i with a capture or an arrival (None: none scheduled)."""
        nxt = [self.next_tick] if self.next_tick > i else []
        if self.pending:
            nxt.append(max(self.pending[0][0], i + 1))
        return min(nxt) if nxt else None


class _Contacts:
    """Clearance, collisions and ground strikes (ground truth, metrics only)."""

    def __init__(self, plant: PlantConfig) -> None:
        self.radius_m = plant.drone_radius_m
        self.strike_mps = plant.ground_strike_mps
        self.collisions = 0
        self.ground_strikes = 0
        self.min_clearance_m = math.inf
        self.last_clearance_m = math.inf
        self._in_contact = False
        self._on_ground = True
        self._last_vz = 0.0

    def check(self, clearance_m: float, st: Any) -> None:
        """The drone's centre is clearance_m from the nearest obstacle surface."""
        clear = clearance_m - self.radius_m
        self.last_clearance_m = clear
        self.min_clearance_m = min(self.min_clearance_m, clear)
        if clear < 0 and not self._in_contact:
            self.collisions += 1
        self._in_contact = clear < 0
        # The plant stops on the ground at any speed; a touch-down faster than ground_strike_mps (the descent
        # speed one check, 5 ms, before the contact) is a crash, not a landing.
        if st.on_ground and not self._on_ground and self._last_vz < -self.strike_mps:
            self.ground_strikes += 1
            self.collisions += 1
        self._on_ground = st.on_ground
        self._last_vz = float(st.v_W[2])


_LOG_FIELDS = ("t", "p_W", "v_W", "a_W", "q_WB", "target_p_W", "target_v_W", "mode", "stale", "locked", "p_T_est",
               "thrust_N", "clearance", "nmpc_status", "rates_cmd", "v_W_est", "v_W_std_est", "fc_yaw_error")


def _horizontal_std(pipeline: Any) -> float:
    """The world-velocity filter's horizontal std (m/s; what the trail goal and the hold's brake are gated on), NaN
    for a pipeline without one (test stand-ins)."""
    wv = getattr(pipeline, "world_velocity", None)
    return float(wv.horizontal_std()) if wv is not None else float("nan")


def _record(log: Dict[str, list], t: float, st: Any, target: Any, cmd: Command, pipeline: Pipeline,
            clearance_m: float, fc_yaw_error_rad: float = 0.0) -> None:
    """One ground-truth log row (metrics, plots); ``fc_yaw_error``: the flight controller's heading error (rad,
    sensing.attitude; 0 without it): T is W turned by it about z."""
    row = {"t": t, "p_W": st.p_W, "v_W": st.v_W, "a_W": st.a_W, "q_WB": st.q_WB,
           "target_p_W": np.asarray(target.p_W, dtype=float), "target_v_W": np.asarray(target.v_W, dtype=float),
           "mode": cmd.mode, "stale": pipeline.acquired and pipeline.is_stale(t), "locked": pipeline.locked(t),
           "p_T_est": pipeline.estimator.state()[0] if pipeline.acquired else np.full(3, np.nan),
           "thrust_N": cmd.thrust_N, "nmpc_status": cmd.nmpc_status,
           "rates_cmd": np.asarray(cmd.body_rates, dtype=float), "clearance": clearance_m,
           "v_W_est": np.asarray(pipeline.v_W_est, dtype=float), "v_W_std_est": _horizontal_std(pipeline),
           "fc_yaw_error": fc_yaw_error_rad}
    for k in _LOG_FIELDS:
        log[k].append(row[k])


def _frame_record(frame: Any, rep: Any, t_arrival: float, truth_p_T: np.ndarray,
                  t_capture: Optional[float] = None) -> dict:
    """One processed frame for the metrics (detection rate, identity switches) and the plots; ``t`` is the true
    capture time (the frame's own stamp may carry the timing model's errors)."""
    chosen = rep.chosen
    return {"t": frame.t if t_capture is None else t_capture, "t_arrival": t_arrival, "accepted": bool(rep.accepted),
            "identity": frame_identity(frame, chosen.box) if chosen is not None else None,
            "crop": tuple(int(c) for c in rep.crop), "n_detections": len(rep.detections),
            "box": tuple(float(c) for c in chosen.box) if chosen is not None else None,
            "reason": rep.reason, "n_obstacles": int(len(rep.obstacles_T)), "depth_m": rep.depth_m,
            "p_T_measured": rep.p_T_measured, "p_T_true": truth_p_T, "odometry": rep.odometry}


def _dropped_frame_record(t_capture: float, truth_p_T: np.ndarray) -> dict:
    """A camera frame lost before the pipeline (sensing.timing): a frame without a detection for the metrics."""
    return {"t": t_capture, "t_arrival": None, "accepted": False, "identity": None, "crop": None,
            "n_detections": 0, "box": None, "reason": "dropped (sensing.timing)", "n_obstacles": 0,
            "depth_m": None, "p_T_measured": None, "p_T_true": truth_p_T, "odometry": None}


class _Flight:
    """The closed loop of one mission on the integer clock (module docstring): sensors → pipeline → command →
    inner loop → plant, with the ground-truth log."""

    def __init__(self, world: Any, pipeline: Pipeline, plant: Plant, inner: InnerLoop, imu: SimulatedImu,
                 clock: Clock, sim: SimConfig, rng_attitude: np.random.Generator,
                 frame_callback: Optional[Callable[[Any, Any], None]], recorder: Any = None,
                 sensing_rngs: Optional[List[np.random.Generator]] = None) -> None:
        self.world, self.pipeline, self.plant, self.inner, self.imu = world, pipeline, plant, inner, imu
        self.clock, self.sim, self.rng_attitude = clock, sim, rng_attitude
        self.frame_callback = frame_callback
        self.recorder = recorder
        self.camera = _Camera(clock)
        self.fc_attitude: Optional[FlightControllerAttitude] = None
        self.timing: Optional[SensorTiming] = None
        self.attitude_msgs = _Delayed()
        if sensing_rngs is not None:
            if sim.sensing.attitude is not None:
                self.fc_attitude = FlightControllerAttitude(sim.sensing.attitude, sensing_rngs[0])
            if sim.sensing.timing is not None:
                self.timing = SensorTiming(sim.sensing.timing, sensing_rngs[1], sensing_rngs[2])
        self.dropped_frames = 0
        self.lost_imu_samples = 0
        self.contacts = _Contacts(sim.plant)
        self.cmd = Command.idle(0.0)
        self.log: Dict[str, list] = {k: [] for k in _LOG_FIELDS}
        self.frames: List[dict] = []
        self.prof = {"world_observe": 0.0, "pipeline_frame": 0.0, "pipeline_control": 0.0, "pipeline_imu": 0.0,
                     "plant": 0.0, "clearance": 0.0}
        self.disturb: Optional[Callable[[float, Plant], None]] = None

    def fly(self, n_steps: int, stop: Optional[Callable[[float, Plant], bool]], bar: Any) -> int:
        """Ticks 0 … n_steps (or until ``stop(t, plant)`` on a record tick); returns the last tick."""
        clock, pc = self.clock, time.perf_counter
        i = 0
        while True:
            t = i * clock.dt
            st = self.plant.state
            self._sense(i, t, st)
            if i % clock.control == 0:
                t0 = pc()
                self.cmd = self.pipeline.control(t)
                self.prof["pipeline_control"] += pc() - t0
                if self.recorder is not None:
                    self.recorder.on_control(t, st, self.cmd)
            if i % clock.clearance == 0:
                t0 = pc()
                clearance = float(self.world.clearance(st.p_W, t))
                self.prof["clearance"] += pc() - t0
                self.contacts.check(clearance, st)
                if self.recorder is not None:
                    self.recorder.on_clearance(t, self.contacts.last_clearance_m, st)
            if i % clock.record == 0:
                _record(self.log, t, st, self.world.target_state(t), self.cmd, self.pipeline,
                        self.contacts.last_clearance_m,
                        self.fc_attitude.yaw_error_rad if self.fc_attitude is not None else 0.0)
                if bar is not None and len(self.log["t"]) % 25 == 0:
                    bar.update(round(t - bar.n, 2))
                if self.disturb is not None:
                    self.disturb(t, self.plant)
                if stop is not None and stop(t, self.plant):
                    return i
            if i == n_steps:
                return i
            i = self._advance(i, n_steps)

    def _sense(self, i: int, t: float, st: Any) -> None:
        """The IMU, attitude and camera ticks at i; the frames that arrive at i go through the pipeline."""
        clock, pc, pipeline = self.clock, time.perf_counter, self.pipeline
        if i % clock.imu == 0:
            t0 = pc()
            sample = self.imu.sample(t, st)
            if self.timing is not None and self.timing.imu_lost():
                self.lost_imu_samples += 1
            else:
                pipeline.on_imu(sample)
            self.prof["pipeline_imu"] += pc() - t0
        if i % clock.attitude == 0:
            if self.fc_attitude is None:
                pipeline.on_attitude(t, _noisy_attitude(st.q_WB, self.sim.imu.attitude_noise_rad,
                                                        self.rng_attitude))
            else:
                q, latency_s = self.fc_attitude.publish(t, st.q_WB)
                self.attitude_msgs.push(i + clock.ticks(latency_s), (t, q))
        for stamp, q in self.attitude_msgs.arrivals(i):
            pipeline.on_attitude(stamp, q)
        if i == self.camera.next_tick:
            truth_p_T = st.p_W - np.asarray(self.world.target_state(t).p_W, dtype=float)  # metrics only
            timing = self.timing.frame(t) if self.timing is not None else None
            if timing is not None and timing.dropped:
                self.dropped_frames += 1
                self.camera.skip()
                self.frames.append(_dropped_frame_record(t, truth_p_T))
            else:
                t0 = pc()
                frame = self.world.observe(t, st.p_W, st.q_WB)
                self.prof["world_observe"] += pc() - t0
                if timing is None:
                    self.camera.capture(i, frame, truth_p_T)
                else:
                    self.camera.capture(i, replace(frame, t=timing.stamp_s), truth_p_T,
                                        clock.ticks(timing.latency_s), t_capture=t)
        for frame, truth_p_T, t_capture in self.camera.arrivals(i):
            t0 = pc()
            rep = pipeline.on_frame(frame)
            self.prof["pipeline_frame"] += pc() - t0
            if self.frame_callback is not None:
                self.frame_callback(frame, rep)
            self.frames.append(_frame_record(frame, rep, t, truth_p_T, t_capture))

    def _advance(self, i: int, n_steps: int) -> int:
        """Nothing happens before the next scheduled tick: advance the plant (and its inner loop) to it."""
        nxt = min(self.clock.next_periodic(i), n_steps)
        for event in (self.camera.next_event(i), self.attitude_msgs.next_event(i)):
            if event is not None:
                nxt = min(nxt, event)
        t0 = time.perf_counter()
        cmd = self.cmd
        self.plant.advance(nxt - i, self.clock.dt, self.inner, cmd.thrust_N, cmd.body_rates, armed=cmd.armed)
        self.prof["plant"] += time.perf_counter() - t0
        return nxt


def _progress_bar(world: Any, duration_s: float):
    from tqdm import tqdm

    return tqdm(total=round(duration_s, 2), unit="sim s", desc=getattr(world, "name", "mission"),
                bar_format="{l_bar}{bar}| {n:.1f}/{total:.1f} sim s [{elapsed}<{remaining}]")


def run_mission(
    world: Any,
    seed: int = 0,
    duration_s: Optional[float] = None,
    config: Optional[NovaConfig] = None,
    sim: SimConfig = SimConfig(),
    *,
    pipeline_factory: Optional[PipelineFactory] = None,
    detector: Any = None,
    relative_disparity: Any = None,
    progress: bool = False,
    stop: Optional[Callable[[float, "Plant"], bool]] = None,
    frame_callback: Optional[Callable[[Any, Any], None]] = None,
    recorder: Any = None,
    disturb: Optional[Callable[[float, "Plant"], None]] = None,
) -> MissionResult:
    """Fly one mission in ``world`` (a :class:`nova.sim.world.World` or anything with its interface).

    ``config``: the onboard stack's configuration (d_safe and the vertical offset are taken from the world; the
    camera, IMU and control rates are its ``camera.rate_hz``, ``imu.rate_hz`` and ``control.rate_hz``).
    ``pipeline_factory`` lets tests inject fakes; by default the native stack is used.
    ``frame_callback(frame, report)`` sees every processed camera frame (e.g. :class:`nova.sim.video.OnboardVideo`).
    ``recorder`` (a :class:`nova.sim.postmortem.FlightRecorder`) records what a collision post-mortem needs.
    ``disturb(t, plant)`` is called on every record tick (``sim.record_hz``) before the plant moves on: a change
    of the simulated vehicle mid-run (a fault campaign's degraded motor, :mod:`nova.campaigns.faults`).
    """
    config = config or NovaConfig()
    if sim.tuned_ukf_noise:
        config = with_sim_ukf_noise(config, sim.ukf_noise)
    duration_s = float(world.default_duration_s if duration_s is None else duration_s)
    if not duration_s > 0:
        raise ValueError(f"duration must be > 0 s, got {duration_s}")
    rng_plant, rng_imu, rng_att = (np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(3))
    pipeline = _mission_pipeline(world, config, seed, pipeline_factory, detector, relative_disparity,
                                 sim.sensing.detector)
    if recorder is not None:
        recorder.attach(pipeline, world, config, sim)
    clock = Clock.of(config, sim)
    p0, yaw0 = world.drone_start()
    plant, inner = flight_vehicle(config.control.vehicle, sim.plant, sim.inner_loop, p0, yaw0, rng_plant)
    # The sensing models draw from their own streams, so the ideal profile's draws are those of before them.
    sensing_rngs = [np.random.default_rng(s) for s in np.random.SeedSequence([seed, 15]).spawn(3)]
    flight = _Flight(world, pipeline, plant, inner,
                     SimulatedImu(sim.imu, config.imu.rate_hz, rng_imu), clock, sim, rng_att, frame_callback,
                     recorder, sensing_rngs)
    flight.disturb = disturb
    bar = _progress_bar(world, duration_s) if progress else None
    wall0 = time.perf_counter()
    n_steps = flight.fly(int(round(duration_s * clock.plant_hz)), stop, bar)
    wall = time.perf_counter() - wall0
    if bar is not None:
        bar.update(round(n_steps * clock.dt - bar.n, 2))
        bar.close()
    return _result(world, seed, sim, flight, n_steps, wall)


def _result(world: Any, seed: int, sim: SimConfig, flight: _Flight, n_steps: int, wall: float) -> MissionResult:
    """Metrics, profile and diagnostics of a flown mission."""
    arr = {k: np.asarray(v) for k, v in flight.log.items()}
    pipeline, clock, contacts = flight.pipeline, flight.clock, flight.contacts
    t_start = 0.0
    if sim.metrics_start == "acquisition":
        t_start = (pipeline.t_acquired if pipeline.t_acquired is not None else math.inf) + sim.settle_s
    min_clear = contacts.min_clearance_m
    metrics = compute_metrics(arr, flight.frames, world.d_safe_m, n_steps * clock.dt, wall, clock.record * clock.dt,
                              contacts.collisions, min_clear if math.isfinite(min_clear) else float("nan"), t_start,
                              ground_strikes=contacts.ground_strikes)
    prof = dict(flight.prof)
    prof["total"] = wall
    prof["other"] = wall - sum(v for k, v in prof.items() if k != "total")
    if hasattr(world, "render_stats"):
        prof.update({f"render_{k}": float(v) for k, v in dict(world.render_stats).items()
                     if isinstance(v, (int, float))})
    return MissionResult(name=getattr(world, "name", "mission"), seed=seed, metrics=metrics, log=arr,
                         frames=flight.frames, profile=prof, d_safe_m=world.d_safe_m, world=world,
                         counters=dict(pipeline.counters), diagnostics=_diagnostics(arr, t_start, flight),
                         recording=flight.recorder)


BLIND_MIN_SPEED_MPS = 2.0
"""``blind_flight_s`` counts flight faster than this over the ground (m/s)."""


def _blind_flight_s(log: Dict[str, np.ndarray], sel: np.ndarray, camera: Any) -> float:
    """Seconds flown faster than BLIND_MIN_SPEED_MPS over the ground with the true horizontal velocity outside the
    camera's horizontal field of view (its optical axis projected on the ground; half angle atan(min(cx, W − cx) /
    fx)): where the drone went without looking (docs/control.md, "Look where you go")."""
    t = np.asarray(log["t"], dtype=float)[sel]
    if len(t) < 2:
        return 0.0
    v = np.asarray(log["v_W"], dtype=float)[sel][:, :2]
    axis = (rotation_matrix(np.asarray(log["q_WB"], dtype=float)[sel]) @ camera.R_BC[:, 2])[:, :2]
    cx, width = float(camera.cx), float(camera.image_size[0])
    half = math.atan(min(cx, width - cx) / float(camera.fx))
    cross = axis[:, 0] * v[:, 1] - axis[:, 1] * v[:, 0]
    dot = np.einsum("ij,ij->i", axis, v)
    blind = (np.hypot(v[:, 0], v[:, 1]) > BLIND_MIN_SPEED_MPS) & (np.abs(np.arctan2(cross, dot)) > half)
    dt = np.diff(t, append=t[-1] + float(np.median(np.diff(t))))
    return round(float(np.sum(dt[blind])), 2)


def _diagnostics(log: Dict[str, np.ndarray], t_start: float, flight: Optional[_Flight] = None) -> Dict[str, Any]:
    """RMSE per axis (T axes: W turned by the flight controller's heading error, if any) of the drone's estimated
    velocity over the ground, v_W, from the first lock on (docs/estimation.md, "Degenerate corridors"); the
    accepted detections after the first lock that were not the target; the seconds flown fast where the camera
    did not look (``blind_flight_s``); with the sensing models, what they did
    (frames and IMU samples lost, the flight controller's final yaw error)."""
    out: Dict[str, Any] = {}
    if flight is not None:
        after = [f for f in flight.frames if f["t"] >= t_start and f["accepted"]]
        # Accepted boxes that are not the target: on no labelled pixel (a false box on a structure or the
        # background; the identity metrics do not count them) or on a decoy.
        out["accepted_unlabelled_frames"] = sum(1 for f in after if f["identity"] == 0)
        out["accepted_decoy_frames"] = sum(1 for f in after if (f["identity"] or 0) >= 2)
        if flight.timing is not None:
            out["sensing_dropped_frames"] = flight.dropped_frames
            out["sensing_lost_imu_samples"] = flight.lost_imu_samples
        if flight.fc_attitude is not None:
            out["sensing_fc_yaw_error_deg"] = round(math.degrees(flight.fc_attitude.yaw_error_rad), 3)
    sel = log["t"] >= t_start
    if flight is not None and "q_WB" in log and np.any(sel):
        out["blind_flight_s"] = _blind_flight_s(log, sel, flight.pipeline.camera)
    v_true = log["v_W"][sel]
    if "fc_yaw_error" in log:  # the estimate is in T, W turned by the flight controller's heading error
        psi = np.asarray(log["fc_yaw_error"], dtype=float)[sel]
        c, s = np.cos(psi), np.sin(psi)
        v_true = np.stack([c * v_true[:, 0] - s * v_true[:, 1], s * v_true[:, 0] + c * v_true[:, 1], v_true[:, 2]], 1)
    err = log["v_W_est"][sel] - v_true
    ok = np.all(np.isfinite(err), axis=1)
    std_h = np.asarray(log["v_W_std_est"], dtype=float)[sel][ok] if "v_W_std_est" in log else None
    err = err[ok]
    if not len(err):
        return out
    out["v_W_rmse_mps"] = [round(float(v), 3) for v in np.sqrt(np.mean(err ** 2, axis=0))]
    e_h = np.hypot(err[:, 0], err[:, 1])
    out["v_W_horizontal_error_max_mps"] = round(float(e_h.max()), 3)
    if std_h is not None and np.all(std_h > 0):
        # The filter's honesty: how often its horizontal error passes twice its own (larger-axis) std; at most
        # e^−2 = 13.5 % of the time for a consistent 2-D Gaussian estimate.
        out["v_W_beyond_2std_frac"] = round(float(np.mean(e_h > 2.0 * std_h)), 4)
    return out
