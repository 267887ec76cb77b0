"""`nova ablate depth`: the target-depth estimator under partial occlusion (issue 20; docs/paper.md, "Ablation:
target depth").

    nova ablate depth --seeds 0,1 --out ablate_depth

Open loop, in the simulator's fast mode. The target (the ATV with its rider) stands still, seen from behind; the
camera, level at 1.2 m, 8 m behind it and looking along the target's heading, slides sideways along a scripted
path (y from −2 m to +2 m, :data:`SWEEP_Y_M`, ``--frames`` poses, one camera frame each at 30 Hz), so an occluder
halfway between them (:data:`OCCLUDERS`: a 0.2 m lamppost, or a 0.4 m wide post; or none) sweeps across the
target's image, in and out. On each frame three estimators read the same stereo depth in the same box:

* ``centre``: the box's centre pixel (``nova.perception.center_pixel_depth``);
* ``mean``: the mean of the valid depths in the box (``nova.perception.mean_depth``);
* ``histogram``: NOVA's 0.15 m histogram mode, exactly as the pipeline calls it
  (:meth:`nova.pipeline.native.NativeKernels.target_depth`; no completion here, so the stereo branch).

The box is the simulated detector's (``--box detector``, default: the visible target mask's bounds plus its box
noise; a frame where it misses has no box and is left out) or the true visible mask's bounds (``--box truth``).
The truth on each frame is the median true depth of the target's pixels seen from the same pose in the same world
*without* the occluder (the target's surface facing the camera: mostly the ATV's rear, 6.94 m here). A second error,
``vs clear``, compares each estimator with itself on that occluder-free frame: the part of its error the occluder
causes. The worlds are built with the public API (``Mission``, ``Trajectory``, ``PrimitiveBuilder``, ``World``),
as nova.sim.trials and nova.paper.course build theirs; no world code is changed.

``--closed-loop`` adds the closed loop (:func:`closed_loop`): the whole stack flies a straight 150 m trail behind the
target (3 m/s) under eight gantries, 15 m apart, whose 0.3 m crossbar at 3.2 m crosses the drone's line of sight
(the drone flies 4 m above the target's reference, :data:`GANTRY_OFFSET_M`), once with each estimator plugged in
(:class:`EstimatorKernels`: NOVA's kernels with only ``target_depth`` replaced, through ``run_mission``'s
``pipeline_factory``; no pipeline code is changed).
"""

from __future__ import annotations

import argparse
import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Dict, List, Optional, Sequence

import numpy as np

__all__ = ["CLOSED_COLUMNS", "COLUMNS", "ESTIMATORS", "EstimatorKernels", "OCCLUDERS", "OFF_M", "SWEEP_Y_M",
           "Occluder", "add_parser", "closed_loop", "closed_markdown", "markdown", "run", "run_ablation", "summarise",
           "sweep"]

ESTIMATORS = ("centre", "mean", "histogram")
"""The three estimators compared, in the table's order."""

OFF_M = 0.5
"""A frame is "off" when |estimate − truth| exceeds this (m)."""

DISTANCE_M = 8.0
"""Camera to the target's reference point along the view (m; NOVA's d_safe in most missions)."""
CAMERA_Z_M = 1.2
SWEEP_Y_M = (-2.0, 2.0)
"""The camera's sideways path (m): the occluder, halfway, enters and leaves the target's image."""
FRAME_HZ = 30.0
GREY = (0.7, 0.7, 0.7, 1.0)


@dataclass(frozen=True)
class Occluder:
    name: str
    description: str
    add: Callable[[Any], None]
    """Places the occluder with a :class:`nova.sim.world.primitives.PrimitiveBuilder` (the target at the origin,
    the camera at x = −DISTANCE_M)."""


def _pole(b: Any) -> None:
    b.cylinder(-0.5 * DISTANCE_M, 0.0, 0.1, 0.0, 6.0, GREY, category="pole", thin=True)


def _post(b: Any) -> None:
    b.box((-0.5 * DISTANCE_M, 0.0, 1.5), (0.05, 0.2, 1.5), 0.0, GREY, category="post")


