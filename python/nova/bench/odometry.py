"""`nova bench odometry`: µs of one depth-odometry frame pair (640×480) and its accuracy on a noisy synthetic yard."""

from __future__ import annotations

import argparse
import json
import math

import numpy as np

from nova.rotations import rotation_matrix as _R

NAME = "odometry"
HELP = "depth odometry (translation, known rotation): µs per frame pair and error on a noisy synthetic yard"

GOALS = {"native_us": 1000.0}

# Planes n·x = d (T): ground, a wall 9 m ahead, side walls at ±5 m, a slanted panel; a 1.8 m target box 4 m ahead.
_PLANES = [((0.0, 0.0, 1.0), 0.0), ((1.0, 0.0, 0.0), 9.0), ((0.0, 1.0, 0.0), 5.0), ((0.0, -1.0, 0.0), 5.0),
           ((1 / math.sqrt(2), 1 / math.sqrt(2), 0.0), 6.0)]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--repeats", type=int, default=200, help="timed calls")
    parser.add_argument("--stride", type=int, default=8, help="block size (px); 8 as in the pipeline")
    parser.add_argument("--seed", type=int, default=0, help="depth noise realisation")
    parser.add_argument("--corridor", action="store_true",
                        help="instead: the error along and across track in urban-maze's first corridor (simulator "
                             "fast mode, true and stereo depth, ray grids of 1 and 8 px)")


def render_yard(cfg, p_T: np.ndarray, q_TB: np.ndarray, noise: float, rng: np.random.Generator) -> np.ndarray:
    """z-depth (H, W) float32 of the yard from the camera of body pose (p_T, q_TB), stereo-like noise σ = noise·z²,
    0 beyond 20 m."""
    cam, ext = cfg.camera, cfg.extrinsics
    R_TB = _R(q_TB)
    R_TC = R_TB @ _R(np.asarray(ext.q_BC, dtype=float))
    c = p_T + R_TB @ np.asarray(ext.t_BC, dtype=float)
    u, v = np.meshgrid(np.arange(cam.width), np.arange(cam.height))
    d = np.stack([(u - cam.cx) / cam.fx, (v - cam.cy) / cam.fy, np.ones(u.shape)], -1) @ R_TC.T
    best = np.full(u.shape, np.inf)
    for n, dist in _PLANES:
        n = np.asarray(n)
        with np.errstate(divide="ignore", invalid="ignore"):
            lam = (dist - n @ c) / (d @ n)
        best = np.where((lam > 0.05) & (lam < best), lam, best)
    z = best + noise * best ** 2 * rng.standard_normal(best.shape)
    return np.where(best < 20.0, z, 0.0).astype(np.float32)


def measure(repeats: int = 200, stride: int = 8, seed: int = 0) -> dict:
    from nova._core import estimation as E  # noqa: N812
    from nova.bench import timeit_us
    from nova.config import NovaConfig
    from nova.estimation import depth_odometry_from_config

    if not 1 <= repeats <= 100_000:
        raise ValueError(f"--repeats must lie in [1, 1e5], got {repeats}")
    cfg = NovaConfig()
    cam = cfg.camera
    odo = depth_odometry_from_config(cfg, E.DepthOdometrySettings(stride_px=stride))
    rng = np.random.default_rng(seed)
    noise = 0.08 / (cam.fx * cam.baseline_m)  # the simulator's stereo: σ_z = z² σ_d / (f B), σ_d = 0.08 px
    yaw = 0.2
    q0 = np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])
    q1 = np.array([math.cos((yaw + 0.03) / 2), 0.0, 0.0, math.sin((yaw + 0.03) / 2)])
    p0, dp = np.array([0.0, 0.0, 1.2]), np.array([0.2, 0.05, -0.02])  # 6 m/s over a 33 ms frame pair
    errs, native = [], []
    pairs = [(render_yard(cfg, p0, q0, noise, rng), render_yard(cfg, p0 + dp, q1, noise, rng)) for _ in range(8)]
    for d0, d1 in pairs:
        r = odo.estimate(d0, q0, d1, q1)
        errs.append(float(np.linalg.norm(r.delta_p_T - dp)))
    d0, d1 = pairs[0]

    def call():
        native.append(odo.estimate(d0, q0, d1, q1).time_us)

    py_us = timeit_us(call, repeats=repeats)
    stream = []

    def call_next():  # the pipeline's call: frame 0's block averages kept from the previous call
        odo.set_last(d0)
        stream.append(odo.estimate_next(d1, q0, q1).time_us)

    timeit_us(call_next, repeats=repeats)
    bare = depth_odometry_from_config(cfg, E.DepthOdometrySettings(stride_px=stride, probe_m=0.0))
    no_probe = []
    timeit_us(lambda: no_probe.append(bare.estimate(d0, q0, d1, q1).time_us), repeats=repeats)
    r = odo.estimate(d0, q0, d1, q1)
    return {
        "native_us": round(float(np.median(native)), 1),
        "python_call_us": round(float(np.median(py_us)), 1),
        "native_next_us": round(float(np.median(stream)), 1),
        "native_no_probe_us": round(float(np.median(no_probe)), 1),
        "probe_removed": int(r.probe_removed),
        "error_mm_median": round(1e3 * float(np.median(errs)), 2),
        "error_mm_max": round(1e3 * float(np.max(errs)), 2),
        "velocity_error_mps_median": round(float(np.median(errs)) * 30.0, 3),
        "n_inliers": int(r.n_inliers),
        "iterations": int(r.iterations),
        "status": r.status,
        "stride_px": stride,
    }


