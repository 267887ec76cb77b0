"""`nova detector eval`: the detector on a held-out rendered test set (scene seeds no data set uses).

Per view three runs: the zoom crop (AdaptiveZoom after a hit on the target, the previous box off by up to ±10 %,
α = 2) at 320×256, the whole frame stretched to 320×256, and the whole frame at 640×480 (the 640×480 twin of the
same weights). Reports mAP50 / mAP50-95 per class (COCO 101-point interpolation; `target` = the vehicle class
scored on the target alone, other vehicles ignored), precision / recall / false positives per 100 frames at the
operating threshold, the target's recall and confidence against distance (2–40 m bins), and latency per crop with
onnxruntime on 2 threads (median, p99).
"""

from __future__ import annotations

import json
import os
from typing import Dict, List, Optional, Tuple

import numpy as np

from nova.detection.dataset import (CLASSES, EVAL_SEED_BASE, TARGET_CLASS, TARGET_LABEL, _progress, iter_views,
                                    label_boxes, zoom_crop)

__all__ = ["evaluate", "format_report", "format_markdown", "average_precision", "decoy_trials", "match",
           "iou_cxcywh"]

DIST_BINS = (2, 5, 10, 12, 15, 20, 25, 30, 35, 40)
IOU_THRESHOLDS = np.round(np.arange(0.5, 0.96, 0.05), 2)
RUNS = ("zoom", "full320", "full640")


