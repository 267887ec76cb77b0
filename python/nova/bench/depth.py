"""`nova bench depth --model FILE`: milliseconds per frame of a monocular relative-disparity ONNX network
(nova.depth.OnnxRelativeDisparity: resize to its fixed input, normalise, infer, resize back to 640×480)."""

from __future__ import annotations

import argparse
import json

NAME = "depth"
HELP = "a relative-disparity ONNX network (e.g. a Depth-Anything-V2 export): ms per 640×480 frame"

GOALS = {"median_ms": 15.0}
"""Issue 17's goal for NOVA's own network at its chosen input size, on 2 threads here."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--model", required=True, help="the fixed-size ONNX file (nova depth export-dav2 writes one)")
    parser.add_argument("--threads", type=int, default=2, help="onnxruntime intra-op threads")
    parser.add_argument("--frames", type=int, default=30, help="timed frames (after 3 untimed)")


def measure(model: str, threads: int = 2, frames: int = 30) -> dict:
    import numpy as np

    from nova.bench import timeit_us
    from nova.depth import OnnxRelativeDisparity
    from nova.sensors import CameraFrame

    if not 1 <= frames <= 100_000:
        raise ValueError(f"--frames must lie in [1, 1e5], got {frames}")
    net = OnnxRelativeDisparity(model, threads=threads)
    rgb = (np.random.default_rng(0).random((480, 640, 3)) * 255).astype(np.uint8)
    frame = CameraFrame(t=0.0, rgb=rgb, depth_m=np.ones((480, 640), np.float32), sim_truth=None)
    t_ms = np.asarray(timeit_us(lambda: net.relative_disparity(frame), repeats=frames, warmup=3)) / 1e3
    return {"median_ms": round(float(np.median(t_ms)), 2), "p99_ms": round(float(np.percentile(t_ms, 99)), 2),
            "input_wh": list(net.input_size), "threads": threads, "frames": frames}


def run(args: argparse.Namespace) -> int:
    out = measure(args.model, args.threads, args.frames)
    if args.json:
        print(json.dumps(out))
    else:
        print(f"relative disparity {args.model}: input {out['input_wh'][0]}×{out['input_wh'][1]}, "
              f"{out['threads']} threads: median {out['median_ms']} ms, p99 {out['p99_ms']} ms per 640×480 frame "
              f"(goal for NOVA's own network: ≤ {GOALS['median_ms']:g} ms)")
    return 0
