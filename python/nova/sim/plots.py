"""Matplotlib PNG plots of a mission: top-down paths, distance with d_safe, speed, pitch, detection/lock."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["write_plots"]


def write_plots(result: Any, out_dir: Path) -> list:
    """Write paths.png, distance.png, speed.png, pitch.png, tracking.png into out_dir; return their paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir = Path(out_dir)
    log = result.log
    t = log["t"]
    written = []

    def save(fig, name):
        path = out_dir / name
        fig.tight_layout()
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)

    fig, ax = plt.subplots(figsize=(7, 7))
    world = result.world
    if world is not None and hasattr(world, "plot_obstacles"):
        world.plot_obstacles(ax)
    ax.plot(log["target_p_W"][:, 0], log["target_p_W"][:, 1], "-", color="tab:red", label="target")
    ax.plot(log["p_W"][:, 0], log["p_W"][:, 1], "-", color="tab:blue", label="drone")
    ax.plot(log["p_W"][0, 0], log["p_W"][0, 1], "o", color="tab:blue")
    ax.plot(log["target_p_W"][0, 0], log["target_p_W"][0, 1], "o", color="tab:red")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"{result.name} (seed {result.seed}): top-down paths")
    ax.legend(loc="best")
    save(fig, "paths.png")

    rel = log["p_W"] - log["target_p_W"]
    dist = np.linalg.norm(rel[:, :2], axis=1)
    fig, ax = plt.subplots(figsize=(8, 3.5))
    ax.plot(t, dist, label="horizontal distance")
    ax.plot(t, np.linalg.norm(rel, axis=1), alpha=0.5, label="3-D distance")
    ax.axhline(result.d_safe_m, color="k", ls="--", label="d_safe")
    ax.axhline(result.d_safe_m - 0.5, color="tab:red", ls=":", label="d_safe − 0.5")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("m")
    ax.legend(loc="best")
    ax.set_title("drone–target distance")
    save(fig, "distance.png")

    fig, ax = plt.subplots(figsize=(8, 3.5))
    ax.plot(t, np.linalg.norm(log["v_W"], axis=1) * 3.6, label="drone")
    ax.plot(t, np.linalg.norm(log["target_v_W"], axis=1) * 3.6, label="target")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("km/h")
    ax.legend(loc="best")
    ax.set_title("speed")
    save(fig, "speed.png")

    q = log["q_WB"]
    pitch = np.degrees(np.arcsin(np.clip(2.0 * (q[:, 0] * q[:, 2] - q[:, 3] * q[:, 1]), -1, 1)))
    fig, ax = plt.subplots(figsize=(8, 3.5))
    ax.plot(t, pitch)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("pitch (deg)")
    ax.set_title("pitch")
    save(fig, "pitch.png")

    fig, ax = plt.subplots(figsize=(8, 3))
    ft = np.array([f["t"] for f in result.frames]) if result.frames else np.zeros(0)
    acc = np.array([1.0 if (f["accepted"] and f["identity"] in (0, 1, None)) else 0.0 for f in result.frames])
    decoy = np.array([1.0 if (f["accepted"] and (f["identity"] or 0) >= 2) else 0.0 for f in result.frames])
    if ft.size:
        ax.plot(ft, acc, ".", ms=2, label="target detected + accepted")
        if decoy.any():
            ax.plot(ft[decoy > 0], np.full(int(decoy.sum()), 0.5), "x", color="tab:red", label="decoy accepted")
    ax.plot(t, np.asarray(log["locked"], dtype=float) * 1.1, "-", lw=1, label="locked (fresh estimate)")
    ax.set_ylim(-0.1, 1.3)
    ax.set_xlabel("t (s)")
    ax.set_title("detection / lock")
    ax.legend(loc="lower right", fontsize=8)
    save(fig, "tracking.png")
    return written