OCCLUDERS: Dict[str, Occluder] = {
    "none": Occluder("none", "no occluder (each estimator's own error)", lambda b: None),
    "pole": Occluder("pole", "a lamppost, 0.2 m diameter, 6 m tall, 4 m in front of the target", _pole),
    "box": Occluder("box", "a post, 0.4 m wide, 0.1 m deep, 3 m tall, 4 m in front of the target", _post),
}


def _world(occluder: Occluder, seed: int, config: Any):
    from nova.sim.world import World
    from nova.sim.world.missions import TARGET_Z_REF, Mission
    from nova.sim.world.path import Trajectory, curvature_path
    from nova.sim.world.primitives import PrimitiveBuilder

    xy, hd, kap = curvature_path((0.0, 0.0), 0.0, [(20.0, 0.0)], smooth_m=4.0)
    # wait_s: the target stands at the path's start for the whole sweep.
    traj = Trajectory(xy, hd, kap, v_max=1.0, a_lat=1.0, a_long=1.0, z_ref=TARGET_Z_REF, wait_s=1e6)
    b = PrimitiveBuilder()
    occluder.add(b)
    mission = Mission(f"ablate-depth-{occluder.name}", DISTANCE_M, 0.0, traj, b.build())
    return World(mission, seed, False, config.camera, config.extrinsics)


def _truth_box(seg: np.ndarray):
    """The visible target mask's bounds as a centre-format box (px), or None when the target is hidden."""
    rows, cols = np.nonzero(seg == 1)
    if rows.size == 0:
        return None
    x0, x1, y0, y1 = cols.min(), cols.max() + 1, rows.min(), rows.max() + 1
    return (0.5 * (x0 + x1), 0.5 * (y0 + y1), float(x1 - x0), float(y1 - y0))


def _detector_box(detector: Any, frame: Any, width: int, height: int):
    """The simulated detector's box of the target (label 1: the only object here), full frame; None on a miss."""
    dets = detector.detect(frame, (0, 0, width, height))
    return dets[0].box if dets else None


def _estimates(kernels: Any, depth: np.ndarray, box, hist_cfg: Any) -> Dict[str, Optional[float]]:
    from nova.perception import center_pixel_depth, mean_depth

    c = center_pixel_depth(depth, box, hist_cfg.min_depth_m, hist_cfg.max_depth_m)
    m = mean_depth(depth, box, hist_cfg.min_depth_m, hist_cfg.max_depth_m)
    return {"centre": float(c.depth_m) if c.valid else None, "mean": float(m.depth_m) if m.valid else None,
            "histogram": kernels.target_depth(depth, depth, box)}


def sweep(occluder: str, seed: int, frames: int, box: str = "detector", config: Any = None) -> Dict[str, Any]:
    """One sweep: per frame its time (s), the camera's y (m), the occluded fraction of the target's pixels, the
    truth (m) and each estimator's depth in the occluded world and in the clear one (m, None: no depth or no box)."""
    from nova.config import NovaConfig
    from nova.detection.simulated import SimulatedDetector
    from nova.pipeline.native import NativeKernels

    if occluder not in OCCLUDERS:
        raise ValueError(f"unknown occluder {occluder!r}; expected one of {', '.join(OCCLUDERS)}")
    if box not in ("detector", "truth"):
        raise ValueError(f"box must be 'detector' or 'truth', got {box!r}")
    if not (isinstance(frames, int) and frames >= 3):
        raise ValueError(f"--frames must be an integer ≥ 3, got {frames!r}")
    config = config if config is not None else NovaConfig()
    cam, hist_cfg = config.camera, config.perception.histogram
    occluded = _world(OCCLUDERS[occluder], seed, config)
    clear = _world(OCCLUDERS["none"], seed, config)
    kernels = NativeKernels(config)
    detector = SimulatedDetector(seed=seed)
    q_WB = np.array([1.0, 0.0, 0.0, 0.0])  # level, facing +x: the target's heading
    out: Dict[str, Any] = {"t_s": [], "y_m": [], "occluded": [], "truth_m": [], "box": [],
                           "depth_m": {e: [] for e in ESTIMATORS}, "clear_m": {e: [] for e in ESTIMATORS}}
    for i, y in enumerate(np.linspace(SWEEP_Y_M[0], SWEEP_Y_M[1], frames)):
        p_WB = np.array([-DISTANCE_M, float(y), CAMERA_Z_M])
        t = i / FRAME_HZ
        f_occ = occluded.observe(0.0, p_WB, q_WB)
        f_clr = clear.observe(0.0, p_WB, q_WB)
        target = f_clr.sim_truth.seg == 1
        n_visible = int(np.count_nonzero(f_occ.sim_truth.seg == 1))
        bx = (_detector_box(detector, f_occ, cam.width, cam.height) if box == "detector"
              else _truth_box(f_occ.sim_truth.seg))
        bx_clr = _truth_box(f_clr.sim_truth.seg) if box == "truth" else bx
        out["t_s"].append(t)
        out["y_m"].append(float(y))
        out["occluded"].append(1.0 - n_visible / max(1, int(target.sum())))
        out["truth_m"].append(float(np.median(f_clr.sim_truth.depth_m[target])) if target.any() else None)
        out["box"].append(None if bx is None else [float(v) for v in bx])
        est = _estimates(kernels, f_occ.depth_m, bx, hist_cfg) if bx is not None else dict.fromkeys(ESTIMATORS)
        # vs clear: the same estimator on the occluder-free frame, in the box the occluded frame gave (the detector's),
        # or in the clear frame's own true box (--box truth).
        ref = _estimates(kernels, f_clr.depth_m, bx_clr, hist_cfg) if bx_clr is not None \
            else dict.fromkeys(ESTIMATORS)
        for e in ESTIMATORS:
            out["depth_m"][e].append(est[e])
            out["clear_m"][e].append(ref[e])
    return out


