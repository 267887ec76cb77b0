"""Collision post-mortem (issue 24): a run that hits an obstacle, or comes closer to one than the CBF radius, explains
itself in DIR/postmortem.json, DIR/postmortem.md and DIR/postmortem.png.

Two parts:

* :class:`FlightRecorder`, the recording. The runner calls ``attach`` once and ``on_control`` / ``on_clearance`` on
  its control (50 Hz) and clearance (200 Hz) ticks. Per control tick it keeps what the NMPC was given and gave back
  (the obstacle points and their velocities in T, the estimate x̂'s p_T and v_T, the plan X, U, ``max_slack``,
  status) next to the true pose; per clearance tick the true clearance. It reads the controller through a tap (a
  transparent proxy around ``pipeline.controller``) and feeds nothing back: the run is bit-for-bit the same.
* :func:`analyse` / :func:`write_postmortem`, offline. An event is one contiguous episode with the drone's centre
  closer than ``control.nmpc.cbf_radius_m`` to an obstacle surface (clearance metric < radius − the 0.2 m body), at
  its worst point; a collision when the clearance metric is < 0. For each, the simulator's ground truth (the
  primitive of ``world.obstacles`` or a decoy nearest the drone) is used to find that obstacle among the points
  the NMPC received over the preceding seconds. **Ground truth is used here only, after the run.** The points are
  placed in W with the *true* drone pose: s_W = p_W(true) + (s_T − p̂_T), i.e. the offset the pipeline measured
  from its own estimate, put at the true position (T's axes are W's axes).

Classification (first that applies): ``not seen`` (no point on the obstacle in the look-back window), ``seen too
late`` (first seen nearer than the braking distance v²/(2 a_max) at that time), ``dropped`` (seen, then absent
from the points before the event; the reason at the first tick it was missing: out of view, beyond the stereo
range, occluded, too thin for stereo, outside the corridor, not in the top-K), ``constraint gave way`` (in the
points until the event and its CBF rows in slack), ``held on its points`` (in the points, no slack: the points
did not stand for the surface that was hit).
"""

from __future__ import annotations

import json
import math
import shutil
import textwrap
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np

from nova.rotations import rotation_matrix

__all__ = ["FlightRecorder", "PostmortemSettings", "analyse", "cbf_rows", "find_episodes", "write_postmortem"]

GRAVITY = 9.81


class PostmortemSettings:
    """Windows and tolerances of the analysis (documented in docs/simulation.md, "Collision post-mortem")."""

    def __init__(self, lookback_s: float = 5.0, cbf_window_s: float = 2.0, on_obstacle_m: float = 0.3,
                 on_obstacle_sigmas: float = 3.0, merge_gap_s: float = 0.5, dropped_after_s: float = 0.1,
                 threshold_m: Optional[float] = None) -> None:
        self.lookback_s = lookback_s
        """Seconds before the event searched for the obstacle among the points."""
        self.cbf_window_s = cbf_window_s
        """Seconds before the event whose CBF rows are reported."""
        self.on_obstacle_m = on_obstacle_m
        """A point is on the obstacle when that primitive is its nearest and it lies within on_obstacle_m +
        on_obstacle_sigmas · σ_z(range) of its surface (σ_z = z² σ_d / (f_x B), the simulated stereo noise)."""
        self.on_obstacle_sigmas = on_obstacle_sigmas
        self.merge_gap_s = merge_gap_s
        """Episodes closer together than this (s) are one event."""
        self.dropped_after_s = dropped_after_s
        """Last seen more than this before the event (s; two frames at 30 Hz + a control tick): dropped."""
        self.threshold_m = threshold_m
        """Centre-to-surface distance that opens an episode (m); None: control.nmpc.cbf_radius_m."""


# ---------------------------------------------------------------------------------------------------- recording


def _control_input(args: tuple, kwargs: dict) -> Tuple[float, np.ndarray, np.ndarray, np.ndarray, Optional[np.ndarray]]:
    """(t, p_T, v_T, obstacles_T, obstacle_velocities_T) of a controller call: one input message with those
    fields, or the positional form ``command(t, p_T, v_T, q_TB, w_B, pixel_x, obstacles_T,
    obstacle_velocities_T=None)``."""
    if len(args) == 1 and not kwargs and hasattr(args[0], "obstacles_T"):
        m = args[0]
        return (float(m.t), np.asarray(m.p_T, dtype=float), np.asarray(m.v_T, dtype=float),
                np.asarray(m.obstacles_T, dtype=float).reshape(-1, 3),
                None if getattr(m, "obstacle_velocities_T", None) is None
                else np.asarray(m.obstacle_velocities_T, dtype=float).reshape(-1, 3))
    names = ("t", "p_T", "v_T", "q_TB", "w_B", "pixel_x", "obstacles_T", "obstacle_velocities_T")
    a = dict(zip(names, args))
    a.update(kwargs)
    vel = a.get("obstacle_velocities_T")
    return (float(a["t"]), np.asarray(a["p_T"], dtype=float), np.asarray(a["v_T"], dtype=float),
            np.asarray(a["obstacles_T"], dtype=float).reshape(-1, 3),
            None if vel is None else np.asarray(vel, dtype=float).reshape(-1, 3))


class _ControllerTap:
    """The pipeline's controller, unchanged, with the inputs and result of its last ``command`` kept aside."""

    def __init__(self, inner: Any) -> None:
        self._inner = inner
        self.last: Optional[dict] = None

    def __getattr__(self, name: str) -> Any:
        return getattr(self._inner, name)

    def command(self, *args: Any, **kwargs: Any) -> Any:
        out = self._inner.command(*args, **kwargs)
        t, p_T, v_T, obs, vel = _control_input(args, kwargs)
        k = getattr(self._inner, "max_obstacles", None)
        if k is not None:  # the controller hands the NMPC the first max_obstacles points
            obs = obs[: int(k)]
            vel = None if vel is None else vel[: len(obs)]
        if vel is None:
            vel = np.zeros_like(obs)
        res = getattr(self._inner, "last_result", None)
        ok = bool(getattr(res, "ok", False))
        self.last = {"t": t, "p_T": p_T.copy(), "v_T": v_T.copy(), "obstacles_T": obs.copy(),
                     "velocities_T": vel.copy(),
                     "max_slack": float(getattr(res, "max_slack", math.nan)) if res is not None else math.nan,
                     "status": str(getattr(res, "status", "")),
                     "ground_z_T": getattr(args[0] if args else kwargs.get("inp"), "ground_z_T", None),
                     "gated": int(getattr(self._inner, "gated_points", 0)),
                     "goal_angle_rad": float(getattr(args[0] if args else kwargs.get("inp"), "goal_angle_rad", 0.0)),
                     "X": np.array(res.X, dtype=float) if ok else None,
                     "U": np.array(res.U, dtype=float) if ok else None}
        return out


