"""Obstacle points for the NMPC's barrier: the TTC selector's points of a frame, filtered, moved over the
perception latency, remembered for a while, and moved again to each control tick.

Static points move in T at w = v_T − v_W (the target frame moves with the target; v_W is the drone's velocity
over the ground). ``pipeline.use_world_velocity = False`` keeps the earlier behaviour for ablations: TTC on v_T,
points held static in T, no memory.
"""

from __future__ import annotations

import logging
from dataclasses import replace
from typing import List, Optional, Tuple

import numpy as np

from nova.config import GeometryMemoryConfig, PipelineConfig
from nova.pipeline.camera import CameraGeometry
from nova.pipeline.messages import Box, ObstacleScope, PlannedPath, grown_box
from nova.rotations import rotation_matrix

__all__ = ["GeometryMemory", "ObstacleMemory", "Obstacles", "distance_to_path"]

_log = logging.getLogger(__name__)


def distance_to_path(points: np.ndarray, path: np.ndarray) -> np.ndarray:
    """(n,) distance of each point (n, 3) to the polyline through path (m, 3); to the point itself when m = 1."""
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    path = np.asarray(path, dtype=float).reshape(-1, 3)
    if len(path) == 0:
        raise ValueError("distance_to_path needs a path of at least one point")
    if len(path) == 1 or len(points) == 0:
        return np.linalg.norm(points - path[0], axis=1)
    a, ab = path[:-1], np.diff(path, axis=0)                                      # (m-1, 3)
    L2 = np.einsum("ij,ij->i", ab, ab)
    rel = points[:, None, :] - a[None, :, :]                                      # (n, m-1, 3)
    s = np.clip(np.einsum("nij,ij->ni", rel, ab) / np.where(L2 > 0, L2, 1.0), 0.0, 1.0)
    d = rel - s[:, :, None] * ab[None, :, :]
    return np.sqrt(np.einsum("nij,nij->ni", d, d).min(axis=1))