def summarise(sweeps: Sequence[Dict[str, Any]], estimator: str) -> Dict[str, Any]:
    """The table's cells for one estimator over the frames of one or more sweeps (seeds pooled): frames with a box,
    those without a depth, |error| mean and max over frames with a depth (m), frames off by > OFF_M, and frames off
    by > OFF_M from the estimator's own value on the clear frame."""
    errs: List[float] = []
    vs_clear_off = n_box = n_none = 0
    occl = 0.0
    for s in sweeps:
        for k, d in enumerate(s["depth_m"][estimator]):
            if s["box"][k] is None or s["truth_m"][k] is None:
                continue
            n_box += 1
            occl = max(occl, s["occluded"][k])
            if d is None:
                n_none += 1
                continue
            errs.append(abs(d - s["truth_m"][k]))
            ref = s["clear_m"][estimator][k]
            vs_clear_off += int(ref is not None and abs(d - ref) > OFF_M)
    a = np.asarray(errs)
    return {"estimator": estimator, "frames": n_box, "no_depth": n_none,
            "abs_error_m_mean": float(a.mean()) if a.size else None,
            "abs_error_m_max": float(a.max()) if a.size else None,
            "frames_off": int((a > OFF_M).sum()), "frames_off_vs_clear": vs_clear_off, "occluded_max": occl}


COLUMNS = ("occluder", "estimator", "frames", "abs error mean m", "abs error max m", f"off > {OFF_M:g} m",
           f"off > {OFF_M:g} m vs clear", "no depth", "occluded max %")


def markdown(data: Dict[str, Any]) -> str:
    """The Markdown table (one row per occluder and estimator), its command and what the columns mean."""
    def num(v, fmt):
        return "n/a" if v is None else format(v, fmt)

    lines = ["| " + " | ".join(COLUMNS) + " |", "|---|---|" + "---:|" * (len(COLUMNS) - 2)]
    for r in data["rows"]:
        lines.append(f"| {r['occluder']} | {r['estimator']} | {r['frames']} | {num(r['abs_error_m_mean'], '.2f')} | "
                     f"{num(r['abs_error_m_max'], '.2f')} | {r['frames_off']} | {r['frames_off_vs_clear']} | "
                     f"{r['no_depth']} | {100 * r['occluded_max']:.0f} |")
    lines += ["", f"`{data['command']}`: open loop, fast mode, box: {data['box']}; the camera 8 m behind the standing "
              f"target slides from y = {SWEEP_Y_M[0]:g} to {SWEEP_Y_M[1]:g} m ({data['frames']} frames per seed, "
              f"seeds {data['seeds']}) past an occluder halfway. Error against the median true depth of the target's "
              f"pixels from the same pose without the occluder; \"vs clear\": against the same estimator on that "
              f"occluder-free frame; frames without a depth are counted in \"no depth\", not in the errors."]
    return "\n".join(lines) + "\n"


