"""`nova depth eval`: the completed depth against the truth on held-out rendered views, for the stereo alone, the
simulated stand-in and a network (docs/perception.md, "NOVA's depth network").

Views: the detector's scene sampler on scene seeds 9 000 500 + j (never in a data set: those stay below 9 000 000),
the simulated D455's measured depth beside the true one. Each view's depth is completed by a fresh native completion
(``smoothing_alpha`` 1: views are unrelated, the filter across frames would mix them) from its stereo and the
method's relative disparity. Scores on the pixels with a true depth in the camera's range:

* **AbsRel** = mean |z − z_true| / z_true over the pixels the method gives a depth, and its **coverage**; on *all*
  such pixels, on the **stereo holes** only (no stereo depth there) and on **thin structures** only (a pixel at
  least 1 m nearer than the true depth 8–15 px to both its left and its right: poles, trunks, branches, people) and
  **within 10 m** (where obstacles and the target are);
* **Spearman** ρ of the relative disparity against the true disparity 1/z (median over views): how monotone it is.
"""

from __future__ import annotations

from typing import Dict, Optional

import numpy as np

__all__ = ["EVAL_DEPTH_SEED_BASE", "evaluate_depth", "format_depth_report", "thin_mask"]

EVAL_DEPTH_SEED_BASE = 9_000_500


def thin_mask(z: np.ndarray, lo: int = 8, hi: int = 15, step_m: float = 1.0) -> np.ndarray:
    """Pixels at least step_m nearer than the true depth both lo–hi px to their left and to their right (inf
    counts as far)."""
    zz = np.where(np.isfinite(z), z, 1e6).astype(np.float32)
    H, W = zz.shape
    # the nearest of the window on each side (a far background on both sides makes the pixel thin)
    left_near = np.full((H, W), np.inf, np.float32)
    right_near = np.full((H, W), np.inf, np.float32)
    for d in range(lo, hi + 1):
        left_near[:, d:] = np.minimum(left_near[:, d:], zz[:, :-d])
        right_near[:, :-d] = np.minimum(right_near[:, :-d], zz[:, d:])
    return (zz + step_m <= left_near) & (zz + step_m <= right_near)


def _spearman(a: np.ndarray, b: np.ndarray) -> float:
    ra = np.argsort(np.argsort(a)).astype(np.float64)
    rb = np.argsort(np.argsort(b)).astype(np.float64)
    ra -= ra.mean()
    rb -= rb.mean()
    den = np.sqrt((ra * ra).sum() * (rb * rb).sum())
    return float((ra * rb).sum() / den) if den > 0 else float("nan")


