"""The closed-loop mission runner: world + plant + inner loop + IMU around the onboard :class:`nova.pipeline.Pipeline`.

One integer clock at the plant rate (1 kHz) schedules everything, so a run is deterministic for a seed:

    every plant tick      inner rate loop → motor commands → plant step
    every IMU tick        IMU sample (true state + noise + bias) → pipeline.on_imu
    every attitude tick   flight-controller attitude (true + noise) → pipeline.on_attitude
    every camera tick     world.observe(pose) → frame queued; delivered to pipeline.on_frame after the latency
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
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Dict, List, Optional, Tuple

import numpy as np

from nova.config import NovaConfig
from nova.pipeline import Pipeline, PipelineSettings
from nova.sim.config import SimConfig, with_sim_ukf_noise
from nova.sim.imu import SimulatedImu
from nova.sim.metrics import compute_metrics, markdown_table
from nova.sim.vehicle import InnerLoop, Plant

__all__ = ["MissionResult", "frame_identity", "make_mission_world", "run_mission"]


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
                       render_rgb: bool = True, render_scale: float = 1.0):
    """(world, config) for a mission. The elevated mission (6 m above the target at d_safe 8 m) puts the target
    37° below the horizon, outside the forward camera's ±29° vertical field of view, so it flies with the camera
    tilted down by :func:`camera_tilt_deg` (18.4°) about the body y axis; the tilt goes into both the world's camera
    and the stack's extrinsics. Its reference ramp is stretched to offset / (2 m/s) = 3 s. Other missions keep the
    configured extrinsics and ramp."""
    from nova.sim.world import make_world

    config = config or NovaConfig()
    world = make_world(name, seed=seed, render=render, camera=config.camera, extrinsics=config.extrinsics,
                       render_rgb=render_rgb, render_scale=render_scale)
    tilt = camera_tilt_deg(world.vertical_offset_m, world.d_safe_m)
    if tilt == 0.0:
        return world, config
    a = math.radians(tilt) / 2
    q_tilt = np.array([math.cos(a), 0.0, math.sin(a), 0.0])  # about body y (FLU): forward axis pitches down
    q = np.asarray(config.extrinsics.q_BC, dtype=float)
    w0, x0, y0, z0 = q_tilt
    w1, x1, y1, z1 = q
    q_BC = [w0 * w1 - x0 * x1 - y0 * y1 - z0 * z1, w0 * x1 + x0 * w1 + y0 * z1 - z0 * y1,
            w0 * y1 - x0 * z1 + y0 * w1 + z0 * x1, w0 * z1 + x0 * y1 - y0 * x1 + z0 * w1]
    n = math.sqrt(sum(c * c for c in q_BC))
    data = config.model_dump(mode="json")
    data["extrinsics"]["q_BC"] = [c / n for c in q_BC]
    # A 6 m climb ramped over the default 1 s overshoots and drops the target out of the view: ramp at ≈ 2 m/s.
    data["control"]["reference"]["ramp_s"] = max(float(data["control"]["reference"]["ramp_s"]),
                                                 world.vertical_offset_m / 2.0)
    config = NovaConfig.from_dict(data)
    world = make_world(name, seed=seed, render=render, camera=config.camera, extrinsics=config.extrinsics,
                       render_rgb=render_rgb, render_scale=render_scale)
    return world, config


def _every(rate_hz: float, plant_hz: float) -> int:
    return max(1, int(round(plant_hz / rate_hz)))


def _noisy_attitude(q: np.ndarray, sigma: float, rng: np.random.Generator) -> np.ndarray:
    if sigma <= 0:
        return q.copy()
    r = rng.normal(0.0, sigma, 3)
    a = float(np.linalg.norm(r))
    dq = np.array([1.0, 0.0, 0.0, 0.0]) if a < 1e-12 else np.concatenate([[math.cos(a / 2)],
                                                                          math.sin(a / 2) * r / a])
    w, x, y, z = q
    bw, bx, by, bz = dq
    out = np.array([
        w * bw - x * bx - y * by - z * bz,
        w * bx + x * bw + y * bz - z * by,
        w * by - x * bz + y * bw + z * bx,
        w * bz + x * by - y * bx + z * bw,
    ])
    return out / np.linalg.norm(out)


def default_sensors(world: Any, config: NovaConfig, seed: int):
    """The simulated detector and relative-disparity backend of :mod:`nova.detection` / :mod:`nova.depth`."""
    from nova.depth import SimulatedRelativeDisparity
    from nova.detection import SimulatedDetector

    ss = np.random.SeedSequence([seed, 7])
    det_seed, mono_seed = (int(s.generate_state(1)[0]) for s in ss.spawn(2))
    pc = config.perception.detector
    detector = SimulatedDetector(input_size=(pc.input_width, pc.input_height), seed=det_seed)
    mono = SimulatedRelativeDisparity(seed=mono_seed)
    return detector, mono


def run_mission(
    world: Any,
    seed: int = 0,
    duration_s: Optional[float] = None,
    config: Optional[NovaConfig] = None,
    sim: SimConfig = SimConfig(),
    *,
    pipeline_factory: Optional[Callable[[NovaConfig, Any, Any, PipelineSettings], Pipeline]] = None,
    detector: Any = None,
    relative_disparity: Any = None,
    progress: bool = False,
    stop: Optional[Callable[[float, "Plant"], bool]] = None,
    frame_callback: Optional[Callable[[Any, Any], None]] = None,
    recorder: Any = None,
) -> MissionResult:
    """Fly one mission in ``world`` (a :class:`nova.sim.world.World` or anything with its interface).

    ``config``: the onboard stack's configuration (d_safe and the vertical offset are taken from the world).
    ``pipeline_factory`` lets tests inject fakes; by default the native stack is used.
    ``frame_callback(frame, report)`` sees every processed camera frame (e.g. :class:`nova.sim.video.OnboardVideo`).
    ``recorder`` (a :class:`nova.sim.postmortem.FlightRecorder`) records what a collision post-mortem needs.
    """
    config = config or NovaConfig()
    if sim.tuned_ukf_noise:
        config = with_sim_ukf_noise(config)
    duration_s = float(world.default_duration_s if duration_s is None else duration_s)
    if not duration_s > 0:
        raise ValueError(f"duration must be > 0 s, got {duration_s}")
    ss = np.random.SeedSequence(seed)
    rng_plant, rng_imu, rng_att = (np.random.default_rng(s) for s in ss.spawn(3))
    if detector is None or relative_disparity is None:
        d, m = default_sensors(world, config, seed)
        detector = detector or d
        relative_disparity = relative_disparity or m
    settings = config.pipeline.model_copy(update={"d_safe_m": float(world.d_safe_m),
                                                  "vertical_offset_m": float(world.vertical_offset_m)})
    factory = pipeline_factory or (lambda c, det, mono, s: Pipeline(c, det, mono, s))
    pipeline = factory(config, detector, relative_disparity, settings)
    if recorder is not None:
        recorder.attach(pipeline, world, config, sim)

    rates = sim.rates
    plant_hz = rates.plant_hz
    dt = 1.0 / plant_hz
    p0, yaw0 = world.drone_start()
    plant = Plant(config.control.vehicle, sim.plant, p0, yaw0, rng_plant)
    inner = InnerLoop(config.control.vehicle, sim.inner_loop)
    imu = SimulatedImu(sim.imu, rates.imu_hz, rng_imu)
    n_steps = int(round(duration_s * plant_hz))
    imu_every = _every(rates.imu_hz, plant_hz)
    ctl_every = _every(rates.control_hz, plant_hz)
    att_every = _every(rates.attitude_hz, plant_hz)
    rec_every = _every(rates.record_hz, plant_hz)
    clr_every = imu_every
    latency_ticks = int(round(sim.perception_latency_s * plant_hz))
    cam_k = 0
    next_cam = 0
    pending: deque = deque()

    from nova.pipeline import Command

    cmd = Command(0.0, 0.0, 0.0, np.zeros(3), armed=False, mode="idle")
    radius = sim.plant.drone_radius_m
    log: Dict[str, list] = {k: [] for k in ("t", "p_W", "v_W", "a_W", "q_WB", "target_p_W", "target_v_W",
                                             "mode", "stale", "locked", "p_T_est", "thrust_N", "clearance",
                                             "nmpc_status", "rates_cmd", "v_W_est")}
    frames: List[dict] = []
    prof = {"world_observe": 0.0, "pipeline_frame": 0.0, "pipeline_control": 0.0, "pipeline_imu": 0.0,
            "plant": 0.0, "clearance": 0.0}
    collisions = 0
    ground_strikes = 0
    on_ground = True
    last_vz = 0.0
    strike_mps = sim.plant.ground_strike_mps
    in_contact = False
    min_clear = math.inf
    last_clear = math.inf
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=round(duration_s, 2), unit="sim s", desc=getattr(world, "name", "mission"),
                   bar_format="{l_bar}{bar}| {n:.1f}/{total:.1f} sim s [{elapsed}<{remaining}]")
    pc = time.perf_counter
    wall0 = pc()
    every = (imu_every, att_every, ctl_every, clr_every, rec_every)
    i = 0
    while True:
        t = i * dt
        st = plant.state
        if i % imu_every == 0:
            t0 = pc()
            pipeline.on_imu(imu.sample(t, st))
            prof["pipeline_imu"] += pc() - t0
        if i % att_every == 0:
            pipeline.on_attitude(t, _noisy_attitude(st.q_WB, sim.imu.attitude_noise_rad, rng_att))
        if i == next_cam:
            t0 = pc()
            frame = world.observe(t, st.p_W, st.q_WB)
            prof["world_observe"] += pc() - t0
            truth_p_T = st.p_W - np.asarray(world.target_state(t).p_W, dtype=float)  # metrics only
            pending.append((i + latency_ticks, frame, truth_p_T))
            cam_k += 1
            next_cam = int(round(cam_k * plant_hz / rates.camera_hz))
        while pending and pending[0][0] <= i:
            _, frame, truth_p_T = pending.popleft()
            t0 = pc()
            rep = pipeline.on_frame(frame)
            prof["pipeline_frame"] += pc() - t0
            if frame_callback is not None:
                frame_callback(frame, rep)
            ident = frame_identity(frame, rep.chosen.box) if rep.chosen is not None else None
            frames.append({"t": frame.t, "t_arrival": t, "accepted": bool(rep.accepted), "identity": ident,
                           "crop": tuple(int(c) for c in rep.crop), "n_detections": len(rep.detections),
                           "box": tuple(float(c) for c in rep.chosen.box) if rep.chosen is not None else None,
                           "reason": rep.reason, "n_obstacles": int(len(rep.obstacles_T)),
                           "depth_m": rep.depth_m, "p_T_measured": rep.p_T_measured, "p_T_true": truth_p_T,
                           "odometry": getattr(rep, "odometry", "")})
        if i % ctl_every == 0:
            t0 = pc()
            cmd = pipeline.control(t)
            prof["pipeline_control"] += pc() - t0
            if recorder is not None:
                recorder.on_control(t, st, cmd)
        if i % clr_every == 0:
            t0 = pc()
            last_clear = float(world.clearance(st.p_W)) - radius
            prof["clearance"] += pc() - t0
            min_clear = min(min_clear, last_clear)
            if recorder is not None:
                recorder.on_clearance(t, last_clear, st)
            if last_clear < 0 and not in_contact:
                collisions += 1
            in_contact = last_clear < 0
            # The plant stops on the ground at any speed; a touch-down faster than ground_strike_mps (the descent
            # speed one check, 5 ms, before the contact) is a crash, not a landing.
            if st.on_ground and not on_ground and last_vz < -strike_mps:
                ground_strikes += 1
                collisions += 1
            on_ground = st.on_ground
            last_vz = float(st.v_W[2])
        if i % rec_every == 0:
            ts = world.target_state(t)
            log["t"].append(t)
            log["p_W"].append(st.p_W)
            log["v_W"].append(st.v_W)
            log["a_W"].append(st.a_W)
            log["q_WB"].append(st.q_WB)
            log["target_p_W"].append(np.asarray(ts.p_W, dtype=float))
            log["target_v_W"].append(np.asarray(ts.v_W, dtype=float))
            log["mode"].append(cmd.mode)
            log["stale"].append(pipeline.acquired and pipeline.is_stale(t))
            log["locked"].append(pipeline.locked(t))
            log["p_T_est"].append(pipeline.estimator.state()[0] if pipeline.acquired else np.full(3, np.nan))
            log["thrust_N"].append(cmd.thrust_N)
            log["nmpc_status"].append(cmd.nmpc_status)
            log["rates_cmd"].append(np.asarray(cmd.body_rates, dtype=float))
            log["clearance"].append(last_clear)
            log["v_W_est"].append(np.asarray(getattr(pipeline, "v_W_est", np.full(3, np.nan)), dtype=float))
            if bar is not None and len(log["t"]) % 25 == 0:
                bar.update(round(t - bar.n, 2))
            if stop is not None and stop(t, plant):
                n_steps = i
                break
        if i == n_steps:
            break
        # Nothing above happens before the next scheduled tick: advance the plant (and its inner loop) to it.
        nxt = min(min((i // e + 1) * e for e in every), n_steps)
        if next_cam > i:
            nxt = min(nxt, next_cam)
        if pending:
            nxt = min(nxt, max(pending[0][0], i + 1))
        t0 = pc()
        plant.advance(nxt - i, dt, inner, cmd.thrust_N, cmd.body_rates, armed=cmd.armed)
        prof["plant"] += pc() - t0
        i = nxt
    wall = pc() - wall0
    if bar is not None:
        bar.update(round(n_steps * dt - bar.n, 2))
        bar.close()
    arr = {k: np.asarray(v) for k, v in log.items()}
    t_start = 0.0
    if sim.metrics_start == "acquisition":
        t_start = (pipeline.t_acquired if pipeline.t_acquired is not None else math.inf) + sim.settle_s
    sim_s = n_steps * dt
    metrics = compute_metrics(arr, frames, world.d_safe_m, sim_s, wall, rec_every * dt, collisions,
                              min_clear if math.isfinite(min_clear) else float("nan"), t_start,
                              ground_strikes=ground_strikes)
    prof["total"] = wall
    prof["other"] = wall - sum(v for k, v in prof.items() if k != "total")
    if hasattr(world, "render_stats"):
        prof.update({f"render_{k}": float(v) for k, v in dict(world.render_stats).items()
                     if isinstance(v, (int, float))})
    return MissionResult(name=getattr(world, "name", "mission"), seed=seed, metrics=metrics, log=arr, frames=frames,
                         profile=prof, d_safe_m=world.d_safe_m, world=world, counters=dict(pipeline.counters),
                         diagnostics=_diagnostics(arr, t_start), recording=recorder)


def _diagnostics(log: Dict[str, np.ndarray], t_start: float) -> Dict[str, Any]:
    """RMSE per axis (T = W axes) of the drone's estimated velocity over the ground, v_W, from the first lock on
    (docs/estimation.md, "Degenerate corridors")."""
    sel = log["t"] >= t_start
    err = log["v_W_est"][sel] - log["v_W"][sel]
    err = err[np.all(np.isfinite(err), axis=1)]
    if not len(err):
        return {}
    return {"v_W_rmse_mps": [round(float(v), 3) for v in np.sqrt(np.mean(err ** 2, axis=0))]}
