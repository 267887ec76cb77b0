"""`nova bench detector [--model FILE]`: milliseconds per 320×256 crop of a YOLO-layout ONNX detector
(nova.detection.OnnxDetector): the network alone (onnxruntime on a ready input tensor, what issue 16's goal
counts) and the whole call the pipeline makes per frame (cut the zoom crop from a 640×480 image, resize, infer,
decode, map the boxes back)."""

from __future__ import annotations

import argparse
import json
import os

NAME = "detector"
HELP = "the ONNX detector (default: NOVA's shipped one): ms per 320×256 crop, network alone and whole call"

GOALS = {"network_median_ms": 6.0}
"""Issue 16's goal: ≤ 6 ms median per 320×256 crop with onnxruntime on 2 threads, on this project's machines."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--model", default=None, help="the ONNX file (default: NOVA's shipped 320×256 model)")
    parser.add_argument("--threads", type=int, default=2, help="onnxruntime intra-op threads")
    parser.add_argument("--runs", type=int, default=300, help="timed runs of each (after 20 untimed)")


def measure(model: str | None = None, threads: int = 2, runs: int = 300) -> dict:
    import numpy as np

    from nova.bench import timeit_us
    from nova.detection import OnnxDetector
    from nova.models import DEFAULT_DETECTOR

    if isinstance(runs, bool) or not isinstance(runs, int) or not 1 <= runs <= 100_000:
        raise ValueError(f"--runs must be an int in [1, 1e5], got {runs!r}")
    if isinstance(threads, bool) or not isinstance(threads, int) or not 1 <= threads <= 256:
        raise ValueError(f"--threads must be an int in [1, 256], got {threads!r}")
    path = model or DEFAULT_DETECTOR
    det = OnnxDetector(path, threads=threads)
    w, h = det.input_size
    rng = np.random.default_rng(0)
    x = rng.random((1, 3, h, w), dtype=np.float32)
    net_ms = np.asarray(timeit_us(lambda: det.raw(x), repeats=runs, warmup=20)) / 1e3
    image = (rng.random((480, 640, 3)) * 255).astype(np.uint8)
    crop = (80, 48, 480, 384)  # a zoom window of the input's 1.25 aspect inside the frame, resized down
    call_ms = np.asarray(timeit_us(lambda: det.detect_image(image, crop), repeats=runs, warmup=20)) / 1e3

    def stats(t):
        return {"median_ms": round(float(np.median(t)), 2), "p99_ms": round(float(np.percentile(t, 99)), 2)}

    return {"model": os.path.abspath(path), "input_wh": [w, h], "threads": threads, "runs": runs,
            "network": stats(net_ms), "detect_image": stats(call_ms),
            "load_average": [round(v, 2) for v in os.getloadavg()], "cpu_count": os.cpu_count(),
            "goal_network_median_ms": GOALS["network_median_ms"]}


def run(args: argparse.Namespace) -> int:
    out = measure(args.model, args.threads, args.runs)
    if args.json:
        print(json.dumps(out))
    else:
        n, c = out["network"], out["detect_image"]
        print(f"detector {out['model']}: input {out['input_wh'][0]}×{out['input_wh'][1]}, {out['threads']} "
              f"threads, {out['runs']} runs (load average {out['load_average']} on {out['cpu_count']} CPUs)\n"
              f"  network alone: median {n['median_ms']} ms, p99 {n['p99_ms']} ms "
              f"(issue 16's goal: median ≤ {GOALS['network_median_ms']:g} ms)\n"
              f"  whole call (crop of a 640×480 frame, resize, infer, decode): median {c['median_ms']} ms, "
              f"p99 {c['p99_ms']} ms")
    return 0