def evaluate_depth(model: Optional[str] = None, frames: int = 120, seed: int = 0, progress: bool = True,
                   threads: int = 2) -> Dict[str, object]:
    """The report (JSON-ready): per method, AbsRel and coverage on all / holes / thin pixels and Spearman ρ.
    ``model``: the network's ONNX file (None: NOVA's shipped one when it exists, else no network row)."""
    from nova.config import NovaConfig
    from nova.depth.onnx import OnnxRelativeDisparity
    from nova.depth.simulated import SimulatedRelativeDisparity
    from nova.detection.dataset import _progress, iter_views
    from nova.perception import depth_completion_from_config
    from nova.sensors import CameraFrame, SimTruth

    if isinstance(frames, bool) or not isinstance(frames, int) or frames < 1:
        raise ValueError(f"--frames must be an int ≥ 1, got {frames!r}")
    if model is None:
        import os

        from nova.models import DEFAULT_DEPTH

        model = DEFAULT_DEPTH if os.path.isfile(DEFAULT_DEPTH) else None
    cfg = NovaConfig().updated({"perception": {"depth_completion": {"smoothing_alpha": 1.0}}})
    cam = cfg.camera
    methods = {"stereo alone": None, "simulated stand-in": "sim"}
    net = OnnxRelativeDisparity(model, threads=threads) if model is not None else None
    if net is not None:
        methods["network"] = net
    acc = {m: {"all": [0.0, 0, 0], "holes": [0.0, 0, 0], "thin": [0.0, 0, 0], "near": [0.0, 0, 0], "rho": []}
           for m in methods}
    rng = np.random.default_rng([seed, 77])
    views = iter_views(lambda j: EVAL_DEPTH_SEED_BASE + 1000 * seed + j,
                       lambda k: float(rng.uniform(2.0, 25.0)), depth=True)
    bar = _progress(frames, "eval", progress)
    n = 0
    for _, _, v in views:
        z, stereo = v.depth_m, v.stereo_m
        valid = np.isfinite(z) & (z >= cam.depth_min_m) & (z <= cam.depth_max_m)
        masks = {"all": valid, "holes": valid & ~(stereo > 0), "thin": valid & thin_mask(z), "near": valid & (z <= 10.0)}
        frame = CameraFrame(t=0.0, rgb=v.rgb, depth_m=stereo, sim_truth=SimTruth(z, v.seg, v.illumination))
        true_disp = np.where(np.isfinite(z), 1.0 / np.maximum(z, 1e-3), 0.0)
        for name, src in methods.items():
            if src is None:
                rel, completed = None, stereo
            else:
                rel = (SimulatedRelativeDisparity(seed=n) if src == "sim" else src).relative_disparity(frame)
                completed, _ = depth_completion_from_config(cfg.perception, cam).complete(stereo, rel)
            has = (completed > 0) & np.isfinite(completed)
            for key, mask in masks.items():
                m = mask & has
                a = acc[name][key]
                a[0] += float(np.sum(np.abs(completed[m] - z[m]) / z[m]))
                a[1] += int(m.sum())
                a[2] += int(mask.sum())
            if rel is not None:
                pick = rng.choice(z.size, size=min(4000, z.size), replace=False)  # the sky (disparity 0) too
                acc[name]["rho"].append(_spearman(rel.ravel()[pick], true_disp.ravel()[pick]))
        n += 1
        bar.update(1)
        if n >= frames:
            break
    views.close()
    bar.close()
    out: Dict[str, object] = {"frames": n, "model": model, "methods": {}}
    for name, a in acc.items():
        row = {}
        for key in ("all", "holes", "thin", "near"):
            s, k, tot = a[key]
            row[key] = {"absrel": round(s / k, 4) if k else None, "coverage": round(k / tot, 4) if tot else None}
        row["spearman_median"] = round(float(np.median(a["rho"])), 4) if a["rho"] else None
        out["methods"][name] = row
    if net is not None:
        from nova.bench.depth import measure

        out["latency"] = measure(model, threads, 30)
    return out


def format_depth_report(report: Dict[str, object]) -> str:
    lines = [f"Completed depth against the truth, {report['frames']} held-out rendered views "
             f"(model {report['model']}):", "",
             "| method | AbsRel all (coverage) | AbsRel stereo holes (coverage) | AbsRel thin (coverage) | "
             "AbsRel within 10 m (coverage) | Spearman ρ |", "|---|---|---|---|---|---|"]

    def cell(c):
        return "—" if c["absrel"] is None else f"{c['absrel']:.3f} ({100 * c['coverage']:.1f} %)"

    for name, row in report["methods"].items():
        rho = "—" if row["spearman_median"] is None else f"{row['spearman_median']:.3f}"
        lines.append(f"| {name} | {cell(row['all'])} | {cell(row['holes'])} | {cell(row['thin'])} | "
                     f"{cell(row['near'])} | {rho} |")
    if "latency" in report:
        lat = report["latency"]
        lines += ["", f"Network latency per 640×480 frame, {lat['threads']} threads: median {lat['median_ms']} ms, "
                      f"p99 {lat['p99_ms']} ms."]
    return "\n".join(lines)