class GeometryMemory:
    """The seen geometry near the drone, in T, kept after it left the view (``pipeline.geometry_memory``).

    Points move at w in T (static in the world), the newest per voxel; each carries its age and a position std
    σ(v_W)·age (the error of v_W integrated over its age: relative to the drone's own estimate, only v_W's error
    moves a static point, since w − v_T = −v_W). :meth:`select` hands over the points nearest to the planned path."""

    def __init__(self, settings: GeometryMemoryConfig, camera: CameraGeometry, cbf_radius_m: float) -> None:
        self.settings = settings
        self.camera = camera
        self.select_radius_m = float(cbf_radius_m) + settings.select_margin_m
        self.reset()

    def reset(self) -> None:
        self.points_T = np.zeros((0, 3))
        """(n, 3) the remembered points as of :attr:`t` (m, T)."""
        self.age_s = np.zeros(0)
        self.std_m = np.zeros(0)
        self.hits = np.zeros(0, dtype=np.int64)
        """How many frames saw each point's voxel."""
        self.offset_T = np.zeros(3)
        """Where the static world has moved in T since the reset (m): the voxel grid moves with it."""
        self.t: Optional[float] = None
        self.dropped = {"std": 0, "age": 0, "range": 0, "seen_through": 0, "stored": 0}
        """Points dropped so far, by reason."""

    def __len__(self) -> int:
        return len(self.points_T)

    def advance(self, t_now: float, w_T: np.ndarray, v_W_std_mps: float) -> None:
        """Move the points to t_now (s) at w_T (m/s, T), and age them; v_W_std_mps: the std of v_W (m/s)."""
        if not (np.all(np.isfinite(w_T)) and np.isfinite(v_W_std_mps)):
            # Nothing can be placed with a velocity that is not a number: forget rather than carry NaN on.
            self.reset()
            self.t = t_now
            return
        if self.t is not None and t_now > self.t and len(self.points_T):
            dt = t_now - self.t
            self.points_T = self.points_T + np.asarray(w_T, dtype=float) * dt
            self.offset_T = self.offset_T + np.asarray(w_T, dtype=float) * dt
            self.age_s = self.age_s + dt
            self.std_m = self.std_m + float(v_W_std_mps) * dt
        if self.t is None or t_now > self.t:
            self.t = t_now

    def carve(self, depth_m: np.ndarray, q_TB: np.ndarray, p_T: np.ndarray, shift_T: np.ndarray) -> None:
        """Drop the points the camera sees through in this frame: depth_m (H, W) the frame's depth (0: none),
        q_TB and p_T the attitude and the drone's position the frame's points were placed with, shift_T what
        :meth:`Obstacles.frame_points` moved them by afterwards (−v_W·latency)."""
        if not len(self.points_T):
            return
        cam = self.camera
        R_TB = rotation_matrix(np.asarray(q_TB, dtype=float))
        R_TC = R_TB @ cam.R_BC
        c_T = np.asarray(p_T, dtype=float) + R_TB @ cam.t_BC
        p_C = (self.points_T - shift_T - c_T) @ R_TC          # (n, 3): R_TC^T (s − c)
        z = p_C[:, 2]
        W, H = cam.image_size
        front = z > 0.3
        u = np.full(len(z), -1, dtype=int)
        v = np.full(len(z), -1, dtype=int)
        u[front] = np.floor(cam.fx * p_C[front, 0] / z[front] + cam.cx).astype(int)
        v[front] = np.floor(cam.fy * p_C[front, 1] / z[front] + cam.cy).astype(int)
        r = 2
        inside = front & (u >= r) & (u < W - r) & (v >= r) & (v < H - r)
        idx = np.flatnonzero(inside)
        if not len(idx):
            return
        off = np.arange(-r, r + 1)
        win = depth_m[v[idx, None, None] + off[None, :, None], u[idx, None, None] + off[None, None, :]]
        win = np.where(np.isfinite(win) & (win > 0), win, np.inf).reshape(len(idx), -1)
        nearest = win.min(axis=1)
        seen_through = np.isfinite(nearest) & (nearest > z[idx] + self.settings.carve_margin_m + 2 * self.std_m[idx])
        if seen_through.any():
            keep = np.ones(len(z), dtype=bool)
            keep[idx[seen_through]] = False
            self.dropped["seen_through"] += int(seen_through.sum())
            self._keep(keep)

    def insert(self, pts_T: np.ndarray, p_T: np.ndarray) -> None:
        """A frame's points (n, 3) as of :attr:`t`, newest per voxel; then the bounds (std, age, range, count)."""
        s = self.settings
        pts = np.asarray(pts_T, dtype=float).reshape(-1, 3)
        pts = pts[np.all(np.isfinite(pts), axis=1)]
        if len(pts):
            pts = pts[np.linalg.norm(pts - p_T, axis=1) <= s.max_range_m]
        if len(pts):
            allp = np.concatenate([pts, self.points_T])
            age = np.concatenate([np.zeros(len(pts)), self.age_s])
            std = np.concatenate([np.zeros(len(pts)), self.std_m])
            hits = np.concatenate([np.ones(len(pts), dtype=np.int64), self.hits])
            # The voxel grid moves with the static world (a static point keeps its voxel); the newest point of a
            # voxel is the first one np.unique meets, and the voxel's count of frames carries over to it.
            cell = np.floor((allp - self.offset_T) / s.voxel_m).astype(np.int64) + (1 << 20)
            keys = (cell[:, 0] << 42) | (cell[:, 1] << 21) | cell[:, 2]  # 21 bits per axis: ±262 km at 0.25 m
            _, first, inverse = np.unique(keys, return_index=True, return_inverse=True)
            inverse = inverse.reshape(-1)
            # A voxel this frame filled counts 1 more than it had; one it did not fill keeps its count.
            seen_now = np.zeros(len(first), dtype=bool)
            seen_now[inverse[: len(pts)]] = True
            old = np.zeros(len(first), dtype=np.int64)
            if len(self.hits):
                np.maximum.at(old, inverse[len(pts):], self.hits)
            order = np.argsort(first, kind="stable")
            first = first[order]
            self.points_T, self.age_s, self.std_m = allp[first], age[first], std[first]
            self.hits = (old + seen_now)[order]
        keep = np.ones(len(self.points_T), dtype=bool)
        for reason, bad in (("std", self.std_m > s.max_position_std_m), ("age", self.age_s > s.max_age_s),
                            ("range", np.linalg.norm(self.points_T - p_T, axis=1) > s.max_range_m)):
            self.dropped[reason] += int((bad & keep).sum())
            keep &= ~bad
        if keep.sum() > s.max_stored:
            order = np.argsort(self.age_s, kind="stable")
            over = order[keep[order]][s.max_stored:]
            keep[over] = False
            self.dropped["stored"] += len(over)
        self._keep(keep)

    def select(self, path_T: np.ndarray, k: int, taken_T: np.ndarray,
               min_z_T: Optional[float] = None, exclude_radius_m: float = 0.0) -> np.ndarray:
        """Up to k points (k, 3) nearest to the polyline path_T (m, T; its first point the drone), within the
        CBF radius + select_margin_m of it, each at least spacing_m from the others and from taken_T (the frame's
        TTC points); the ground (at or below min_z_T) and the target (within exclude_radius_m of T's origin) left
        out."""
        if k <= 0 or not len(self.points_T):
            return np.zeros((0, 3))
        pts = self.points_T
        ok = self.hits >= self.settings.min_hits
        if min_z_T is not None:
            ok &= pts[:, 2] > min_z_T
        if exclude_radius_m > 0:
            ok &= np.linalg.norm(pts, axis=1) >= exclude_radius_m
        cand = pts[ok]
        if not len(cand):
            return np.zeros((0, 3))
        d = distance_to_path(cand, path_T)
        near = d <= self.select_radius_m
        cand, d = cand[near], d[near]
        std = self.std_m[ok][near]
        free = np.ones(len(cand), dtype=bool)
        sp2 = self.settings.spacing_m ** 2
        for q in np.asarray(taken_T, dtype=float).reshape(-1, 3):
            free &= np.sum((cand - q) ** 2, axis=1) >= sp2
        p0 = np.asarray(path_T, dtype=float).reshape(-1, 3)[0]
        chosen: List[np.ndarray] = []
        while len(chosen) < k and free.any():
            i = int(np.flatnonzero(free)[np.argmin(d[free])])
            p = cand[i]
            free &= np.sum((cand - p) ** 2, axis=1) >= sp2
            # The barrier's sphere around a point known to σ is moved σ toward the drone: along the line of sight
            # it then holds the CBF radius from where the point may be (σ = 0 for this frame's own points).
            r = p0 - p
            n = float(np.linalg.norm(r))
            chosen.append(p + r * (min(float(std[i]), 0.5 * n) / n) if n > 0 else p)
        return np.array(chosen).reshape(-1, 3)

    def _keep(self, keep: np.ndarray) -> None:
        self.points_T, self.age_s, self.std_m = self.points_T[keep], self.age_s[keep], self.std_m[keep]
        self.hits = self.hits[keep]