def _plot(data: Dict[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    occs = data["occluders"]
    fig, axes = plt.subplots(len(occs), 1, figsize=(8, 2.8 * len(occs)), sharex=True, squeeze=False)
    colours = {"centre": "tab:red", "mean": "tab:orange", "histogram": "tab:blue"}
    for ax, occ in zip(axes[:, 0], occs):
        s = data["series"][occ][str(data["seeds"][0])]
        t = np.asarray(s["t_s"])
        truth = np.array([np.nan if v is None else v for v in s["truth_m"]])
        for e in ESTIMATORS:
            d = np.array([np.nan if v is None else v for v in s["depth_m"][e]])
            ax.plot(t, d - truth, ".-", ms=3, lw=1, color=colours[e], label=e)
        ax.axhspan(-OFF_M, OFF_M, color="0.9", zorder=0)
        ax.set_ylabel("estimate − truth (m)")
        ax.set_title(f"{occ}: {OCCLUDERS[occ].description} (seed {data['seeds'][0]})", fontsize=9)
        tw = ax.twinx()
        tw.plot(t, 100 * np.asarray(s["occluded"]), color="0.5", lw=1, ls="--")
        tw.set_ylabel("occluded % (dashed)")
        tw.set_ylim(0, 100)
        ax.legend(loc="lower left", fontsize=8)
    axes[-1, 0].set_xlabel("time (s, 30 Hz frames)")
    fig.suptitle(data["command"], fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def run_ablation(seeds: Sequence[int], occluders: Sequence[str], frames: int, box: str, command: str,
                 config: Any = None) -> Dict[str, Any]:
    """Every occluder on every seed: the table's rows (seeds pooled) and the per-frame series."""
    series = {o: {str(s): sweep(o, s, frames, box, config) for s in seeds} for o in occluders}
    rows = []
    for o in occluders:
        for e in ESTIMATORS:
            rows.append({"occluder": o, **summarise(list(series[o].values()), e)})
    return {"command": command, "box": box, "frames": frames, "seeds": list(seeds), "occluders": list(occluders),
            "off_m": OFF_M, "rows": rows, "series": series}


GANTRY_OFFSET_M = 4.0
"""The closed loop's vertical offset (the drone above the target's reference point, m)."""
TRAIL_M, TRAIL_SPEED_MPS = 150.0, 3.0


class EstimatorKernels:
    """NOVA's native kernels (:class:`nova.pipeline.native.NativeKernels`) with the target depth replaced by
    ``estimator``: ``histogram`` is NOVA's own; ``centre`` / ``mean`` read the stereo depth in the box and, where it
    gives none, the completed depth (the fallback NOVA's histogram has)."""

    def __init__(self, config: Any, estimator: str) -> None:
        from nova.pipeline.native import NativeKernels

        if estimator not in ESTIMATORS:
            raise ValueError(f"estimator must be one of {', '.join(ESTIMATORS)}, got {estimator!r}")
        self._native = NativeKernels(config)
        self.estimator = estimator
        self._hist_cfg = config.perception.histogram

    def __getattr__(self, name: str) -> Any:  # every other kernel is NOVA's
        return getattr(self._native, name)

    def target_depth(self, stereo_m: np.ndarray, completed_m: np.ndarray, box) -> Optional[float]:
        if self.estimator == "histogram":
            return self._native.target_depth(stereo_m, completed_m, box)
        from nova.perception import center_pixel_depth, mean_depth

        f = center_pixel_depth if self.estimator == "centre" else mean_depth
        h = self._hist_cfg
        r = f(stereo_m, box, h.min_depth_m, h.max_depth_m)
        if not r.valid and completed_m is not stereo_m:
            r = f(completed_m, box, h.min_depth_m, h.max_depth_m)
        return float(r.depth_m) if r.valid else None


def _gantry_world(seed: int, config: Any):
    from nova.sim.world import World
    from nova.sim.world.missions import TARGET_Z_REF, Mission
    from nova.sim.world.path import Trajectory, curvature_path
    from nova.sim.world.primitives import PrimitiveBuilder

    xy, hd, kap = curvature_path((0.0, 0.0), 0.0, [(TRAIL_M, 0.0)], smooth_m=10.0)
    traj = Trajectory(xy, hd, kap, v_max=TRAIL_SPEED_MPS, a_lat=1.0, a_long=1.0, z_ref=TARGET_Z_REF)
    b = PrimitiveBuilder()
    for x in np.arange(25.0, 141.0, 15.0):
        b.box((float(x), 0.0, 3.2), (0.15, 4.5, 0.15), 0.0, GREY, category="gantry")
        for y in (-4.5, 4.5):
            b.cylinder(float(x), y, 0.15, 0.0, 3.35, GREY, category="pole")
    mission = Mission("ablate-depth-gantries", DISTANCE_M, GANTRY_OFFSET_M, traj, b.build())
    return World(mission, seed, False, config.camera, config.extrinsics)


def closed_loop(estimator: str, seed: int, duration_s: Optional[float] = None, config: Any = None) -> Dict[str, Any]:
    """Fly the gantry trail with ``estimator``: the UKF's distance error (|‖p_T,est‖ − the true drone–target
    distance| over the ground-truth log's rows after the first lock; the time it exceeds 1 m), the frames whose
    chosen box is > 5 % covered by a nearer obstacle, and the run's own metrics."""
    from nova.config import NovaConfig
    from nova.pipeline.pipeline import Pipeline
    from nova.sim.config import SimConfig
    from nova.sim.runner import run_mission

    config = config if config is not None else NovaConfig()
    world = _gantry_world(seed, config)
    covered: List[float] = []

    def on_frame(frame: Any, rep: Any) -> None:
        if rep.chosen is None:
            return
        cx, cy, bw, bh = rep.chosen.box
        H, W = frame.sim_truth.seg.shape
        x0, x1 = max(0, int(cx - bw / 2)), min(W, int(np.ceil(cx + bw / 2)))
        y0, y1 = max(0, int(cy - bh / 2)), min(H, int(np.ceil(cy + bh / 2)))
        seg, d = frame.sim_truth.seg[y0:y1, x0:x1], frame.sim_truth.depth_m[y0:y1, x0:x1]
        if seg.size and (seg == 1).any():
            covered.append(float(((seg == 0) & (d < np.median(d[seg == 1]) - 1.0)).mean()))

    factory = lambda c, det, mono, s: Pipeline(c, det, mono, s, kernels=EstimatorKernels(c, estimator))  # noqa: E731
    res = run_mission(world, seed=seed, duration_s=duration_s, config=config, pipeline_factory=factory,
                      frame_callback=on_frame)
    log = res.log
    est = np.asarray(log["p_T_est"], float)
    true = np.asarray(log["p_W"], float) - np.asarray(log["target_p_W"], float)
    ok = np.isfinite(est[:, 0])
    err = np.abs(np.linalg.norm(est[ok], axis=1) - np.linalg.norm(true[ok], axis=1))
    m = res.metrics
    rate = m.get("target_detection_rate")
    return {"estimator": estimator, "seed": seed, "duration_s": float(log["t"][-1]) if len(log["t"]) else 0.0,
            "occluded_frames": int(sum(c > 0.05 for c in covered)),
            "distance_error_m_mean": float(err.mean()) if err.size else None,
            "distance_error_m_max": float(err.max()) if err.size else None,
            "distance_off_s": None if not err.size else float((err > 1.0).sum()) / SimConfig().rates.record_hz,
            "distance_m_mean": m.get("distance_m_mean"), "distance_m_min": m.get("distance_m_min"),
            "detections_pct": None if rate is None else 100.0 * float(rate), "collisions": int(m["collisions"])}


CLOSED_COLUMNS = ("estimator", "seed", "occluded frames", "distance error mean m", "distance error max m",
                  "time off > 1 m s", "distance mean m", "distance min m", "detections %", "collisions")


def closed_markdown(rows: Sequence[Dict[str, Any]]) -> str:
    def num(v, fmt):
        return "n/a" if v is None else format(v, fmt)

    lines = ["| " + " | ".join(CLOSED_COLUMNS) + " |", "|---|" + "---:|" * (len(CLOSED_COLUMNS) - 1)]
    for r in rows:
        lines.append(f"| {r['estimator']} | {r['seed']} | {r['occluded_frames']} | "
                     f"{num(r['distance_error_m_mean'], '.2f')} | {num(r['distance_error_m_max'], '.2f')} | "
                     f"{num(r['distance_off_s'], '.1f')} | {num(r['distance_m_mean'], '.1f')} | "
                     f"{num(r['distance_m_min'], '.2f')} | {num(r['detections_pct'], '.1f')} | {r['collisions']} |")
    return "\n".join(lines) + "\n"


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("depth", help="target depth under partial occlusion: centre pixel, box mean, "
                                            "histogram mode (docs/paper.md)",
                              description="Open loop: the camera slides past an occluder in front of the standing "
                                          "target; the box centre pixel, the box mean and NOVA's 0.15 m histogram "
                                          "mode read the same frames (docs/paper.md, \"Ablation: target depth\").")
    p.add_argument("--seeds", default="0,1", metavar="LIST",
                   help="seeds (stereo noise, detector noise), comma-separated or ranges A-B (default 0,1)")
    p.add_argument("--occluders", default="none,pole,box", metavar="LIST",
                   help=f"which of {', '.join(OCCLUDERS)} (default all three)")
    p.add_argument("--frames", type=int, default=81, help="camera poses along the sweep (default 81: 5 cm apart)")
    p.add_argument("--box", choices=("detector", "truth"), default="detector",
                   help="the simulated detector's box (default) or the true visible mask's bounds")
    p.add_argument("--closed-loop", action="store_true",
                   help="also fly the gantry trail with each estimator in the pipeline (whole stack, fast mode)")
    p.add_argument("--duration", type=float, default=None, metavar="SECONDS",
                   help="with --closed-loop: simulated seconds per run (default: the whole trail)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the Markdown table")
    p.add_argument("--out", default=None, metavar="DIR", help="write DIR/ablate_depth.{md,json,png}")
    p.add_argument("--config", default=None, metavar="FILE", help="YAML configuration of the stack")
    p.set_defaults(func=run)
    return p


def _command(args: argparse.Namespace) -> str:
    parts = ["nova", "ablate", "depth", "--seeds", args.seeds]
    if args.occluders != "none,pole,box":
        parts += ["--occluders", args.occluders]
    if args.frames != 81:
        parts += ["--frames", str(args.frames)]
    if args.box != "detector":
        parts += ["--box", args.box]
    if args.closed_loop:
        parts.append("--closed-loop")
    if args.duration is not None:
        parts += ["--duration", f"{args.duration:g}"]
    if args.config is not None:
        parts += ["--config", args.config]
    return " ".join(parts)


def run(args: argparse.Namespace) -> int:
    os.environ.setdefault("MUJOCO_GL", "egl")
    from nova.config import load_config
    from nova.paper.tables import parse_seeds

    seeds = parse_seeds(args.seeds)
    occluders = [o.strip() for o in args.occluders.split(",") if o.strip()]
    bad = [o for o in occluders if o not in OCCLUDERS]
    if not occluders or bad:
        raise ValueError(f"--occluders takes a comma-separated list of {', '.join(OCCLUDERS)}, got {args.occluders!r}")
    if args.frames < 3:
        raise ValueError(f"--frames must be ≥ 3, got {args.frames}")
    if args.duration is not None and not (args.closed_loop and args.duration > 0):
        raise ValueError(f"--duration takes seconds > 0 and goes with --closed-loop, got {args.duration}")
    config = load_config(args.config)
    data = run_ablation(seeds, occluders, args.frames, args.box, _command(args), config)
    text = markdown(data)
    if args.closed_loop:
        data["closed_loop"] = [closed_loop(e, s, args.duration, config) for s in seeds for e in ESTIMATORS]
        text += ("\nClosed loop: the gantry trail (docs/paper.md), each estimator in the pipeline.\n\n"
                 + closed_markdown(data["closed_loop"]))
    if args.out is not None:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        (out / "ablate_depth.json").write_text(json.dumps(data, indent=1) + "\n")
        (out / "ablate_depth.md").write_text(text)
        _plot(data, out / "ablate_depth.png")
    if args.json:
        print(json.dumps(data, indent=1))
    else:
        print(text, end="")
    return 0
