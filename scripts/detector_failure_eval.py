"""Stand-alone statistics of the simulated detector with the failure model (docs/simulation.md, "Sensing profiles
(issue 15)"): the ATV target (2.75 × 1.1 m from behind) centred at a distance, a wall (finite depth, unlabelled)
on the left half of the image, sky on the right, the crop 2.5× the target's box; 30 Hz frames, boxes below the
pipeline's 0.25 confidence ignored. A hit: the best box has IoU ≥ 0.5 with the target's true box.

    python scripts/detector_failure_eval.py [--frames N] [--seed S]
"""

from __future__ import annotations

import argparse

import numpy as np

from nova.config import NovaConfig
from nova.detection import SimulatedDetector
from nova.sensors import CameraFrame, SimTruth
from nova.sim.sensing import DetectorFailureConfig


def scene(distance_m, cam):
    H, W = cam.height, cam.width
    h, w = cam.fy * 2.75 / distance_m, cam.fx * 1.1 / distance_m
    x0, x1 = int(round(W / 2 - w / 2)), int(round(W / 2 + w / 2))
    y0, y1 = int(round(H / 2 - h / 2)), int(round(H / 2 + h / 2))
    seg = np.zeros((H, W), np.int32)
    seg[y0:y1, x0:x1] = 1
    depth = np.full((H, W), np.inf, np.float32)
    depth[:, : W // 2] = 20.0
    depth[y0:y1, x0:x1] = distance_m
    ch = min(H, 2.5 * h)
    cw = min(W, ch * 320 / 256)
    crop = (int(W / 2 - cw / 2), int(H / 2 - ch / 2), int(cw), int(ch))
    return seg, depth, crop, ((x0 + x1) / 2, (y0 + y1) / 2, x1 - x0, y1 - y0)


def iou(a, b):
    iw = max(0.0, min(a[0] + a[2] / 2, b[0] + b[2] / 2) - max(a[0] - a[2] / 2, b[0] - b[2] / 2))
    ih = max(0.0, min(a[1] + a[3] / 2, b[1] + b[3] / 2) - max(a[1] - a[3] / 2, b[1] - b[3] / 2))
    return iw * ih / (a[2] * a[3] + b[2] * b[3] - iw * ih)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", type=int, default=6000)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    cam = NovaConfig().camera
    print("| distance m | target height px | recall | precision | false boxes off the target / 100 frames "
          "| other non-hits (duplicates, parts) / 100 frames | median confidence true / false |")
    print("|---:|---:|---:|---:|---:|---:|---:|")
    for d in (5.0, 10.0, 15.0, 20.0, 25.0, 30.0, 40.0):
        seg, depth, crop, truth = scene(d, cam)
        det = SimulatedDetector(seed=args.seed, failures=DetectorFailureConfig())
        hits = off = other = 0
        ct, cf = [], []
        for k in range(args.frames):
            f = CameraFrame(k / 30.0, None, depth, SimTruth(depth, seg, 1.0))
            dets = [x for x in det.detect(f, crop) if x.confidence >= 0.25]
            ious = [iou(x.box, truth) for x in dets]
            best = int(np.argmax(ious)) if dets else -1
            hit = best >= 0 and ious[best] >= 0.5
            hits += hit
            for j, x in enumerate(dets):
                if hit and j == best:
                    ct.append(x.confidence)
                    continue
                cf.append(x.confidence)
                inside = abs(x.box[0] - truth[0]) <= truth[2] / 2 and abs(x.box[1] - truth[1]) <= truth[3] / 2
                other += inside
                off += not inside
        n = args.frames
        precision = hits / max(1, hits + off + other)
        print(f"| {d:.0f} | {truth[3]} | {hits / n:.3f} | {precision:.3f} | {100 * off / n:.1f} "
              f"| {100 * other / n:.1f} | {np.median(ct):.2f} / {np.median(cf) if cf else float('nan'):.2f} |")


if __name__ == "__main__":
    main()