class FlightRecorder:
    """What a post-mortem needs from a run (see the module docstring). Optional: the runner records only when one
    is given (``run_mission(..., recorder=FlightRecorder())``; ``nova sim`` always gives one)."""

    def __init__(self) -> None:
        self.control: List[dict] = []
        self.clearance: Dict[str, list] = {"t": [], "clearance_m": [], "p_W": [], "v_W": [], "on_ground": []}
        self.world: Any = None
        self.config: Any = None
        self.sim: Any = None
        self._tap: Optional[_ControllerTap] = None
        self._velocity: Any = None
        self._goal: Any = None

    def attach(self, pipeline: Any, world: Any, config: Any, sim: Any) -> None:
        """Tap the pipeline's controller; keep the world (its true geometry) and configurations for the analysis."""
        self.world, self.config, self.sim = world, config, sim
        self._velocity = getattr(pipeline, "world_velocity", None)  # its horizontal std, for the trace
        self._goal = getattr(pipeline, "goal", None)  # the std its trail gate read
        ctrl = getattr(pipeline, "controller", None)
        if ctrl is not None and hasattr(ctrl, "command"):
            self._tap = ctrl if isinstance(ctrl, _ControllerTap) else _ControllerTap(ctrl)
            pipeline.controller = self._tap

    def on_control(self, t: float, state: Any, cmd: Any) -> None:
        """After the control tick at t: the NMPC's inputs and plan if it ran at t, with the true state."""
        got = self._tap.last if self._tap is not None else None
        if got is not None and abs(got["t"] - t) > 1e-9:
            got = None
        if self._tap is not None:
            self._tap.last = None
        v = self._velocity
        self.control.append({"t": float(t), "p_W": np.array(state.p_W, dtype=float),
                             "v_W": np.array(state.v_W, dtype=float), "q_WB": np.array(state.q_WB, dtype=float),
                             "mode": str(getattr(cmd, "mode", "")), "nmpc": got,
                             "v_W_std": float(v.horizontal_std()) if v is not None else math.nan,
                             "goal_std": float(getattr(self._goal, "velocity_std_mps", math.nan))})

    def on_clearance(self, t: float, clearance_m: float, state: Any) -> None:
        """On every clearance tick: the true clearance (m, the 0.2 m body subtracted) and state."""
        c = self.clearance
        c["t"].append(float(t))
        c["clearance_m"].append(float(clearance_m))
        c["p_W"].append(np.array(state.p_W, dtype=float))
        c["v_W"].append(np.array(state.v_W, dtype=float))
        c["on_ground"].append(bool(getattr(state, "on_ground", False)))


# ------------------------------------------------------------------------------------------------- geometry


def _signed_distance(prims: Any, idx: np.ndarray, P: np.ndarray) -> np.ndarray:
    """Signed distance (m) of every point P (M, 3) to every primitive idx (S,): (M, S). Same formulas as
    :meth:`nova.sim.world.primitives.Primitives.distance`."""
    idx = np.atleast_1d(np.asarray(idx, dtype=int))
    P = np.asarray(P, dtype=float).reshape(-1, 3)
    centre, half, yaw, kind = prims.centre[idx], prims.half[idx], prims.yaw[idx], prims.kind[idx]
    d = P[:, None, :] - centre[None, :, :]
    c, s = np.cos(yaw)[None, :], np.sin(yaw)[None, :]
    lx = c * d[..., 0] + s * d[..., 1]
    ly = -s * d[..., 0] + c * d[..., 1]
    q = np.stack([np.abs(lx), np.abs(ly), np.abs(d[..., 2])], axis=-1) - half[None]
    box = np.linalg.norm(np.maximum(q, 0.0), axis=-1) + np.minimum(q.max(axis=-1), 0.0)
    dr = np.hypot(d[..., 0], d[..., 1]) - half[None, :, 0]
    dz = np.abs(d[..., 2]) - half[None, :, 2]
    cyl = np.hypot(np.maximum(dr, 0.0), np.maximum(dz, 0.0)) + np.minimum(np.maximum(dr, dz), 0.0)
    return np.where(kind[None, :] == 0, cyl, box)


def _closest_point(prims: Any, j: int, p: np.ndarray) -> np.ndarray:
    """The point of primitive j nearest to p (p itself when inside)."""
    c, h, yaw = prims.centre[j], prims.half[j], float(prims.yaw[j])
    d = np.asarray(p, dtype=float) - c
    if prims.kind[j] == 0:
        r = math.hypot(d[0], d[1])
        k = min(1.0, h[0] / r) if r > 1e-12 else 0.0
        return c + np.array([d[0] * k, d[1] * k, float(np.clip(d[2], -h[2], h[2]))])
    cy, sy = math.cos(yaw), math.sin(yaw)
    local = np.array([cy * d[0] + sy * d[1], -sy * d[0] + cy * d[1], d[2]])
    local = np.clip(local, -h, h)
    return c + np.array([cy * local[0] - sy * local[1], sy * local[0] + cy * local[1], local[2]])


def _surface_samples(prims: Any, j: int, step: float = 0.25) -> np.ndarray:
    """Points on primitive j's surface (≈ step apart, at most ~2000)."""
    c, h, yaw = prims.centre[j], prims.half[j], float(prims.yaw[j])
    if prims.kind[j] == 0:
        n_a = int(np.clip(math.ceil(2 * math.pi * h[0] / step), 12, 48))
        n_z = int(np.clip(math.ceil(2 * h[2] / step) + 1, 2, 64))
        a = np.linspace(0, 2 * math.pi, n_a, endpoint=False)
        z = np.linspace(-h[2], h[2], n_z)
        A, Z = np.meshgrid(a, z)
        return np.stack([c[0] + h[0] * np.cos(A).ravel(), c[1] + h[0] * np.sin(A).ravel(), c[2] + Z.ravel()], 1)
    n = [int(np.clip(math.ceil(2 * hi / (0.5 * step)) + 1, 2, 40)) for hi in h]
    g = np.stack(np.meshgrid(*[np.linspace(-hi, hi, ni) for hi, ni in zip(h, n)], indexing="ij"), -1).reshape(-1, 3)
    on = np.any(np.isclose(np.abs(g), h[None], atol=1e-9), axis=1)
    g = g[on]
    cy, sy = math.cos(yaw), math.sin(yaw)
    return c + np.stack([cy * g[:, 0] - sy * g[:, 1], sy * g[:, 0] + cy * g[:, 1], g[:, 2]], 1)


def _braking(config: Any, sim: Any) -> Dict[str, Any]:
    """Largest horizontal deceleration at constant height: a_max = √((T_max/m)² − g²) with the true airframe's
    T_max = thrust_scale · 4 k_τ u_max² and true mass (1 + mass_error)·m, lowered to g·tan(tilt_max) when the
    NMPC's tilt limit is tighter."""
    plant = getattr(sim, "plant", None)
    v = getattr(plant, "vehicle", None)
    v = config.control.vehicle if v is None else v
    mass = v.mass_kg * (1.0 + float(getattr(plant, "mass_error", 0.0)))
    t_max = float(getattr(plant, "thrust_scale", 1.0)) * 4.0 * v.k_tau * v.u_max ** 2
    a_tot = t_max / mass
    a_h = math.sqrt(max(a_tot ** 2 - GRAVITY ** 2, 0.0))
    tilt = math.radians(float(config.control.nmpc.tilt_max_deg))
    limit = "thrust (4 k_τ u_max² / m_true, level flight)"
    if tilt < math.pi / 2 and GRAVITY * math.tan(tilt) < a_h:
        a_h = GRAVITY * math.tan(tilt)
        limit = f"tilt_max {config.control.nmpc.tilt_max_deg:g}°"
    return {"a_max_mps2": a_h, "limited_by": limit, "thrust_max_N": t_max, "mass_true_kg": mass,
            "tilt_deg": math.degrees(math.atan2(a_h, GRAVITY))}


# ------------------------------------------------------------------------------------------------- episodes