def corridor(move=(0.2, 0.05, 0.0), strides=(1, 8)) -> list:
    """Depth odometry of one frame pair (the drone moved by `move` m, level, no rotation) at 14 positions along
    urban-maze seed 1's first corridor (x = 0…30 m, y = ±1 m, 1.3 m up): mean and RMS error of Δp (m) per axis, for
    the simulator's true and stereo depth on fast-mode ray grids of each stride. Ground and side walls are parallel
    to the motion, so along track only the container ends, poles and far walls inform it."""
    from nova.config import NovaConfig
    from nova.pipeline import NativeOdometry
    from nova.sim.world import make_world

    cfg = NovaConfig()
    q = np.array([1.0, 0.0, 0.0, 0.0])
    move = np.asarray(move, dtype=float)
    rows = []
    for stride in strides:
        world = make_world("urban-maze", seed=1, render=False, fast_stride=stride, camera=cfg.camera,
                           extrinsics=cfg.extrinsics)
        odo = NativeOdometry(cfg)
        errs = {"true": [], "stereo": []}
        for x in (0.0, 5.0, 10.0, 15.0, 20.0, 25.0, 30.0):
            for y in (-1.0, 1.0):
                p0 = np.array([x, y, 1.3])
                f0, f1 = world.observe(0.0, p0, q), world.observe(0.0, p0 + move, q)
                for kind, d0, d1 in (("true", f0.sim_truth.depth_m, f1.sim_truth.depth_m),
                                     ("stereo", f0.depth_m, f1.depth_m)):
                    odo.set_last(np.asarray(d0, np.float32))
                    r = odo.estimate_next(np.asarray(d1, np.float32), q, q, np.zeros(3), None, None)
                    errs[kind].append(np.asarray(r.delta_p_T) - move)
        for kind, e in errs.items():
            e = np.array(e)
            rows.append({"stride_px": stride, "depth": kind, "mean_err_m": e.mean(axis=0).round(4).tolist(),
                         "rms_err_m": np.sqrt((e ** 2).mean(axis=0)).round(4).tolist()})
    return rows


def run(args: argparse.Namespace) -> int:
    if args.corridor:
        rows = corridor()
        if args.json:
            print(json.dumps(rows))
            return 0
        print("depth odometry in urban-maze's first corridor, true move (0.2, 0.05, 0) m per pair, 14 positions")
        for r in rows:
            print(f"  grid {r['stride_px']} px, {r['depth']:6s} depth: mean error {r['mean_err_m']} m, "
                  f"RMS {r['rms_err_m']} m")
        return 0
    out = measure(args.repeats, args.stride, args.seed)
    if args.json:
        print(json.dumps(out))
        return 0
    print(f"depth odometry, 640×480, stride {out['stride_px']} px, noisy synthetic yard "
          f"({out['n_inliers']} inliers, {out['iterations']} iterations, {out['status']})")
    ok = "ok" if out["native_us"] <= GOALS["native_us"] else "MISSED"
    print(f"  native_us            {out['native_us']:>10.1f}   goal <= {GOALS['native_us']:g}  {ok}")
    print(f"  python_call_us       {out['python_call_us']:>10.1f}")
    print(f"  native_next_us       {out['native_next_us']:>10.1f}   (estimate_next; set_last not timed)")
    print(f"  native_no_probe_us   {out['native_no_probe_us']:>10.1f}   (without the guess-independence probe; "
          f"it removed {out['probe_removed']} directions here)")
    print(f"  error_mm median/max  {out['error_mm_median']:>6.2f} / {out['error_mm_max']:.2f}  "
          f"(≈ {out['velocity_error_mps_median']:.3f} m/s at 30 Hz)")
    return 0