def iou_cxcywh(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """IoU matrix (N, M) of boxes (cx, cy, w, h)."""
    a, b = np.asarray(a, float).reshape(-1, 4), np.asarray(b, float).reshape(-1, 4)
    ax1, ay1, ax2, ay2 = a[:, 0] - a[:, 2] / 2, a[:, 1] - a[:, 3] / 2, a[:, 0] + a[:, 2] / 2, a[:, 1] + a[:, 3] / 2
    bx1, by1, bx2, by2 = b[:, 0] - b[:, 2] / 2, b[:, 1] - b[:, 3] / 2, b[:, 0] + b[:, 2] / 2, b[:, 1] + b[:, 3] / 2
    iw = np.clip(np.minimum(ax2[:, None], bx2[None]) - np.maximum(ax1[:, None], bx1[None]), 0, None)
    ih = np.clip(np.minimum(ay2[:, None], by2[None]) - np.maximum(ay1[:, None], by1[None]), 0, None)
    inter = iw * ih
    union = (a[:, 2] * a[:, 3])[:, None] + (b[:, 2] * b[:, 3])[None] - inter
    return inter / np.maximum(union, 1e-12)


def match(det_boxes, det_scores, gt_boxes, gt_ignore, iou_thr: float) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Greedy matching by score: (tp (N,) bool, ignored (N,) bool, gt_hit (M,) bool). A detection on an `ignore`
    ground truth is neither a true nor a false positive."""
    n, m = len(det_scores), len(gt_boxes)
    tp, ign, hit = np.zeros(n, bool), np.zeros(n, bool), np.zeros(m, bool)
    if n == 0 or m == 0:
        return tp, ign, hit
    iou = iou_cxcywh(det_boxes, gt_boxes)
    gt_ignore = np.asarray(gt_ignore, bool)
    for i in np.argsort(-np.asarray(det_scores), kind="stable"):
        cand = np.where(~hit & ~gt_ignore & (iou[i] >= iou_thr), iou[i], -1.0)
        j = int(np.argmax(cand))
        if cand[j] >= 0:
            tp[i], hit[j] = True, True
        elif np.any(gt_ignore & (iou[i] >= iou_thr)):
            ign[i] = True
    return tp, ign, hit


def average_precision(scores: np.ndarray, tp: np.ndarray, n_gt: int) -> float:
    """COCO-style AP (101-point interpolated precision) of detections (score, tp) against n_gt objects."""
    if n_gt == 0:
        return float("nan")
    if len(scores) == 0:
        return 0.0
    order = np.argsort(-np.asarray(scores), kind="stable")
    t = np.asarray(tp, bool)[order]
    ctp, cfp = np.cumsum(t), np.cumsum(~t)
    rec = ctp / n_gt
    prec = ctp / np.maximum(ctp + cfp, 1)
    prec = np.maximum.accumulate(prec[::-1])[::-1]
    rs = np.linspace(0, 1, 101)
    idx = np.searchsorted(rec, rs, side="left")
    return float(np.mean(np.where(idx < len(prec), prec[np.minimum(idx, len(prec) - 1)], 0.0)))


def _latency(det, n: int = 300) -> Dict[str, float]:
    """The network alone on a ready input, as `nova bench detector` times it."""
    from nova.bench import timeit_us

    w, h = det.input_size
    x = np.random.default_rng(0).random((1, 3, h, w), dtype=np.float32)
    ts = np.asarray(timeit_us(lambda: det.raw(x), repeats=n, warmup=20)) / 1e3
    return {"median_ms": round(float(np.median(ts)), 2), "p99_ms": round(float(np.percentile(ts, 99)), 2),
            "runs": n}


def _gt(view, crop, input_size) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Ground truth of one run in full-image px: (boxes (M, 4), classes, is_target, ignore=False) — objects skipped
    by the data set's rules at this input scale are returned with ignore=True (neither to find nor false)."""
    H, W = view.seg.shape
    c = (0, 0, W, H) if crop is None else crop
    x0, y0, cw, ch = c
    sx, sy = input_size[0] / cw, input_size[1] / ch
    kept = label_boxes(view.seg, view.seg_alone, view.label_class, c, input_size)
    loose = label_boxes(view.seg, view.seg_alone, view.label_class, c, input_size, min_box_px=0.0,
                        max_occluded=1.0)
    kept_labels = {lb.seg_label for lb in kept}
    boxes, cls, tgt, ign = [], [], [], []
    for lb in loose:
        cx, cy, w, h = lb.box
        boxes.append((x0 + cx / sx, y0 + cy / sy, w / sx, h / sy))
        cls.append(lb.cls)
        tgt.append(lb.seg_label == TARGET_LABEL)
        ign.append(lb.seg_label not in kept_labels)
    return (np.array(boxes, float).reshape(-1, 4), np.array(cls, int), np.array(tgt, bool), np.array(ign, bool))


def evaluate(model: Optional[str] = None, model_full: Optional[str] = None, frames: int = 400,
             out_dir: Optional[str] = None, threshold: Optional[float] = None, progress: bool = True,
             seed_base: int = EVAL_SEED_BASE, decoys: int = 12) -> Dict[str, object]:
    """Render `frames` held-out views and score the detector; writes plots + report.json into out_dir if given."""
    from nova.detection.train import full_frame_twin
    from nova.detection.yolo_onnx import OnnxDetector, _class_thresholds
    from nova.models import DEFAULT_DETECTOR

    if isinstance(frames, bool) or not isinstance(frames, int) or frames < 1:
        raise ValueError(f"--frames must be an int ≥ 1, got {frames!r}")
    model = model or DEFAULT_DETECTOR
    model_full = model_full or full_frame_twin(model)
    det = OnnxDetector(model, conf_threshold=0.001, iou_threshold=0.5, threads=2)
    det_full = OnnxDetector(model_full, conf_threshold=0.001, iou_threshold=0.5, threads=2) \
        if os.path.isfile(model_full) else None
    names = det.class_names
    if list(names) != list(CLASSES):
        raise ValueError(f"the evaluation's labels are {list(CLASSES)}; the model's classes are {names}")
    if threshold is None:  # the model's operating point: per class where its metadata names one per class
        threshold = float(det.metadata.get("conf_threshold", 0.35))
        op_thr = _class_thresholds(det.metadata.get("conf_thresholds"), names, threshold)
    else:
        op_thr = None
    if not 0.0 < threshold < 1.0:
        raise ValueError(f"--threshold must be in (0, 1), got {threshold}")
    op_thr = np.full(len(CLASSES), float(threshold)) if op_thr is None else op_thr
    target_thr = float(op_thr[CLASSES.index(TARGET_CLASS)])
    rng = np.random.default_rng([seed_base, 77])
    # Per run: per IoU threshold per class lists (scores, tp), GT counts; operating-point counts; range table.
    runs = [r for r in RUNS if r != "full640" or det_full is not None]
    acc = {r: {"dets": {c: [] for c in list(range(len(CLASSES))) + ["target"]},
               "ngt": {c: 0 for c in list(range(len(CLASSES))) + ["target"]},
               "op": {"tp": 0, "fp": 0, "gt": 0}, "frames": 0} for r in runs}
    rows: List[Dict[str, float]] = []
    bar = _progress(frames, "eval", progress)
    n_views, scene = 0, 0
    # Stratified distances: the views sweep 2–40 m evenly.
    views = iter_views(lambda j: seed_base + j, lambda k: 2.0 + 38.0 * (k + rng.random()) / frames)
    for scene, _, v in views:
        full_gt = label_boxes(v.seg, v.seg_alone, v.label_class)
        tgt = [lb for lb in full_gt if lb.seg_label == TARGET_LABEL]
        row = {"distance_m": v.distance_m, "scene": v.scene_kind, "target_visible": bool(tgt)}
        for r in runs:
            if r == "zoom":
                if not tgt:
                    continue
                crop = zoom_crop(tgt[0].box, rng, (v.seg.shape[1], v.seg.shape[0]), shift_frac=0.1, zoom=(1.0, 1.0),
                                 miss_prob=0.0)
                dets, size = det.detect_image(v.rgb, crop), det.input_size
            elif r == "full320":
                crop, size = None, det.input_size
                dets = det.detect_image(v.rgb, None)
            else:
                crop, size = None, det_full.input_size
                dets = det_full.detect_image(v.rgb, None)
            _score_run(acc[r], dets, _gt(v, crop, size), names, op_thr)
            # The range figure: the target's full-resolution visible box, whatever the input scale.
            if tgt:
                tb = np.array([tgt[0].box])
                best = max((dd.confidence for dd in dets
                            if dd.label == TARGET_CLASS and iou_cxcywh([dd.box], tb)[0, 0] >= 0.5), default=0.0)
                row[f"{r}_conf"] = best
                row[f"{r}_hit"] = best >= target_thr
        rows.append(row)
        n_views += 1
        bar.update(1)
        if n_views >= frames:
            break
    views.close()
    bar.close()
    scene += 1
    report: Dict[str, object] = {"model": os.path.abspath(model), "model_640x480": (os.path.abspath(model_full)
                                 if det_full is not None else None), "frames": n_views,
                                 "scene_seeds": [seed_base, seed_base + scene - 1], "threshold": threshold,
                                 "thresholds": {c: round(float(t), 3) for c, t in zip(CLASSES, op_thr)}}
    for r in runs:
        a = acc[r]
        per = {}
        for c in list(range(len(CLASSES))) + ["target"]:
            name = CLASSES[c] if c != "target" else "target"
            aps = []
            for k, thr in enumerate(IOU_THRESHOLDS):
                sc = np.array([s for s, _ in a["dets"][c][k]]) if a["dets"][c] else np.zeros(0)
                tp = np.array([t for _, t in a["dets"][c][k]], bool) if a["dets"][c] else np.zeros(0, bool)
                aps.append(average_precision(sc, tp, a["ngt"][c]))
            per[name] = {"mAP50": _r(aps[0]), "mAP50-95": _r(float(np.mean(aps))), "objects": a["ngt"][c]}
        op = a["op"]
        per["all@threshold"] = {"precision": _r(op["tp"] / max(op["tp"] + op["fp"], 1)),
                                "recall": _r(op["tp"] / max(op["gt"], 1)),
                                "fp_per_100_frames": _r(100.0 * op["fp"] / max(a["frames"], 1)),
                                "frames": a["frames"]}
        report[r] = per
    report["range"] = _range_table(rows, runs)
    if decoys:
        report["decoys"] = decoy_trials(det, float(op_thr[CLASSES.index("person")]), trials=decoys,
                                        progress=progress)
    report["load_average_before_latency"] = [round(x, 2) for x in os.getloadavg()]
    report["cpu_count"] = os.cpu_count()
    report["latency_320x256"] = _latency(det)
    if det_full is not None:
        report["latency_640x480"] = _latency(det_full, 100)
    report["macs_320x256"] = int(det.metadata["macs"]) if "macs" in det.metadata else None
    meta = det.metadata.get("nova_train")
    if meta:
        report["train"] = json.loads(meta)
    if out_dir:
        os.makedirs(out_dir, exist_ok=True)
        with open(os.path.join(out_dir, "report.json"), "w") as f:
            json.dump(report, f, indent=1)
        with open(os.path.join(out_dir, "views.jsonl"), "w") as f:
            f.writelines(json.dumps(r) + "\n" for r in rows)
        _plot_range(report["range"], runs, os.path.join(out_dir, "range.png"), target_thr)
        with open(os.path.join(out_dir, "report.md"), "w") as f:
            f.write(format_markdown(report))
    return report


def _r(x: float) -> Optional[float]:
    return None if x is None or not np.isfinite(x) else round(float(x), 3)


def _score_run(a, dets, gt, names, thresholds) -> None:
    """Accumulate one run's detections against its ground truth; thresholds: the operating point, one per class."""
    boxes, cls, is_tgt, ign = gt
    a["frames"] += 1
    db = np.array([d.box for d in dets], float).reshape(-1, 4)
    ds = np.array([d.confidence for d in dets], float)
    dc = np.array([names.index(d.label) for d in dets], int)
    for c in list(range(len(CLASSES))) + ["target"]:
        if c == "target":
            cid = CLASSES.index(TARGET_CLASS)
            sel_g = cls == cid
            g_ign = ign[sel_g] | ~is_tgt[sel_g]  # other vehicles: neither to find nor false
            a["ngt"]["target"] += int(np.sum(is_tgt[sel_g] & ~ign[sel_g]))
        else:
            cid = c
            sel_g = cls == cid
            g_ign = ign[sel_g]
            a["ngt"][c] += int(np.sum(~g_ign))
        sel_d = dc == cid
        if not a["dets"][c]:
            a["dets"][c] = [[] for _ in IOU_THRESHOLDS]
        for k, thr in enumerate(IOU_THRESHOLDS):
            tp, ig, _ = match(db[sel_d], ds[sel_d], boxes[sel_g], g_ign, float(thr))
            a["dets"][c][k].extend((float(s), bool(t)) for s, t, i in zip(ds[sel_d], tp, ig) if not i)
    # Operating point over all classes at IoU 0.5.
    keep = ds >= np.asarray(thresholds, float)[dc]
    for cid in range(len(CLASSES)):
        sd, sg = keep & (dc == cid), cls == cid
        tp, ig, hit = match(db[sd], ds[sd], boxes[sg], ign[sg], 0.5)
        a["op"]["tp"] += int(tp.sum())
        a["op"]["fp"] += int((~tp & ~ig).sum())
        a["op"]["gt"] += int((~ign[sg]).sum())


def _range_table(rows, runs) -> List[Dict[str, object]]:
    out = []
    d = np.array([r["distance_m"] for r in rows])
    for lo, hi in zip(DIST_BINS[:-1], DIST_BINS[1:]):
        sel = [r for r, dd in zip(rows, d) if lo <= dd < hi and r["target_visible"]]
        e = {"bin_m": [lo, hi], "views": len(sel)}
        for r in runs:
            hits = [x[f"{r}_hit"] for x in sel if f"{r}_hit" in x]
            confs = [x[f"{r}_conf"] for x in sel if f"{r}_conf" in x]
            e[f"{r}_recall"] = _r(float(np.mean(hits))) if hits else None
            e[f"{r}_conf"] = _r(float(np.mean(confs))) if confs else None
        out.append(e)
    return out


def _plot_range(table, runs, path, threshold) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = {"zoom": "zoom crop → 320×256", "full320": "whole frame → 320×256", "full640": "whole frame 640×480"}
    mid = [0.5 * (e["bin_m"][0] + e["bin_m"][1]) for e in table]
    fig, ax = plt.subplots(1, 2, figsize=(10, 3.8))
    for r in runs:
        for k, key in enumerate(("recall", "conf")):
            ys = [np.nan if e[f"{r}_{key}"] is None else e[f"{r}_{key}"] for e in table]
            ax[k].plot(mid, ys, "o-", label=labels[r])
    ax[0].set_ylabel(f"target recall (IoU ≥ 0.5, conf ≥ {threshold:g})")
    ax[1].set_ylabel("target confidence (mean, 0 if missed)")
    for a in ax:
        a.set_xlabel("distance to the target (m)")
        a.set_ylim(0, 1.02)
        a.grid(alpha=0.3)
    ax[0].legend(fontsize=8, loc="lower left")
    fig.suptitle("NOVA detector: the target against distance (held-out rendered views)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def format_report(rep: Dict[str, object]) -> str:
    lines = [f"model {rep['model']}", f"{rep['frames']} held-out views, scene seeds {rep['scene_seeds']}, "
             f"operating threshold {rep.get('thresholds', rep['threshold'])}"]
    for r in RUNS:
        if r not in rep:
            continue
        lines.append(f"\n[{r}]")
        for name, v in rep[r].items():
            lines.append(f"  {name:14s} " + "  ".join(f"{k} {val}" for k, val in v.items()))
    lines.append("\nrange (target recall / mean confidence):")
    runs = [r for r in RUNS if r in rep]
    lines.append("  bin m     views  " + "  ".join(f"{r:>17s}" for r in runs))
    for e in rep["range"]:
        cells = "  ".join(f"{str(e[r + '_recall']):>8s}/{str(e[r + '_conf']):<8s}" for r in runs)
        lines.append(f"  {e['bin_m'][0]:>2}-{e['bin_m'][1]:<4}  {e['views']:5d}  {cells}")
    if "decoys" in rep:
        dc = rep["decoys"]
        lines.append(f"\ndecoys ({dc['trials']} trials × {dc['frames_per_trial']} frames): share of frames on the "
                     f"prompted mannequin: zoom {dc['zoom']['share_on_prompted']} (switches "
                     f"{dc['zoom']['switches_off_prompted']}), whole frame {dc['full']['share_on_prompted']} "
                     f"(switches {dc['full']['switches_off_prompted']})")
    lat = rep["latency_320x256"]
    lines.append(f"\nlatency 320×256 (onnxruntime, 2 threads): median {lat['median_ms']} ms, p99 {lat['p99_ms']} ms "
                 f"(load average {rep.get('load_average_before_latency')} on {rep.get('cpu_count')} CPUs)")
    if "latency_640x480" in rep:
        lat = rep["latency_640x480"]
        lines.append(f"latency 640×480: median {lat['median_ms']} ms, p99 {lat['p99_ms']} ms")
    if rep.get("macs_320x256"):
        lines.append(f"MACs 320×256: {rep['macs_320x256'] / 1e9:.3f} G")
    if "train" in rep:
        t = rep["train"]
        lines.append(f"params {t.get('params')}, trained {t.get('epochs')} epochs on {t.get('images')} images "
                     f"in {t.get('seconds')} s")
    return "\n".join(lines)


def format_markdown(rep: Dict[str, object]) -> str:
    """The report's tables in Markdown (for the README and the model card)."""
    runs = [r for r in RUNS if r in rep]
    head = {"zoom": "zoom crop 320×256", "full320": "whole frame → 320×256", "full640": "whole frame 640×480"}
    out = ["| input | target mAP50 | target mAP50-95 | vehicle mAP50 | person mAP50 | person mAP50-95 | "
           "P @ thr | R @ thr | FP / 100 frames |", "|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in runs:
        t, v, p, a = rep[r]["target"], rep[r]["vehicle"], rep[r]["person"], rep[r]["all@threshold"]
        out.append(f"| {head[r]} | {t['mAP50']} | {t['mAP50-95']} | {v['mAP50']} | {p['mAP50']} | "
                   f"{p['mAP50-95']} | {a['precision']} | {a['recall']} | {a['fp_per_100_frames']} |")
    out += ["", "| distance m | views | " + " | ".join(f"recall {head[r]}" for r in runs) + " |",
            "|---|---:|" + "---:|" * len(runs)]
    for e in rep["range"]:
        out.append(f"| {e['bin_m'][0]}–{e['bin_m'][1]} | {e['views']} | "
                   + " | ".join(f"{e[r + '_recall']} (conf {e[r + '_conf']})" for r in runs) + " |")
    if "decoys" in rep:
        dc = rep["decoys"]
        out += ["", f"Decoys ({dc['trials']} trials × {dc['frames_per_trial']} frames, three identical mannequins "
                f"1.2 m apart): share of frames with the box on the prompted one — zoom "
                f"{dc['zoom']['share_on_prompted']} ({dc['zoom']['switches_off_prompted']} switches), whole frame "
                f"{dc['full']['share_on_prompted']} ({dc['full']['switches_off_prompted']} switches)."]
    lat = rep["latency_320x256"]
    out += ["", f"Latency per 320×256 crop (onnxruntime, 2 threads, {lat['runs']} runs): median {lat['median_ms']} ms, "
            f"p99 {lat['p99_ms']} ms (load average {rep.get('load_average_before_latency')} on "
            f"{rep.get('cpu_count')} CPUs)."]
    return "\n".join(out) + "\n"


DECOY_SEED_BASE = EVAL_SEED_BASE + 100_000


def decoy_trials(det, threshold: float, trials: int = 12, frames: int = 20, seed_base: int = DECOY_SEED_BASE,
                 progress: bool = False) -> Dict[str, object]:
    """The seed's decoy figure: three identical mannequins 1.2 m apart across the target's path, the camera 8–20 m
    in front, 2.5 m up, drifting 3 m sideways over `frames` frames with ±3° attitude jitter; trial k prompts the
    mannequin k mod 3 with its true box. Each later frame the association takes the `person` box at or above the
    threshold that overlaps the last chosen box most (else the nearest centre within 3 box heights; else a miss).
    Zoom on: the detector sees AdaptiveZoom's crop around the last box; off: the whole frame at its input size.
    Returns the share of frames whose chosen box is on the prompted mannequin (IoU ≥ 0.5) per mode."""
    from nova.detection.dataset import CLASSES as _C
    from nova.detection.dataset import SceneSampler, look_at
    from nova.perception.zoom import AdaptiveZoom

    person = _C.index("person")
    res = {m: {"correct": 0, "frames": 0, "switches": 0} for m in ("zoom", "full")}
    bar = _progress(trials * frames, "decoys", progress)
    for trial in range(trials):
        spot = {}

        def place(traj, rng, spot=spot):
            n = traj.xy.shape[0]
            i0 = int(rng.integers(n // 5, 4 * n // 5))
            h = float(traj.heading[i0])
            spot.update(P=traj.xy[i0].copy(), h=h)
            nrm = np.array([-np.sin(h), np.cos(h)])
            return [tuple(traj.xy[i0] + o * nrm) for o in (-1.2, 0.0, 1.2)]

        s = SceneSampler(seed_base + trial, views=1, people_xy=place)
        try:
            rng = np.random.default_rng([seed_base, trial])
            P, h = spot["P"], spot["h"]
            fwd, nrm = np.array([np.cos(h), np.sin(h)]), np.array([-np.sin(h), np.cos(h)])
            traj = s.world.mission.trajectory
            ts = np.linspace(0.0, traj.duration_s, 200)
            far = [np.linalg.norm(traj.state(t).p_W[:2] - P) for t in ts]
            t = float(ts[int(np.argmax(far))])  # the target as far from the mannequins as its path allows
            people = sorted(lab for lab, c in s.label_class.items() if c == person)[-3:]
            prompted = people[trial % 3]
            d = float(rng.uniform(8.0, 20.0))
            state = {m: {"zoom": AdaptiveZoom(640, 480, *det.input_size), "last": None, "on": True} for m in res}
            for f in range(frames):
                xy = P - d * fwd + nrm * (-1.5 + 3.0 * f / max(frames - 1, 1))
                p = np.array([xy[0], xy[1], 2.5])
                jit = np.radians(rng.uniform(-3.0, 3.0, 3))
                R = look_at(p, np.array([P[0], P[1], 0.9]), jit[0], jit[1], jit[2])
                fr = s.renderer.observe(t, p, R)
                ys, xs = np.nonzero(fr.sim_truth.seg == prompted)
                true = None if xs.size == 0 else (0.5 * (xs.min() + xs.max() + 1), 0.5 * (ys.min() + ys.max() + 1),
                                                  float(xs.max() + 1 - xs.min()), float(ys.max() + 1 - ys.min()))
                for m, st in state.items():
                    if f == 0:
                        st["last"] = true
                        st["zoom"].update(true)
                        continue
                    crop = st["zoom"].window() if m == "zoom" else None
                    dets = [x for x in det.detect_image(fr.rgb, crop)
                            if x.label == "person" and x.confidence >= threshold]
                    chosen = _associate(dets, st["last"])
                    st["zoom"].update(None if chosen is None else chosen.box)
                    if chosen is not None:
                        st["last"] = chosen.box
                    ok = chosen is not None and true is not None and iou_cxcywh([chosen.box], [true])[0, 0] >= 0.5
                    if st["on"] and not ok and chosen is not None:
                        res[m]["switches"] += 1
                    st["on"] = ok or (chosen is None and st["on"])
                    res[m]["correct"] += int(ok)
                    res[m]["frames"] += 1
                bar.update(1)
        finally:
            s.close()
    bar.close()
    out: Dict[str, object] = {"trials": trials, "frames_per_trial": frames, "scene_seeds": [seed_base,
                              seed_base + trials - 1]}
    for m, r in res.items():
        out[m] = {"share_on_prompted": _r(r["correct"] / max(r["frames"], 1)), "frames": r["frames"],
                  "switches_off_prompted": r["switches"]}
    return out


def _associate(dets, last):
    """The detection overlapping `last` most; else the nearest centre within 3 box heights; else None."""
    if not dets or last is None:
        return None
    ious = iou_cxcywh([d.box for d in dets], [last])[:, 0]
    if ious.max() > 0:
        return dets[int(np.argmax(ious))]
    dist = [np.hypot(d.box[0] - last[0], d.box[1] - last[1]) for d in dets]
    k = int(np.argmin(dist))
    return dets[k] if dist[k] <= 3.0 * max(last[3], 1.0) else None
