"""Mission metrics (the seed's Table I plus safety and tracking counters) from the simulator's ground-truth log.

Ground truth is used here only; the autonomy stack never sees it. Definitions (docs/simulation.md):

* speed: ‖v_W‖ of the drone (km/h); target speed likewise; effort (the seed paper's "control effort", Table I):
  ‖a_W − g_W‖, the magnitude of the drone's true specific force, gravity included (thrust and rotor drag over the
  mass: ≈ 9.81 m/s² in hover; what a noise-free accelerometer reads); accel: ‖a_W‖, the acceleration over the
  ground without gravity (the figure called effort before issue 20); pitch: |pitch| (ZYX) of q_WB (deg); distance:
  horizontal drone–target distance (m, the quantity d_safe bounds), distance_3d the full one; rel_speed: ‖v_W −
  v_W,target‖, the drone's speed relative to the target (m/s, the paper's Table II "relative velocity").
  All of them are taken from the first target lock on (``metrics_start="acquisition"``).
* detection_rate: camera frames after the first lock whose accepted detection is the true target, over all those
  frames. target_detection_rate (the paper's "detections"): camera frames after the first lock in which the
  detection the pipeline associated with the track (chosen, whether the UKF then accepted it or not) is the true
  target, over all those frames. identity_switches: changes of the identity (true target 1 / decoy k ≥ 2: the
  labelled object whose segmentation box overlaps the detection best; 0 = no labelled pixel in the box, not
  counted) of the accepted detection.
* collisions: entries into contact (clearance − drone radius < 0) plus ground strikes (touch-downs after take-off
  faster than ``PlantConfig.ground_strike_mps``, also reported alone as ``ground_strikes``); min_clearance_m: the
  smallest clearance − radius (obstacles and decoys; the ground is not in it).
* lost_target_s: time after the first lock during which the estimate was stale (no accepted update for
  ``stale_after_s``).
"""

from __future__ import annotations

import math
from typing import Dict, Iterable, List, Mapping

import numpy as np

from nova.sim.vehicle import GRAVITY_MPS2

__all__ = ["GRAVITY_W_MPS2", "METRIC_FIELDS", "compute_metrics", "markdown_table"]

METRIC_FIELDS = (
    "speed_kmh_mean",
    "speed_kmh_max",
    "target_speed_kmh_max",
    "effort_mps2_mean",
    "effort_mps2_max",
    "pitch_deg_mean",
    "pitch_deg_max",
    "distance_m_mean",
    "distance_m_min",
    "d_safe_m",
    "detection_rate",
    "collisions",
    "ground_strikes",
    "min_clearance_m",
    "lost_target_s",
    "identity_switches",
    "sim_seconds",
    "wall_seconds",
    "realtime_factor",
    # issue 20 (the paper's definitions); appended so every earlier field keeps its place and meaning
    "accel_mps2_mean",
    "accel_mps2_max",
    "distance_3d_m_mean",
    "distance_3d_m_min",
    "rel_speed_mps_mean",
    "rel_speed_mps_max",
    "target_detection_rate",
)

GRAVITY_W_MPS2 = np.array([0.0, 0.0, -GRAVITY_MPS2])
"""g in W (z up, m/s²), the simulated plant's."""


def _pitch_deg(q: np.ndarray) -> np.ndarray:
    w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    return np.degrees(np.arcsin(np.clip(2.0 * (w * y - z * x), -1.0, 1.0)))


def _stats(a: np.ndarray) -> tuple:
    if a.size == 0:
        return float("nan"), float("nan")
    return float(np.mean(a)), float(np.max(a))