class ObstacleMemory:
    """This frame's points plus those of the last ``obstacle_memory_s``, each moved by w since it was seen (static
    in the world), the nearest ``max_points`` to the drone first: a post that left the corridor once the drone
    started to sidestep it still constrains the NMPC until it is behind."""

    def __init__(self, memory_s: float, max_speed_mps: float, max_points: int) -> None:
        self.memory_s = memory_s
        self.max_speed_mps = max_speed_mps
        self.max_points = max_points
        self._memory: List[Tuple[float, np.ndarray]] = []

    def remember(self, pts: np.ndarray, t_now: float, p_T: np.ndarray, w_T: np.ndarray,
                 v_W: np.ndarray) -> np.ndarray:
        """pts (K, 3) seen (and moved) to t_now (s); p_T the drone (m, T); w_T the static world's velocity in T and
        v_W the drone's over the ground (m/s). Above max_speed_mps the memory is forgotten (v_W, hence w, is least
        trustworthy at speed)."""
        if float(np.linalg.norm(v_W)) > self.max_speed_mps:
            self._memory = []
            return pts
        self._memory = [(t_seen, old) for t_seen, old in self._memory
                        if t_now - t_seen <= self.memory_s and len(old)]
        if len(pts):
            self._memory.append((t_now, pts.copy()))
        if not self._memory:
            return pts
        allp = np.concatenate([old + w_T * (t_now - t_seen) for t_seen, old in self._memory])
        d = np.linalg.norm(allp - np.asarray(p_T, dtype=float), axis=1)
        return allp[np.argsort(d, kind="stable")[: self.max_points]]