def find_episodes(t: np.ndarray, clearance_m: np.ndarray, threshold_m: float,
                  merge_gap_s: float = 0.5) -> List[Tuple[int, int, int]]:
    """(first, last, worst) sample indices of each episode with clearance < threshold_m; episodes less than
    merge_gap_s apart are one."""
    t = np.asarray(t, dtype=float)
    below = np.asarray(clearance_m, dtype=float) < threshold_m
    if not below.any():
        return []
    edges = np.flatnonzero(np.diff(np.concatenate([[0], below.astype(int), [0]])))
    runs = [[int(a), int(b) - 1] for a, b in zip(edges[::2], edges[1::2])]
    merged = [runs[0]]
    for a, b in runs[1:]:
        if t[a] - t[merged[-1][1]] < merge_gap_s:
            merged[-1][1] = b
        else:
            merged.append([a, b])
    c = np.asarray(clearance_m, dtype=float)
    return [(a, b, a + int(np.argmin(c[a:b + 1]))) for a, b in merged]


# ------------------------------------------------------------------------------------------------- analysis


class _Camera:
    def __init__(self, world: Any) -> None:
        self.world = world
        cam = world.camera
        self.fx, self.fy, self.cx, self.cy = cam.fx, cam.fy, cam.cx, cam.cy
        self.w, self.h = cam.width, cam.height
        self.z_min, self.z_max = cam.depth_min_m, cam.depth_max_m
        self.baseline = cam.baseline_m

    def pose(self, p_W: np.ndarray, q_WB: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        return self.world.camera_pose(p_W, q_WB)

    def project(self, P_W: np.ndarray, p_WC: np.ndarray, R_WC: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        """(points in C (M, 3), inside the image (M,) bool)."""
        P_C = (P_W - p_WC) @ R_WC
        z = P_C[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            u = self.fx * P_C[:, 0] / z + self.cx
            v = self.fy * P_C[:, 1] / z + self.cy
        inside = (z > 1e-6) & (u >= 0) & (u < self.w) & (v >= 0) & (v < self.h)
        return P_C, inside


def _stereo_sigma(z: np.ndarray, cam: _Camera) -> np.ndarray:
    try:
        from nova.sim.world.stereo import StereoSettings

        sd = StereoSettings().sigma_disparity_px
    except ImportError:
        sd = 0.08
    return np.asarray(z, dtype=float) ** 2 * sd / (cam.fx * cam.baseline)


def _thin_min_px() -> float:
    try:
        from nova.sim.world.stereo import StereoSettings

        return float(StereoSettings().thin_min_px)
    except ImportError:
        return 5.0


def _all_primitives(world: Any) -> Tuple[Any, List[str]]:
    """world.obstacles + the decoys (what the clearance is measured to), with a label per row."""
    from nova.sim.world.primitives import Primitives

    parts = [world.obstacles] + list(getattr(world, "decoy_parts", []))
    prims = Primitives.concat(parts)
    labels = []
    for n, part in enumerate(parts):
        for i in range(len(part)):
            if n == 0:
                cat = part.category[i] if part.category else "obstacle"
                labels.append(f"{cat} #{i}")
            else:
                labels.append(f"decoy {n + 1} part {i}")
    return prims, labels


def _visibility(prims: Any, j: int, near: np.ndarray, samples: np.ndarray, cam: _Camera, p_W: np.ndarray,
                q_WB: np.ndarray, corridor: Any, v_W: np.ndarray) -> Dict[str, Any]:
    """Where primitive j stands for the camera at this pose (true pose; occlusion by the other primitives tested on
    up to 6 of its visible samples, the ground not counted)."""
    p_WC, R_WC = cam.pose(p_W, q_WB)
    P_C, inside = cam.project(samples, p_WC, R_WC)
    rng = np.linalg.norm(P_C, axis=1)
    in_fov = bool(inside.any())
    in_range_mask = inside & (P_C[:, 2] >= cam.z_min) & (P_C[:, 2] <= cam.z_max)
    in_range = bool(in_range_mask.any())
    out = {"in_fov": in_fov, "in_range": in_range, "occluded": False, "too_thin": False, "in_corridor": False,
           "off_axis_deg": float("nan")}
    # angle of the primitive's nearest point off the optical axis
    q = _closest_point(prims, j, p_WC)
    qc = (q - p_WC) @ R_WC
    out["off_axis_deg"] = math.degrees(math.atan2(math.hypot(qc[0], qc[1]), qc[2]))
    if in_range:
        idx = np.flatnonzero(in_range_mask)
        idx = idx[np.argsort(rng[idx])]
        pick = idx[np.unique(np.linspace(0, len(idx) - 1, min(6, len(idx))).astype(int))]
        others = near[near != j]
        blocked = 0
        for s in samples[pick]:
            seg = s - p_WC
            L = float(np.linalg.norm(seg))
            if L < 0.2 or not len(others):
                continue
            u = seg / L
            # primitives whose footprint comes within reach of the segment (xy), then sampled exactly
            rel = prims.centre[others, :2] - p_WC[None, :2]
            along = np.clip(rel @ u[:2] / max(float(np.dot(u[:2], u[:2])), 1e-12), 0.0, L)
            foot = np.linalg.norm(rel - along[:, None] * u[None, :2], axis=1)
            cand = others[foot < prims.radius_xy[others] + 0.05]
            if not len(cand):
                continue
            ts = np.arange(0.1, L - 0.15, 0.1)
            if not len(ts):
                continue
            if (_signed_distance(prims, cand, p_WC[None] + ts[:, None] * u[None]) < 0).any():
                blocked += 1
        out["occluded"] = blocked == len(pick) and blocked > 0
        thin = float(prims.thin_m[j])
        if thin > 0:
            z_near = float(P_C[in_range_mask, 2].min())
            out["too_thin"] = cam.fx * thin < _thin_min_px() * z_near
    # corridor: a tube of the robot's Q_x × Q_y cross-section along the corridor's centre ray, within the range
    u = np.array([0.0, 0.0, 1.0])
    if corridor is not None and getattr(corridor, "corridor", "optical_axis") == "velocity":
        v_C = R_WC.T @ v_W
        if v_C[2] > 1e-6 and np.linalg.norm(v_C) >= corridor.min_speed_mps:
            u = v_C / v_C[2]
    qx = 0.4 if corridor is None else corridor.robot_qx_m
    qy = 0.2 if corridor is None else corridor.robot_qy_m
    zs = np.arange(cam.z_min, cam.z_max + 1e-9, 0.05)
    xo = np.linspace(-qx / 2, qx / 2, max(3, int(math.ceil(qx / 0.1)) + 1))
    yo = np.linspace(-qy / 2, qy / 2, max(3, int(math.ceil(qy / 0.1)) + 1))
    XO, YO = np.meshgrid(xo, yo)
    off = np.stack([XO.ravel(), YO.ravel(), np.zeros(XO.size)], 1)
    # cheap reject: the primitive's bounding sphere against the ray
    c_C = (prims.centre[j] - p_WC) @ R_WC
    bound = float(np.linalg.norm(prims.half[j])) + math.hypot(qx, qy)
    ray = u / np.linalg.norm(u)
    along = float(c_C @ ray)
    if np.linalg.norm(c_C - along * ray) <= bound and along > -bound:
        tube_C = (zs[:, None, None] * u[None, None, :] + off[None]).reshape(-1, 3)
        tube_W = tube_C @ R_WC.T + p_WC
        out["in_corridor"] = bool((_signed_distance(prims, j, tube_W)[:, 0] <= 0).any())
    return out


def cbf_rows(X: np.ndarray, U: np.ndarray, obstacles_T: np.ndarray, velocities_T: np.ndarray, params: Any,
             cbf_lambda: float, radius_m: float, dt: float) -> np.ndarray:
    """c[k, i] = ḧ + 2λḣ + λ²h of point i at node k = 0..N−1 of a returned plan (X (N+1, 13), U (N, 4)), the point
    at the node's time s_i + w_i k dt: the rows the NMPC's merit evaluates, so max(0, −min c) is its max_slack.
    Recomputed with :func:`nova._core.control.hocbf` (the NMPC does not expose its rows)."""
    from nova._core.control import hocbf

    S = np.asarray(obstacles_T, dtype=float).reshape(-1, 3)
    W = np.asarray(velocities_T, dtype=float).reshape(-1, 3)
    c = np.empty((U.shape[0], len(S)))
    for k in range(U.shape[0]):
        for i in range(len(S)):
            c[k, i] = hocbf(X[k], U[k], S[i] + k * dt * W[i], params, cbf_lambda, radius_m, W[i])["c"]
    return c


def _cbf_rows(tick: dict, params: Any, lam: float, radius: float, dt: float) -> Optional[np.ndarray]:
    n = tick["nmpc"]
    if n is None or n["X"] is None or not len(n["obstacles_T"]):
        return None
    return cbf_rows(n["X"], n["U"], n["obstacles_T"], n["velocities_T"], params, lam, radius, dt)


def _num(x: Any, nd: int = 3) -> Any:
    if x is None:
        return None
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    x = float(x)
    return round(x, nd) if math.isfinite(x) else (None if math.isnan(x) else ("inf" if x > 0 else "-inf"))


def analyse(recorder: FlightRecorder, settings: PostmortemSettings = PostmortemSettings()) -> List[Dict[str, Any]]:
    """The events of a recorded run, each a JSON-ready dict (see the module docstring)."""
    world, config, sim = recorder.world, recorder.config, recorder.sim
    clr = recorder.clearance
    if world is None or not clr["t"]:
        return []
    body = float(sim.plant.drone_radius_m)
    cbf_radius = float(config.control.nmpc.cbf_radius_m)
    threshold = cbf_radius if settings.threshold_m is None else settings.threshold_m
    t_c = np.asarray(clr["t"])
    c_m = np.asarray(clr["clearance_m"])
    events = []
    for a, b, w in find_episodes(t_c, c_m + body, threshold, settings.merge_gap_s):
        events.append(_obstacle_event(recorder, settings, a, b, w, threshold))
    events.extend(_ground_strikes(recorder))
    events.sort(key=lambda e: e["t_s"])
    for n, e in enumerate(events, 1):
        e["id"] = n
    return events


def _ground_strikes(recorder: FlightRecorder) -> List[Dict[str, Any]]:
    """Touch-downs after take-off faster than ground_strike_mps (the runner's rule), with the NMPC's floor."""
    clr, sim = recorder.clearance, recorder.sim
    strike = float(sim.plant.ground_strike_mps)
    og = clr["on_ground"]
    out = []
    for i in range(1, len(og)):
        vz = float(clr["v_W"][i - 1][2])
        if og[i] and not og[i - 1] and vz < -strike:
            t = clr["t"][i]
            v = clr["v_W"][i - 1]
            out.append({"kind": "ground strike", "t_s": _num(t), "clearance_m": None,
                        "drone": {"p_W": [_num(x) for x in clr["p_W"][i]], "v_W": [_num(x) for x in v],
                                  "speed_mps": _num(np.linalg.norm(v)), "v_z_mps": _num(vz)},
                        "classification": "ground strike",
                        "summary": f"ground strike at {t:.2f} s, {-vz:.1f} m/s down (the NMPC's floor row is "
                                   "not part of this analysis)"})
    return out


def _obstacle_event(rec: FlightRecorder, st: PostmortemSettings, a: int, b: int, w: int,
                    threshold: float) -> Dict[str, Any]:
    """One collision or close pass: the obstacle at the worst sample w of episode [a, b], its track among the NMPC's
    points, the CBF rows, the braking numbers and a classification."""
    world, config, sim = rec.world, rec.config, rec.sim
    clr = rec.clearance
    body = float(sim.plant.drone_radius_m)
    cbf_radius = float(config.control.nmpc.cbf_radius_m)
    t_e = float(clr["t"][w])
    p_e, v_e = clr["p_W"][w], clr["v_W"][w]
    c_e = float(clr["clearance_m"][w])
    prims, labels = _all_primitives(world)
    j = int(np.argmin(prims.distance(p_e)))
    cam = _Camera(world)
    brake = _braking(config, sim)
    a_max = brake["a_max_mps2"]
    n_cfg = config.control.nmpc
    speed_e = float(np.linalg.norm(v_e))

    # control ticks in the look-back window
    ticks = [k for k in rec.control if t_e - st.lookback_s <= k["t"] <= t_e + 1e-9]
    track = _obstacle_track(rec, st, prims, j, cam, ticks, p_e)
    first = next((r for r in track if r["ranks"]), None)
    cbf = _cbf_window(config, st, ticks, track, t_e)
    cls, flags, dropped_reason, slack_obstacle, slack_obstacle_late = _classify(track, cbf, t_e, st, a_max)
    stop_extra = _reaction_s(config, sim, rec)

    # where the drone started (the first clearance sample) and how far this obstacle was from there
    p_start = clr["p_W"][0]
    start_clear = float(prims.distance(p_start, np.array([j]))[0]) - body
    notes = []
    if start_clear + body < cbf_radius:
        notes.append(f"the drone started {start_clear:.2f} m (clearance) from this obstacle, inside the CBF radius")
    if first is not None and first["distance_m"] < cbf_radius:
        notes.append(f"already inside the CBF radius when first seen ({first['distance_m']:.2f} m < "
                     f"{cbf_radius:g} m): the CBF cannot hold from inside")
    q_WB = rec.control[-1]["q_WB"] if not ticks else ticks[-1]["q_WB"]
    kind = "collision" if c_e < 0 else "clearance below the CBF radius"
    ev = {
        "kind": kind, "t_s": _num(t_e), "episode_s": [_num(clr["t"][a]), _num(clr["t"][b])],
        "clearance_m": _num(c_e), "centre_distance_m": _num(c_e + body),
        "threshold_m": _num(threshold), "cbf_radius_m": _num(cbf_radius), "drone_radius_m": _num(body),
        "drone": {"p_W": [_num(x) for x in p_e], "v_W": [_num(x) for x in v_e], "speed_mps": _num(speed_e),
                  "speed_kmh": _num(3.6 * speed_e, 1), "braking_distance_m": _num(speed_e ** 2 / (2 * a_max)),
                  "distance_from_start_m": _num(np.linalg.norm(p_e - p_start)),
                  "start_clearance_to_obstacle_m": _num(start_clear),
                  "stopping_distance_m": _num(speed_e ** 2 / (2 * a_max) + speed_e * stop_extra)},
        "braking": {k2: (_num(v2) if not isinstance(v2, str) else v2) for k2, v2 in brake.items()}
        | {"reaction_s": _num(stop_extra),
           "note": "braking distance v²/(2 a_max), from the speed then; stopping distance adds v × reaction "
                   "(perception latency + a camera frame + a control tick + pitching through the braking tilt at "
                   "the inner loop's pitch-rate limit)"},
        "obstacle": _obstacle_geometry(prims, labels, j, p_e, q_WB, clr["p_W"][a], clr["v_W"][a], track),
        "track": _track_summary(rec, st, track, a_max, stop_extra),
        "cbf": {"window_s": _num(st.cbf_window_s), "lambda": _num(n_cfg.cbf_lambda),
                "radius_m": _num(n_cfg.cbf_radius_m), "slack_weight": _num(n_cfg.slack_weight),
                "obstacle_max_slack": _num(slack_obstacle, 4),
                "obstacle_max_slack_last_0.5s": _num(slack_obstacle_late, 4),
                "max_slack_reported": _num(max((e["max_slack_reported"] or 0.0) for e in cbf) if cbf else None, 4),
                "rows_note": "c[k, i] recomputed with nova._core.control.hocbf at the returned plan (X, U) and the "
                             "points it was given (the rows the NMPC's merit and max_slack evaluate); the QP's "
                             "multipliers (which rows were active) are not exposed",
                "ticks": cbf},
        "classification": cls, "flags": flags, "dropped_reason": dropped_reason, "notes": notes,
    }
    ev["summary"] = _summary(ev)
    ev["_series"] = track  # for the plot; not written to JSON
    return ev


def _track_summary(rec: FlightRecorder, st: PostmortemSettings, track: List[dict], a_max: float,
                   stop_extra: float) -> Dict[str, Any]:
    """The obstacle's track among the NMPC's points: first and last seen (distance, TTC, speed, braking and
    stopping distance, rank against K), the intervals it was seen, why it was missing, and every tick."""
    seen = [r for r in track if r["ranks"]]
    reasons: Dict[str, int] = {}
    for r in track:
        if not r["ranks"]:
            key = _why_missing(r)
            reasons[key] = reasons.get(key, 0) + 1

    def at(r):
        if r is None:
            return None
        br = _braking_distance(r["speed_mps"], a_max)
        return {"t_s": _num(r["t"]), "distance_m": _num(r["distance_m"]), "ttc_s": _num(r["ttc_s"]),
                "speed_mps": _num(r["speed_mps"]), "braking_distance_m": _num(br),
                "stopping_distance_m": _num(br + r["speed_mps"] * stop_extra),
                "rank": min(r["ranks"]) if r["ranks"] else None, "ranks": r["ranks"], "n_points": r["n_points"],
                "in_fov": r["in_fov"], "in_range": r["in_range"], "in_corridor": r["in_corridor"],
                "off_axis_deg": _num(r["off_axis_deg"], 1)}

    return {"window_s": _num(st.lookback_s), "K": int(rec.config.control.nmpc.max_obstacles),
            "points_frame_note": "NMPC input points (T) placed in W with the true drone pose: "
                                 "s_W = p_W,true + (s_T − p̂_T)",
            "on_obstacle_rule": f"nearest primitive and within {st.on_obstacle_m} m + "
                                f"{st.on_obstacle_sigmas:g}·σ_z(range) of its surface",
            "ticks": len(track), "ticks_seen": len(seen),
            "first_seen": at(seen[0] if seen else None), "last_seen": at(seen[-1] if seen else None),
            "seen_intervals": _intervals([r["t"] for r in seen], 1.5 * _tick(rec)),
            "missing_reasons_ticks": reasons,
            "fraction_in_fov": _num(np.mean([r["in_fov"] for r in track]) if track else 0.0),
            "fraction_in_range": _num(np.mean([r["in_range"] for r in track]) if track else 0.0),
            "fraction_in_corridor": _num(np.mean([r["in_corridor"] for r in track]) if track else 0.0),
            "per_tick": [_per_tick_json(r) for r in track]}


def _braking_distance(speed_mps: float, a_max: float) -> float:
    return speed_mps ** 2 / (2 * a_max) if a_max > 0 else math.inf


def _obstacle_track(rec: FlightRecorder, st: PostmortemSettings, prims: Any, j: int, cam: _Camera,
                    ticks: List[dict], p_e: np.ndarray) -> List[dict]:
    """Per control tick of the look-back window: the drone's distance, closing speed and TTC to obstacle j, which of
    the NMPC's points lay on it (their ranks among the K) and why it was visible or not."""
    config = rec.config
    path = np.array([k["p_W"] for k in ticks]) if ticks else p_e[None]
    near = np.flatnonzero(np.min(np.linalg.norm(prims.centre[:, None, :2] - path[None, ::10, :2], axis=2), axis=1)
                          < cam.z_max + 10.0)
    if j not in near:
        near = np.append(near, j)
    samples = _surface_samples(prims, j)
    corridor = getattr(getattr(config, "perception", None), "obstacles", None)
    k_pts = int(config.control.nmpc.max_obstacles)
    track = []
    for k in ticks:
        p, v, qwb = k["p_W"], k["v_W"], k["q_WB"]
        d = float(prims.distance(p, np.array([j]))[0])
        nrm = _closest_point(prims, j, p) - p
        nn = float(np.linalg.norm(nrm))
        closing = float(v @ nrm / nn) if nn > 1e-9 else 0.0
        row = {"t": k["t"], "distance_m": d, "closing_mps": closing,
               "ttc_s": d / closing if closing > 1e-6 else math.inf, "speed_mps": float(np.linalg.norm(v)),
               "mode": k["mode"], "n_points": 0, "ranks": [], "nearest_point_m": math.inf, "K": k_pts}
        n = k["nmpc"]
        if n is not None and len(n["obstacles_T"]):
            S_W = p + (n["obstacles_T"] - n["p_T"])  # the measured offsets, placed at the true drone position
            D = _signed_distance(prims, near, S_W)
            nearest = near[np.argmin(D, axis=1)]
            p_WC, _ = cam.pose(p, qwb)
            tol = st.on_obstacle_m + st.on_obstacle_sigmas * _stereo_sigma(np.linalg.norm(S_W - p_WC, axis=1), cam)
            dj = D[:, int(np.flatnonzero(near == j)[0])]
            row["n_points"] = len(S_W)
            row["ranks"] = [int(i) for i in np.flatnonzero((nearest == j) & (np.abs(dj) <= tol))]
            row["nearest_point_m"] = float(np.abs(dj).min())
            row["points_W"] = S_W
        row.update(_visibility(prims, j, near, samples, cam, p, qwb, corridor, v))
        track.append(row)
    return track


def _cbf_window(config: Any, st: PostmortemSettings, ticks: List[dict], track: List[dict],
                t_e: float) -> List[dict]:
    """The NMPC's CBF rows over the last ``cbf_window_s``: per tick the smallest row, its node and point, the
    slack it needs, and the same restricted to the points on the obstacle."""
    from nova.control import quadrotor_params_from_config

    n_cfg = config.control.nmpc
    params = quadrotor_params_from_config(config)
    cbf = []
    for k, r in zip(ticks, track):
        if k["t"] < t_e - st.cbf_window_s:
            continue
        n = k["nmpc"]
        entry = {"t": _num(k["t"]), "mode": k["mode"], "status": n["status"] if n else None,
                 "n_points": r["n_points"], "max_slack_reported": _num(n["max_slack"]) if n else None,
                 "max_slack_rows": None, "min_c": None, "min_c_node": None, "min_c_point": None,
                 "obstacle_ranks": r["ranks"], "obstacle_min_c": None, "obstacle_max_slack": None,
                 "obstacle_h0": None}
        c = _cbf_rows(k, params, n_cfg.cbf_lambda, n_cfg.cbf_radius_m, n_cfg.dt)
        if c is not None:
            kk, ii = np.unravel_index(int(np.argmin(c)), c.shape)
            entry.update(max_slack_rows=_num(max(0.0, -float(c.min())), 4), min_c=_num(c.min()),
                         min_c_node=int(kk), min_c_point=int(ii), c_min_per_point=[_num(x) for x in c.min(axis=0)])
            if r["ranks"]:
                co = c[:, r["ranks"]]
                entry.update(obstacle_min_c=_num(co.min()), obstacle_max_slack=_num(max(0.0, -float(co.min())), 4))
                s0 = n["obstacles_T"][r["ranks"]] - n["p_T"]
                entry["obstacle_h0"] = _num(float(np.min(np.sum(s0 ** 2, axis=1))) - n_cfg.cbf_radius_m ** 2)
        cbf.append(entry)
    return cbf


def _classify(track: List[dict], cbf: List[dict], t_e: float, st: PostmortemSettings,
              a_max: float) -> Tuple[str, Dict[str, bool], Optional[str], float, float]:
    """not seen / seen too late (first seen inside its braking distance) / dropped / constraint gave way (slack on
    its rows in the last 0.5 s) / held on its points; with the flags, why it was dropped, and the slacks."""
    seen = [r for r in track if r["ranks"]]
    slack_obstacle = max((e["obstacle_max_slack"] or 0.0) for e in cbf) if cbf else 0.0
    gave_way_window = [e for e in cbf if e["t"] is not None and e["t"] >= t_e - 0.5]
    slack_obstacle_late = max(((e["obstacle_max_slack"] or 0.0) for e in gave_way_window), default=0.0)
    dropped_reason = None
    flags = {"seen": bool(seen)}
    if not seen:
        return "not seen", flags, None, slack_obstacle, slack_obstacle_late
    first, last = seen[0], seen[-1]
    flags["too_late"] = first["distance_m"] < _braking_distance(first["speed_mps"], a_max)
    flags["dropped"] = last["t"] < t_e - st.dropped_after_s
    flags["slack"] = slack_obstacle_late > 0
    if flags["dropped"]:
        after = [r for r in track if r["t"] > last["t"]]
        dropped_reason = _why_missing(after[0]) if after else None
    if flags["too_late"]:
        cls = "seen too late"
    elif flags["dropped"]:
        cls = "dropped"
    elif flags["slack"]:
        cls = "constraint gave way"
    else:
        cls = "held on its points"
    return cls, flags, dropped_reason, slack_obstacle, slack_obstacle_late


def _obstacle_geometry(prims: Any, labels: List[str], j: int, p_e: np.ndarray, q_WB: np.ndarray,
                       p_a: np.ndarray, v_a: np.ndarray, track: List[dict]) -> Dict[str, Any]:
    """The obstacle hit (simulator truth): its primitive, the contact point, the contact's bearing in the body
    frame, and the approach angle where the episode began (p_a, v_a)."""
    q = _closest_point(prims, j, p_e)
    rel_B = rotation_matrix(q_WB).T @ (q - p_e)
    azimuth_B = math.degrees(math.atan2(rel_B[1], rel_B[0]))  # 0 ahead of the nose, +90 left (FLU)
    # At the worst point of a pass the obstacle is square to the velocity by definition: the approach angle is
    # taken where the episode began (None when the drone was still, e.g. a start inside the radius).
    rel_a = _closest_point(prims, j, p_a) - p_a
    s_a = float(np.linalg.norm(v_a))
    angle_v = math.degrees(math.acos(np.clip(rel_a @ v_a / max(np.linalg.norm(rel_a) * s_a, 1e-9), -1, 1))) \
        if s_a > 0.3 else None
    return {"index": j, "label": labels[j], "category": labels[j].split(" #")[0],
            "kind": "cylinder" if prims.kind[j] == 0 else "box",
            "centre_W": [_num(x) for x in prims.centre[j]],
            "half_m": [_num(x) for x in prims.half[j]], "yaw_rad": _num(prims.yaw[j]),
            "thin_m": _num(prims.thin_m[j]),
            "contact_W": [_num(x) for x in q], "contact_height_m": _num(q[2]),
            "contact_dir_B": [_num(x) for x in rel_B / max(np.linalg.norm(rel_B), 1e-9)],
            "contact_azimuth_B_deg": _num(azimuth_B, 1),
            "angle_from_velocity_at_entry_deg": _num(angle_v, 1),
            "off_camera_axis_deg": _num(track[-1]["off_axis_deg"], 1) if track else None,
            "truth_note": "simulator ground truth, used only by this post-mortem"}


def _per_tick_json(r: dict) -> Dict[str, Any]:
    return {"t": _num(r["t"]), "mode": r["mode"], "distance_m": _num(r["distance_m"]),
            "ttc_s": _num(r["ttc_s"]), "speed_mps": _num(r["speed_mps"]),
            "n_points": r["n_points"], "ranks": r["ranks"],
            "nearest_point_to_obstacle_m": _num(r["nearest_point_m"]),
            "in_fov": r["in_fov"], "in_range": r["in_range"], "occluded": r["occluded"],
            "too_thin": r["too_thin"], "in_corridor": r["in_corridor"],
            "off_axis_deg": _num(r["off_axis_deg"], 1),
            "missing_reason": None if r["ranks"] else _why_missing(r)}


def _tick(rec: FlightRecorder) -> float:
    if len(rec.control) > 1:
        return rec.control[1]["t"] - rec.control[0]["t"]
    return 0.02


def _intervals(ts: Sequence[float], gap: float) -> List[List[Any]]:
    out: List[List[float]] = []
    for t in ts:
        if out and t - out[-1][1] <= gap:
            out[-1][1] = t
        else:
            out.append([t, t])
    return [[_num(a), _num(b)] for a, b in out]


def _why_missing(r: dict) -> str:
    """Why the obstacle is not among the points at this tick, as far as the geometry tells."""
    if r["mode"] not in ("track", ""):
        return f"NMPC not running ({r['mode']})"
    if not r["in_fov"]:
        return "out of view"
    if not r["in_range"]:
        return "beyond the stereo range"
    if r["occluded"]:
        return "occluded"
    if r["too_thin"]:
        return "too thin for stereo at that range"
    if not r["in_corridor"]:
        return "outside the corridor"
    if r["n_points"] >= r.get("K", 10):
        return "not in the top-K"
    return "in the corridor, not selected"


def _reaction_s(config: Any, sim: Any, rec: FlightRecorder) -> float:
    """Latency before braking starts: perception latency + one camera frame + one control tick + pitching from
    level to the braking tilt and back through level at the inner loop's pitch-rate limit (a lower bound: the
    drone is usually pitched forward already)."""
    lat = float(getattr(sim, "perception_latency_s", 0.04))
    rates = getattr(sim, "rates", None)
    cam_hz = float(getattr(rates, "camera_hz", 30.0))
    ctl_hz = float(getattr(rates, "control_hz", 50.0))
    rate_max = float(getattr(getattr(sim, "inner_loop", None), "rate_max", [3.84, 3.84, 3.49])[1])
    tilt = math.radians(_braking(config, sim)["tilt_deg"])
    return lat + 1.0 / cam_hz + 1.0 / ctl_hz + tilt / rate_max


def _bearing(azimuth_deg: Optional[float]) -> str:
    if azimuth_deg is None:
        return "bearing unknown"
    a = abs(azimuth_deg)
    side = "left" if azimuth_deg > 0 else "right"
    return "ahead" if a < 15 else ("behind" if a > 165 else f"{a:.0f}° {side} of the nose")


def _approach(angle_deg: Optional[float]) -> str:
    return "" if angle_deg is None else f", {angle_deg:.0f}° from the velocity at entry"


def _summary(ev: dict) -> str:
    tr, dr = ev["track"], ev["drone"]
    ob = ev["obstacle"]
    head = (f"{ev['kind']} at {ev['t_s']:.2f} s: clearance {ev['clearance_m']:+.2f} m, {ob['label']} "
            f"(contact {ob['contact_height_m']:.1f} m up, {_bearing(ob['contact_azimuth_B_deg'])}"
            f"{_approach(ob['angle_from_velocity_at_entry_deg'])}), "
            f"{dr['speed_kmh']:.0f} km/h, braking {dr['braking_distance_m']:.1f} m — {ev['classification']}")
    f = tr["first_seen"]
    if f is not None:
        head += (f"; first seen {f['t_s']:.2f} s at {f['distance_m']:.1f} m (braking {f['braking_distance_m']:.1f} m,"
                 f" rank {f['rank']}/{tr['K']}), last seen {tr['last_seen']['t_s']:.2f} s")
        if ev["dropped_reason"]:
            head += f" (then {ev['dropped_reason']})"
        head += f", slack {ev['cbf']['obstacle_max_slack']:.3g}"
    else:
        reasons = sorted(tr["missing_reasons_ticks"].items(), key=lambda kv: -kv[1])
        if reasons:
            head += "; " + ", ".join(f"{k} {v}" for k, v in reasons[:3]) + f" of {tr['ticks']} ticks"
    for note in ev.get("notes", []):
        head += f"; {note}"
    return head


# ------------------------------------------------------------------------------------------------- writing


def write_postmortem(recorder: Optional[FlightRecorder], out_dir: Path, plots: bool = True,
                     settings: PostmortemSettings = PostmortemSettings()) -> List[str]:
    """DIR/postmortem.json, DIR/postmortem.md and (with plots) DIR/postmortem.png (the worst event) plus
    DIR/postmortem_<n>.png per event, when the run has events; stale post-mortem files of an earlier run in DIR
    are removed. Returns one line per event (empty: nothing written)."""
    out_dir = Path(out_dir)
    for old in list(out_dir.glob("postmortem*.json")) + list(out_dir.glob("postmortem*.md")) + \
            list(out_dir.glob("postmortem*.png")):
        old.unlink()
    if recorder is None:
        return []
    events = analyse(recorder, settings)
    if not events:
        return []
    out_dir.mkdir(parents=True, exist_ok=True)
    series = {e["id"]: e.pop("_series", None) for e in events}
    doc = {"events": events, "n_events": len(events),
           "n_collisions": sum(e["kind"] == "collision" for e in events)}
    (out_dir / "postmortem.json").write_text(json.dumps(doc, indent=1, default=_json_default) + "\n")
    pngs: Dict[int, str] = {}
    if plots:
        worst = min((e for e in events if e["clearance_m"] is not None), key=lambda e: e["clearance_m"],
                    default=None)
        for e in events:
            if series.get(e["id"]) is None:
                continue
            name = f"postmortem_{e['id']}.png"
            _plot_event(recorder, e, series[e["id"]], out_dir / name)
            pngs[e["id"]] = name
            if worst is not None and e["id"] == worst["id"]:
                shutil.copyfile(out_dir / name, out_dir / "postmortem.png")
    (out_dir / "postmortem.md").write_text(_markdown(events, pngs))
    return [f"post-mortem {e['id']}: {e['summary']}" for e in events]


def _json_default(x: Any) -> Any:
    if isinstance(x, np.ndarray):
        return [_num(v) for v in x.ravel()]
    if isinstance(x, (np.floating, np.integer, np.bool_)):
        return _num(x)
    raise TypeError(f"not JSON serialisable: {type(x)}")


def _markdown(events: List[dict], pngs: Dict[int, str]) -> str:
    lines = ["# Post-mortem", "",
             "Obstacle and contact from the simulator's ground truth (used only here, after the run). Obstacle points "
             "are those the NMPC received, placed in W with the true drone pose. See docs/simulation.md, "
             "\"Collision post-mortem\".", ""]
    lines += ["| # | t s | kind | clearance m | obstacle | classification | first seen m (braking m) | speed km/h "
              "| slack | rank/K |", "|---|---|---|---|---|---|---|---|---|---|"]
    for e in events:
        if e["kind"] == "ground strike":
            lines.append(f"| {e['id']} | {e['t_s']:.2f} | ground strike | – | ground | – | – | "
                         f"{3.6 * e['drone']['speed_mps']:.0f} | – | – |")
            continue
        f = e["track"]["first_seen"]
        fs = f"{f['distance_m']:.1f} ({f['braking_distance_m']:.1f})" if f else "–"
        rk = f"{f['rank']}/{e['track']['K']}" if f else "–"
        lines.append(f"| {e['id']} | {e['t_s']:.2f} | {e['kind']} | {e['clearance_m']:+.2f} | "
                     f"{e['obstacle']['label']} | {e['classification']} | {fs} | {e['drone']['speed_kmh']:.0f} | "
                     f"{e['cbf']['obstacle_max_slack']:.3g} | {rk} |")
    for e in events:
        lines += ["", f"## {e['id']}. {e['kind']} at {e['t_s']:.2f} s", "", e["summary"] + ".", ""]
        if e["kind"] == "ground strike":
            continue
        o, d, tr, cb = e["obstacle"], e["drone"], e["track"], e["cbf"]
        lines += [
            f"* **Drone**: p_W {d['p_W']}, v_W {d['v_W']} m/s ({d['speed_kmh']} km/h); braking distance "
            f"{d['braking_distance_m']} m at a_max {e['braking']['a_max_mps2']} m/s² ({e['braking']['limited_by']}), "
            f"stopping distance with {e['braking']['reaction_s']} s reaction {d['stopping_distance_m']} m.",
            f"* **Obstacle**: {o['label']} ({o['kind']}, centre {o['centre_W']}, half extents {o['half_m']}); "
            f"contact point {o['contact_W']} ({o['contact_height_m']} m up), {_bearing(o['contact_azimuth_B_deg'])}, "
            f"{o['off_camera_axis_deg']}° off the camera's axis; where the episode began it lay "
            f"{o['angle_from_velocity_at_entry_deg']}° from the velocity (None: the drone was still).",
            f"* **Track** over the last {tr['window_s']} s ({tr['ticks']} control ticks): on the obstacle in "
            f"{tr['ticks_seen']} ticks, intervals {tr['seen_intervals']}; in the camera's view "
            f"{100 * tr['fraction_in_fov']:.0f} %, within the stereo range {100 * tr['fraction_in_range']:.0f} %, "
            f"in the corridor {100 * tr['fraction_in_corridor']:.0f} % of the ticks. Missing, by reason (ticks): "
            f"{tr['missing_reasons_ticks']}.",
        ]
        for key in ("first_seen", "last_seen"):
            s = tr[key]
            if s:
                lines.append(f"  * {key.replace('_', ' ')}: {s['t_s']} s at {s['distance_m']} m, TTC {s['ttc_s']} s, "
                             f"{s['speed_mps']} m/s (braking {s['braking_distance_m']} m), rank {s['rank']} of "
                             f"{s['n_points']} points (K = {tr['K']}), {s['off_axis_deg']}° off axis")
        if e["dropped_reason"]:
            lines.append(f"  * dropped: {e['dropped_reason']} at the first tick it was missing")
        lines += [
            f"* **CBF** (λ {cb['lambda']}, radius {cb['radius_m']} m, ρ {cb['slack_weight']}) over the last "
            f"{cb['window_s']} s: largest slack reported {cb['max_slack_reported']}, on this obstacle's rows "
            f"{cb['obstacle_max_slack']} (last 0.5 s: {cb['obstacle_max_slack_last_0.5s']}).", "",
            "| t s | mode | points | max slack (reported / rows) | min c (node, point) | obstacle ranks | "
            "obstacle min c | h₀ of its nearest point m² |", "|---|---|---|---|---|---|---|---|"]
        for r in cb["ticks"][::5]:
            lines.append(f"| {r['t']} | {r['mode']} | {r['n_points']} | {r['max_slack_reported']} / "
                         f"{r['max_slack_rows']} | {r['min_c']} ({r['min_c_node']}, {r['min_c_point']}) | "
                         f"{r['obstacle_ranks']} | {r['obstacle_min_c']} | {r['obstacle_h0']} |")
        lines.append("")
        lines.append("(every 5th control tick; all in postmortem.json)")
        if e["id"] in pngs:
            lines += ["", f"![event {e['id']}]({pngs[e['id']]})"]
    return "\n".join(lines) + "\n"


def _plot_event(rec: FlightRecorder, ev: dict, series: List[dict], path: Path) -> None:
    """Four panels: the map, distance against braking distance and visibility, the obstacle's rank among the K
    points, the CBF slack and speed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = np.array([r["t"] for r in series])
    fig, axes = plt.subplots(2, 2, figsize=(13, 9))
    _plot_map(axes[0, 0], rec, ev, series)
    _plot_distance(axes[0, 1], ev, series, t)
    _plot_ranks(axes[1, 0], ev, series, t)
    _plot_slack(axes[1, 1], ev, series, t)
    fig.suptitle("\n".join(textwrap.wrap(ev["summary"], 190)[:3]), fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _plot_map(ax: Any, rec: FlightRecorder, ev: dict, series: List[dict]) -> None:
    """Top view: the obstacles near the path (the one hit in red), the drone's true path, the NMPC's points."""
    from matplotlib.patches import Circle, Polygon

    prims, _ = _all_primitives(rec.world)
    j = ev["obstacle"]["index"]
    p = np.array([k["p_W"] for k in rec.control if ev["t_s"] - ev["track"]["window_s"] <= k["t"] <= ev["t_s"]])
    lo, hi = p[:, :2].min(0) - 4, p[:, :2].max(0) + 4
    corners = prims.corners()
    for i in np.flatnonzero(np.all((prims.centre[:, :2] > lo - 2) & (prims.centre[:, :2] < hi + 2), axis=1)):
        style = dict(facecolor="none", edgecolor="tab:red", lw=2.0, zorder=5) if i == j else \
            dict(color="0.55", alpha=0.6, zorder=1)
        if prims.kind[i] == 0:
            ax.add_patch(Circle(prims.centre[i, :2], prims.half[i, 0], **style))
        else:
            ax.add_patch(Polygon(corners[i, [0, 1, 3, 2], :2], closed=True, **style))
    ax.plot(p[:, 0], p[:, 1], "-", color="tab:blue", label="drone (true)")
    pts_off, pts_on = [np.zeros((0, 3))], [np.zeros((0, 3))]
    for r in series:
        pts = r.get("points_W")
        if pts is None:
            continue
        on = np.zeros(len(pts), bool)
        on[r["ranks"]] = True
        pts_off.append(pts[~on])
        pts_on.append(pts[on])
    off_xy, on_xy = np.concatenate(pts_off), np.concatenate(pts_on)
    ax.plot(off_xy[:, 0], off_xy[:, 1], ".", color="0.3", ms=2, alpha=0.4, label="NMPC points (in W, true pose)")
    ax.plot(on_xy[:, 0], on_xy[:, 1], "x", color="tab:red", ms=5, label="on the obstacle")
    ax.plot(*ev["drone"]["p_W"][:2], "*", color="k", ms=14, label=f"{ev['kind']} {ev['t_s']:.2f} s")
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"{ev['obstacle']['label']}: {ev['classification']}")
    ax.legend(loc="upper left", fontsize=7)


def _plot_distance(ax: Any, ev: dict, series: List[dict], t: np.ndarray) -> None:
    """Distance to the obstacle against the braking distance, the CBF radius, and strips of visibility."""
    dist = np.array([r["distance_m"] for r in series])
    speed = np.array([r["speed_mps"] for r in series])
    brake = speed ** 2 / (2 * ev["braking"]["a_max_mps2"])
    ax.plot(t, dist, label="distance to the obstacle (centre–surface)")
    ax.plot(t, brake, "--", label="braking distance v²/(2 a_max)")
    ax.axhline(ev["cbf_radius_m"], color="k", ls=":", label="CBF radius")
    ax.axhline(ev["drone_radius_m"], color="tab:red", ls=":", label="drone body")
    ymax = max(float(np.nanmax(dist)), 1.0)
    for key, y, col in (("in_fov", -0.04, "tab:green"), ("in_range", -0.09, "tab:olive"),
                        ("in_corridor", -0.14, "tab:purple")):
        m = np.array([r[key] for r in series])
        ax.plot(t[m], np.full(m.sum(), y * ymax), "|", color=col, label=key.replace("_", " ") + " (strip)")
    seen = np.array([bool(r["ranks"]) for r in series])
    ax.plot(t[seen], dist[seen], "o", color="tab:red", ms=3, label="among the NMPC points")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("m")
    ax.set_ylim(-0.17 * ymax, ymax * 1.02)
    ax.legend(loc="upper right", fontsize=7)
    ax.set_title("distance, braking distance, visibility")


def _plot_ranks(ax: Any, ev: dict, series: List[dict], t: np.ndarray) -> None:
    """The ranks of the obstacle's points among the K the NMPC was given, and how many it was given."""
    rt = [r["t"] for r in series for _ in r["ranks"]]
    rk = [x for r in series for x in r["ranks"]]
    ax.plot(rt, rk, "o", color="tab:red", ms=3, label="rank of a point on the obstacle")
    ax.plot(t, [r["n_points"] for r in series], "-", color="0.4", label="points given to the NMPC")
    ax.axhline(ev["track"]["K"], color="k", ls=":", label="K")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("rank / count")
    ax.set_ylim(-0.5, ev["track"]["K"] + 0.5)
    ax.legend(loc="upper left", fontsize=7)
    ax.set_title("the obstacle among the K points")


def _plot_slack(ax: Any, ev: dict, series: List[dict], t: np.ndarray) -> None:
    """The NMPC's largest slack and the obstacle rows' slack over the CBF window, with the speed."""
    speed = np.array([r["speed_mps"] for r in series])
    cb = ev["cbf"]["ticks"]
    tc = [r["t"] for r in cb]
    ax.plot(tc, [r["max_slack_reported"] or 0.0 for r in cb], "-", label="max slack (NMPC)")
    ax.plot(tc, [r["obstacle_max_slack"] or 0.0 for r in cb], "o", ms=3, label="slack of the obstacle's rows")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("slack max(0, −c)")
    ax2 = ax.twinx()
    ax2.plot(t, speed * 3.6, color="tab:gray", alpha=0.6)
    ax2.set_ylabel("speed km/h", color="tab:gray")
    ax.legend(loc="upper left", fontsize=7)
    ax.set_title("CBF slack (last 2 s) and speed")