def compute_metrics(log: Mapping[str, np.ndarray], frames: List[dict], d_safe_m: float, sim_seconds: float,
                    wall_seconds: float, record_dt: float, collisions: int, min_clearance_m: float,
                    t_start: float, ground_strikes: int = 0) -> Dict[str, float]:
    """The metrics.json dictionary (exactly :data:`METRIC_FIELDS`) from the recorded log. ``collisions`` already
    includes the ``ground_strikes``."""
    t = log["t"]
    sel = t >= t_start
    v = log["v_W"][sel]
    speed = np.linalg.norm(v, axis=1) * 3.6
    tgt_speed = np.linalg.norm(log["target_v_W"], axis=1) * 3.6
    a_W = log["a_W"][sel]
    accel = np.linalg.norm(a_W, axis=1)
    effort = np.linalg.norm(a_W - GRAVITY_W_MPS2, axis=1)
    pitch = np.abs(_pitch_deg(log["q_WB"][sel]))
    rel = log["p_W"][sel] - log["target_p_W"][sel]
    dist = np.linalg.norm(rel[:, :2], axis=1)
    dist_3d = np.linalg.norm(rel, axis=1)
    rel_speed = np.linalg.norm(log["v_W"][sel] - log["target_v_W"][sel], axis=1)
    s_mean, s_max = _stats(speed)
    e_mean, e_max = _stats(effort)
    p_mean, p_max = _stats(pitch)
    d_mean = float(np.mean(dist)) if dist.size else float("nan")
    d_min = float(np.min(dist)) if dist.size else float("nan")
    after = [f for f in frames if f["t"] >= t_start]
    hits = sum(1 for f in after if f["accepted"] and f["identity"] == 1)
    det_rate = hits / len(after) if after else 0.0
    seen = sum(1 for f in after if f["identity"] == 1)  # identity is None without a chosen detection
    target_det_rate = seen / len(after) if after else 0.0
    switches = 0
    last = None
    for f in frames:
        # Label 0 (nothing labelled at the box centre: an occluder in front) is no identity.
        if f["accepted"] and f["identity"] is not None and f["identity"] > 0:
            if last is not None and f["identity"] != last:
                switches += 1
            last = f["identity"]
    stale = log["stale"][sel]
    lost = float(np.sum(stale) * record_dt)
    return {
        "speed_kmh_mean": s_mean,
        "speed_kmh_max": s_max,
        "target_speed_kmh_max": float(np.max(tgt_speed)) if tgt_speed.size else float("nan"),
        "effort_mps2_mean": e_mean,
        "effort_mps2_max": e_max,
        "pitch_deg_mean": p_mean,
        "pitch_deg_max": p_max,
        "distance_m_mean": d_mean,
        "distance_m_min": d_min,
        "d_safe_m": float(d_safe_m),
        "detection_rate": float(det_rate),
        "collisions": int(collisions),
        "ground_strikes": int(ground_strikes),
        "min_clearance_m": float(min_clearance_m),
        "lost_target_s": lost,
        "identity_switches": int(switches),
        "sim_seconds": float(sim_seconds),
        "wall_seconds": float(wall_seconds),
        "realtime_factor": float(sim_seconds / wall_seconds) if wall_seconds > 0 else float("inf"),
        "accel_mps2_mean": _stats(accel)[0],
        "accel_mps2_max": _stats(accel)[1],
        "distance_3d_m_mean": float(np.mean(dist_3d)) if dist_3d.size else float("nan"),
        "distance_3d_m_min": float(np.min(dist_3d)) if dist_3d.size else float("nan"),
        "rel_speed_mps_mean": _stats(rel_speed)[0],
        "rel_speed_mps_max": _stats(rel_speed)[1],
        "target_detection_rate": float(target_det_rate),
    }


def _fmt(v: float, nd: int = 1) -> str:
    if isinstance(v, float) and not math.isfinite(v):
        return "–"
    return f"{v:.{nd}f}"


def markdown_table(rows: Iterable[tuple]) -> str:
    """A Table-I-like Markdown table from (mission name, metrics dict) pairs."""
    head = ("| Mission | Speed km/h mean / max | Target max km/h | Effort m/s² mean / max | Pitch ° mean / max "
            "| Distance m mean / min | d_safe m | Detection % | Collisions | Min clearance m | Lost s "
            "| ID switches | Sim s | RTF |")
    sep = "|" + "---|" * 14
    lines = [head, sep]
    for name, m in rows:
        lines.append(
            f"| {name} | {_fmt(m['speed_kmh_mean'])} / {_fmt(m['speed_kmh_max'])} | {_fmt(m['target_speed_kmh_max'])} "
            f"| {_fmt(m['effort_mps2_mean'], 2)} / {_fmt(m['effort_mps2_max'], 2)} "
            f"| {_fmt(m['pitch_deg_mean'])} / {_fmt(m['pitch_deg_max'])} "
            f"| {_fmt(m['distance_m_mean'], 2)} / {_fmt(m['distance_m_min'], 2)} | {_fmt(m['d_safe_m'])} "
            f"| {_fmt(100 * m['detection_rate'])} | {m['collisions']} | {_fmt(m['min_clearance_m'], 2)} "
            f"| {_fmt(m['lost_target_s'], 2)} | {m['identity_switches']} | {_fmt(m['sim_seconds'])} "
            f"| {_fmt(m['realtime_factor'], 2)} |"
        )
    return "\n".join(lines) + "\n"