class Obstacles:
    """The points the NMPC avoids, from one frame to the next control ticks (``pipeline`` settings:
    ground_margin_m, target_exclusion_m, use_world_velocity, obstacle_memory_s, obstacle_memory_max_speed_mps)."""

    def __init__(self, settings: PipelineConfig, camera: CameraGeometry, min_speed_mps: float,
                 max_points: int, plan_radius_m: Optional[float] = None,
                 plan_max_age_s: float = 0.5, ttc_points: Optional[int] = None,
                 cbf_radius_m: float = 1.0) -> None:
        self.settings = settings
        self.camera = camera
        self.min_speed_mps = min_speed_mps
        self.plan_radius_m = plan_radius_m
        """The plan corridor's tube radius (m); None: the seed's image corridor, no scope."""
        self.plan_max_age_s = plan_max_age_s
        self.excludes_pixels = plan_radius_m is not None or settings.image_corridor_exclusions
        """The selector gets a scope (the plan corridor's, or the exclusions alone) and the depth where the completion
        interpolates, not the extrapolated one."""
        self.ground_growth_per_depth2 = settings.ground_margin_sigmas * camera.disparity_std_px \
            / (camera.fx * camera.baseline_m)
        """The pixel exclusions' ground threshold grows by this × D² |r_z| (m⁻¹): ground_margin_sigmas std of the
        stereo depth's error (σ_D = D² σ_disp / (f_x B)) along the pixel's ray."""
        self.max_points = int(max_points)
        """What the NMPC takes (control.nmpc.max_obstacles): the TTC points first, then the remembered geometry."""
        self._plan: Optional[PlannedPath] = None
        g = settings.geometry_memory
        self.geometry: Optional[GeometryMemory] = GeometryMemory(g, camera, cbf_radius_m) \
            if g.enabled and g.points > 0 and settings.use_world_velocity else None
        """The seen geometry along the plan (``pipeline.geometry_memory``); None when off."""
        # The TTC points' share of what the NMPC takes: all of it without a geometry memory (10 when it takes none),
        # the TTC selector's k beside one.
        ttc = max_points
        if self.geometry is not None and ttc_points is not None:
            ttc = min(ttc_points, max_points) if max_points > 0 else ttc_points
        self.memory = ObstacleMemory(settings.obstacle_memory_s, settings.obstacle_memory_max_speed_mps,
                                     ttc or 10)
        if self.geometry is not None and 0 < self.max_points < (ttc or 0) + g.points:
            _log.warning("control.nmpc.max_obstacles = %d holds the %d TTC points (perception.obstacles.k) but not "
                         "all %d of pipeline.geometry_memory.points: the remembered geometry gets the slots the TTC "
                         "points leave", self.max_points, ttc, g.points)
        self.geometry_T = np.zeros((0, 3))
        """The remembered points handed over with the last frame (m, T, as of :attr:`t`)."""
        self.points_T = np.zeros((0, 3))
        """The points for the control ticks (m, T), as of :attr:`t`."""
        self.t: Optional[float] = None

    def ttc_velocity_C(self, v_T: np.ndarray, v_W: np.ndarray, q_TB: np.ndarray) -> np.ndarray:
        """The velocity the TTC selector ranks by, in C: the closing speed on static obstacles is the drone's world
        velocity v_W, not the target-relative v_T (≈ 0 while following). Below min_speed the selector ranks by
        depth; an exact zero then, so the nearest points in the corridor always constrain the NMPC."""
        v_C = self.camera.velocity_C(v_W if self.settings.use_world_velocity else v_T, q_TB)
        if float(np.linalg.norm(v_C)) < self.min_speed_mps:
            v_C = np.zeros(3)
        return v_C

    def plan(self, path: Optional[PlannedPath]) -> None:
        """The NMPC's latest plan (None: it has none, e.g. in the hold; the corridor falls back to the optical
        axis)."""
        self._plan = path

    def scope(self, t_now: float, w_T: np.ndarray, v_W: np.ndarray, latency_s: float,
              ground_z_T: Optional[float], target_box: Optional[Box] = None) -> Optional[ObstacleScope]:
        """What the selector may know beside a frame in the plan corridor mode (in the seed's image corridors: None,
        or the exclusions alone with ``pipeline.image_corridor_exclusions``): the last
        plan's nodes moved into the static world at t_now (s), p_k − w·(t_plan + k·dt − t_now), so that a static
        point s meets node k where |s − that| is small; the target and the ground to leave out.

        The selector places the frame's points around the estimate at t_now, latency_s after the capture: a static
        point lands v_W·latency_s beyond where it is at t_now (:meth:`frame_points` moves it back afterwards), so
        the path is moved by as much here. The target's box (cx, cy, w, h) px, grown by odometry_exclude_margin
        of its size per side, is the target's too."""
        s = self.settings
        if self.plan_radius_m is None:
            return self.exclusion_scope(ground_z_T, target_box) if self.excludes_pixels else None
        path = None
        plan = self._plan
        if plan is not None and t_now - plan.t <= self.plan_max_age_s:
            tau = plan.t + plan.dt_s * np.arange(len(plan.p_T)) - t_now
            path = plan.p_T - np.outer(tau, w_T) + v_W * latency_s if s.use_world_velocity else plan.p_T
        return replace(self.exclusion_scope(ground_z_T, target_box), path_T=path, path_radius_m=self.plan_radius_m)

    def frame_points(self, pts: np.ndarray, ground_z_T: Optional[float], v_W: np.ndarray,
                     latency_s: float) -> np.ndarray:
        """A frame's selected points (K, 3) in T without the ground and the target itself, moved over the
        latency_s (s) since the frame's capture."""
        s = self.settings
        if ground_z_T is not None and s.ground_margin_m is not None and len(pts):
            pts = pts[pts[:, 2] > ground_z_T + s.ground_margin_m]
        if s.target_exclusion_m > 0 and len(pts):
            pts = pts[np.linalg.norm(pts, axis=1) >= s.target_exclusion_m]
        # The points were seen at the capture time but placed around the current p_T (the UKF is ahead by the
        # latency): a static point has moved by w·latency = (v_T − v_W)·latency in T since, not by v_T·latency.
        if len(pts) and s.use_world_velocity:
            pts = pts - v_W * latency_s
        return pts

    def exclusion_scope(self, ground_z_T: Optional[float], target_box: Optional[Box]) -> ObstacleScope:
        """What the geometry memory leaves out pixel by pixel: the target (its sphere and its grown box) and the
        ground; no corridor (:meth:`nova.pipeline.native.NativeKernels.geometry_points`)."""
        s = self.settings
        box = None
        if target_box is not None:
            cx, cy, w, h = grown_box(target_box, s.odometry_exclude_margin)
            box = (cx - 0.5 * w, cy - 0.5 * h, cx + 0.5 * w, cy + 0.5 * h)
        return ObstacleScope(path_T=None, path_radius_m=0.0, exclude_radius_m=s.target_exclusion_m,
                             min_z_T=self._min_z(ground_z_T), exclude_box=box,
                             min_z_per_depth2=self.ground_growth_per_depth2)

    def _min_z(self, ground_z_T: Optional[float]) -> Optional[float]:
        """The height at or below which a point is ground (m, T); None without a ground estimate."""
        s = self.settings
        if ground_z_T is None or s.ground_margin_m is None:
            return None
        return float(ground_z_T) + s.ground_margin_m

    def remember_geometry(self, cells_T: np.ndarray, depth_m: np.ndarray, t_now: float, p_T: np.ndarray,
                          q_TB: np.ndarray, w_T: np.ndarray, v_W: np.ndarray, v_W_std_mps: float,
                          latency_s: float, ground_z_T: Optional[float]) -> None:
        """A frame's cell points (n, 3), placed around p_T with q_TB like the TTC points, into the geometry memory
        at t_now (s): the memory is moved to t_now, what the frame sees through is dropped, the frame's points
        (filtered and moved over the latency as :meth:`frame_points`) go in."""
        g = self.geometry
        if g is None:
            return
        g.advance(t_now, w_T, v_W_std_mps)
        shift = -np.asarray(v_W, dtype=float) * latency_s
        g.carve(depth_m, q_TB, p_T, shift)
        g.insert(self.frame_points(cells_T, ground_z_T, v_W, latency_s), p_T)

    def path_T(self, t_now: float, p_T: np.ndarray, w_T: np.ndarray) -> np.ndarray:
        """The drone and the last plan's nodes moved into the static world at t_now (m, T); the drone alone without
        a fresh plan."""
        path = np.asarray(p_T, dtype=float).reshape(1, 3)
        plan = self._plan
        if plan is not None and t_now - plan.t <= self.plan_max_age_s and self.settings.use_world_velocity:
            tau = plan.t + plan.dt_s * np.arange(len(plan.p_T)) - t_now
            path = np.vstack([path, np.asarray(plan.p_T, dtype=float) - np.outer(tau, w_T)])
        return path

    def update(self, pts: np.ndarray, t_now: float, p_T: np.ndarray, w_T: np.ndarray, v_W: np.ndarray,
               ground_z_T: Optional[float] = None) -> None:
        """A frame's points as of t_now (s), with the remembered ones: the TTC points (this frame's and the
        obstacle memory's) first, then the remembered geometry nearest to the plan, max_points in all."""
        if self.settings.obstacle_memory_s > 0 and self.settings.use_world_velocity:
            pts = self.memory.remember(pts, t_now, p_T, w_T, v_W)
        pts = pts[: self.max_points]
        self.geometry_T = np.zeros((0, 3))
        if self.geometry is not None and self.max_points > len(pts):
            self.geometry_T = self.geometry.select(
                self.path_T(t_now, p_T, w_T), min(self.geometry.settings.points, self.max_points - len(pts)), pts,
                min_z_T=self._min_z(ground_z_T), exclude_radius_m=self.settings.target_exclusion_m)
            if len(self.geometry_T):
                pts = np.vstack([pts, self.geometry_T])
        self.points_T = pts
        self.t = t_now

    def at(self, t: float, w_T: np.ndarray) -> np.ndarray:
        """The points moved to the control tick at t (s): static points move at w_T in T."""
        pts = self.points_T
        if len(pts) and self.t is not None and self.settings.use_world_velocity:
            pts = pts + w_T * (t - self.t)
        return pts
