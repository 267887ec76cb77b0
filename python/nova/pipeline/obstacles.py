"""Obstacle points for the NMPC's barrier: the TTC selector's points of a frame, filtered, moved over the
perception latency, remembered for a while, and moved again to each control tick.

Static points move in T at w = v_T − v_W (the target frame moves with the target; v_W is the drone's velocity
over the ground). ``pipeline.use_world_velocity = False`` keeps the earlier behaviour for ablations: TTC on v_T,
points held static in T, no memory.
"""

from __future__ import annotations

from typing import List, Optional, Tuple

import numpy as np

from nova.config import PipelineConfig
from nova.pipeline.camera import CameraGeometry
from nova.pipeline.messages import Box, ObstacleScope, PlannedPath, grown_box

__all__ = ["ObstacleMemory", "Obstacles"]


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
                 plan_max_age_s: float = 0.5) -> None:
        self.settings = settings
        self.camera = camera
        self.min_speed_mps = min_speed_mps
        self.plan_radius_m = plan_radius_m
        """The plan corridor's tube radius (m); None: the seed's image corridor, no scope."""
        self.plan_max_age_s = plan_max_age_s
        self._plan: Optional[PlannedPath] = None
        self.memory = ObstacleMemory(settings.obstacle_memory_s, settings.obstacle_memory_max_speed_mps,
                                     max_points or 10)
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
        """What the selector may know beside a frame in the plan corridor mode (None in the seed's modes): the last
        plan's nodes moved into the static world at t_now (s), p_k − w·(t_plan + k·dt − t_now), so that a static
        point s meets node k where |s − that| is small; the target and the ground to leave out.

        The selector places the frame's points around the estimate at t_now, latency_s after the capture: a static
        point lands v_W·latency_s beyond where it is at t_now (:meth:`frame_points` moves it back afterwards), so
        the path is moved by as much here. The target's box (cx, cy, w, h) px, grown by odometry_exclude_margin
        of its size per side, is the target's too."""
        if self.plan_radius_m is None:
            return None
        s = self.settings
        path = None
        plan = self._plan
        if plan is not None and t_now - plan.t <= self.plan_max_age_s:
            tau = plan.t + plan.dt_s * np.arange(len(plan.p_T)) - t_now
            path = plan.p_T - np.outer(tau, w_T) + v_W * latency_s if s.use_world_velocity else plan.p_T
        min_z = None
        if ground_z_T is not None and s.ground_margin_m is not None:
            min_z = float(ground_z_T) + s.ground_margin_m
        box = None
        if target_box is not None:
            cx, cy, w, h = grown_box(target_box, s.odometry_exclude_margin)
            box = (cx - 0.5 * w, cy - 0.5 * h, cx + 0.5 * w, cy + 0.5 * h)
        return ObstacleScope(path_T=path, path_radius_m=self.plan_radius_m,
                             exclude_radius_m=s.target_exclusion_m, min_z_T=min_z, exclude_box=box)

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

    def update(self, pts: np.ndarray, t_now: float, p_T: np.ndarray, w_T: np.ndarray, v_W: np.ndarray) -> None:
        """A frame's points as of t_now (s), with the remembered ones."""
        if self.settings.obstacle_memory_s > 0 and self.settings.use_world_velocity:
            pts = self.memory.remember(pts, t_now, p_T, w_T, v_W)
        self.points_T = pts
        self.t = t_now

    def at(self, t: float, w_T: np.ndarray) -> np.ndarray:
        """The points moved to the control tick at t (s): static points move at w_T in T."""
        pts = self.points_T
        if len(pts) and self.t is not None and self.settings.use_world_velocity:
            pts = pts + w_T * (t - self.t)
        return pts
