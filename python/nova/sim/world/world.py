"""The simulated world: a mission's true geometry, the moving target, and the camera it is seen through."""

from __future__ import annotations

import time
from typing import Dict, List, Optional, Tuple

import numpy as np

from nova._core import sim as _native
from nova.config import CameraConfig, ExtrinsicsConfig
from nova.rotations import rotation_matrix
from nova.sensors import CameraFrame, SimTruth
from nova.sim.world.missions import MISSIONS, Mission, mannequin_primitives, target_primitives
from nova.sim.world.path import TargetState
from nova.sim.world.primitives import (ClearanceIndex, PrimitiveBuilder, Primitives, cast_rays, first_hits, pair_rays,
                                       screen_rects)
from nova.sim.world.stereo import StereoModel

__all__ = ["World"]

VIEW_RADIUS_M = 45.0  # primitives farther than this from the camera are not drawn (stereo is blind past 20 m)


def _vec(name: str, v, n: int) -> np.ndarray:
    try:
        a = np.asarray(v, dtype=np.float64)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be an array of {n} floats, got {type(v).__name__}") from None
    if a.shape != (n,):
        raise ValueError(f"{name} must have shape ({n},), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite, got {a.tolist()}")
    return a


def _decoy_primitives(decoys_xy) -> List[Primitives]:
    """Decoys: static mannequins at (x, y), labels 2, 3, …"""
    decoys = []
    for k, (x, y) in enumerate(decoys_xy):
        b = PrimitiveBuilder()
        mannequin_primitives(b, x, y, 0.0, f"decoy{k + 2}")
        decoys.append(b.build())
    return decoys


class World:
    """One mission. Use :func:`nova.sim.world.make_world`.

    Fast mode (render=False) ray-casts the true primitives on a grid of every `fast_stride`-th pixel (upsampled by
    repetition) and at full resolution inside the target's and decoys' screen boxes; the stereo model's holes
    follow the grid, its noise is drawn per pixel (`fast_pixel_noise`). Render mode draws them with MuJoCo (a
    pool of bodies re-placed around the camera every frame).
    """

    def __init__(self, mission: Mission, seed: int, render: bool, camera: CameraConfig,
                 extrinsics: ExtrinsicsConfig, fast_stride: int = 8, pool_cylinders: int = 160,
                 pool_boxes: int = 160, render_scale: float = 1.0, render_rgb: bool = True,
                 fast_window_px: int = 128, fast_pixel_noise: bool = True) -> None:
        if not isinstance(camera, CameraConfig):
            raise TypeError(f"camera must be a CameraConfig, got {type(camera).__name__}")
        if not isinstance(extrinsics, ExtrinsicsConfig):
            raise TypeError(f"extrinsics must be an ExtrinsicsConfig, got {type(extrinsics).__name__}")
        if not (isinstance(fast_stride, int) and 1 <= fast_stride <= 32):
            raise ValueError(f"fast_stride must be an int in [1, 32], got {fast_stride!r}")
        if not (isinstance(fast_window_px, int) and fast_window_px >= 16):
            raise ValueError(f"fast_window_px must be an int ≥ 16, got {fast_window_px!r}")
        self.mission = mission
        self.name = mission.name
        self.seed = int(seed)
        self.d_safe_m = float(mission.d_safe_m)
        self.vertical_offset_m = float(mission.vertical_offset_m)
        self.default_duration_s = mission_duration_s(mission)
        self.render = bool(render)
        self.camera = camera
        self.extrinsics = extrinsics
        self.R_BC = rotation_matrix(np.asarray(extrinsics.q_BC))
        self.t_BC = np.asarray(extrinsics.t_BC, dtype=np.float64)
        # Cylinders first, then boxes: the ray caster's pairs then come grouped by kind.
        mission.obstacles = mission.obstacles.subset(np.argsort(mission.obstacles.kind, kind="stable"),
                                                     with_category=True)
        self.obstacles = mission.obstacles
        self._obs_corners = self.obstacles.corners()
        self._obs_xy = self.obstacles.centre[:, :2]
        self._obs_rxy = self.obstacles.radius_xy
        self.target_parts = target_primitives()
        """The target's primitives in its own frame (the renderer draws them; ``target_primitives`` moves them)."""
        walks = list(mission.walking_decoys)
        self.decoy_parts = decoys = _decoy_primitives(list(mission.decoys_xy) + [w.start_xy for w in walks])
        """Per decoy, its primitives in W (a walking one's at its start); segmentation labels 2, 3, … in this order
        (the static decoys first, then the walking ones)."""
        self.decoy_walks = [None] * len(mission.decoys_xy) + walks
        """Per decoy, its :class:`~nova.sim.world.missions.DecoyWalk`, None for a static one."""
        self._index_agents([self.target_parts] + decoys)
        # Surface attributes by obstacle hit index + 1 (0: ground or nothing).
        self._lt_of_hit = np.concatenate([[False], self.obstacles.low_texture]).astype(bool)
        self._thin_of_hit = np.concatenate([[0.0], self.obstacles.thin_m]).astype(np.float32)
        self._clear_prims = Primitives.concat([self.obstacles] + decoys[:len(mission.decoys_xy)])
        self._walkers = [(decoys[k], w) for k, w in enumerate(self.decoy_walks) if w is not None]
        # Native (C++) ray caster and clearance grid; `_native = False` selects the numpy reference implementation
        # (same sampling, kept for the equivalence tests).
        self._native = True
        self._scene = _native.Scene(self.obstacles.kind, self.obstacles.centre, self.obstacles.half,
                                    self.obstacles.yaw)
        self._clear_scene = _native.Scene(self._clear_prims.kind, self._clear_prims.centre, self._clear_prims.half,
                                          self._clear_prims.yaw)
        self._clearance_ref = None  # numpy ClearanceIndex, built on first use of the reference path
        self.stereo = StereoModel(camera.fx, camera.baseline_m, camera.depth_min_m, camera.depth_max_m,
                                  camera.height, camera.width, seed=self.seed)
        self.fast_stride = fast_stride
        self.fast_window_px = fast_window_px
        self.pixel_noise = bool(fast_pixel_noise)  # False: the stereo noise is one draw per ray (before 2026-12-14)
        s = fast_stride
        # Coarse grid: the centre of every s×s block (the last block may overhang the image).
        self._xs = np.arange(-(-camera.width // s)) * s + (s / 2 - 0.5)
        self._ys = np.arange(-(-camera.height // s)) * s + (s / 2 - 0.5)
        gx, gy = np.meshgrid(self._xs, self._ys)
        self._D_C_coarse = np.stack([(gx.ravel() - camera.cx) / camera.fx, (gy.ravel() - camera.cy) / camera.fy,
                                     np.ones(gx.size)], axis=1)
        self._stats: Dict[str, list] = {"fast_ms": [], "render_ms": [], "gl_ms": [], "pool_used": [],
                                        "pool_wanted": []}
        self._renderer = None
        if self.render:
            from nova.sim.world.render import PoolRenderer

            if render_scale not in (1.0, 0.5, 0.25):
                raise ValueError(f"render_scale must be 1, 0.5 or 0.25, got {render_scale!r}")
            self._renderer = PoolRenderer(self, pool_cylinders, pool_boxes, float(render_scale), bool(render_rgb))

    def _index_agents(self, parts: List[Primitives]) -> None:
        """Agents (target + decoys, labels 1, 2, …) as one table sorted by kind; per frame only the target's rows
        move."""
        labels = np.concatenate([np.full(len(p), k + 1, np.int32) for k, p in enumerate(parts)])
        allp = Primitives.concat(parts)
        order = np.argsort(allp.kind, kind="stable")
        self._agent_table = allp.subset(order)
        self._agent_labels = labels[order]
        self._agent_label_of_hit = np.concatenate([[0], self._agent_labels]).astype(np.int32)  # index hit + 1
        self._agent_groups = [np.nonzero(self._agent_labels == k + 1)[0] for k in range(len(parts))]
        self._agent_tgt = self._agent_groups[0]

    # ------------------------------------------------------------------ target and start
    def target_state(self, t: float) -> TargetState:
        """The target at time t (s): p_W, v_W, a_W of the centre of its bounding volume, and its yaw."""
        return self.mission.trajectory.state(t)

    def drone_start(self) -> Tuple[np.ndarray, float]:
        """Drone start on the ground d_safe behind the target, facing it: (p_W (3,), yaw rad)."""
        st = self.target_state(0.0)
        back = np.array([np.cos(st.yaw), np.sin(st.yaw), 0.0])
        p = st.p_W - self.d_safe_m * back
        p[2] = 0.15
        return p, float(st.yaw)

    def target_path_xy(self) -> np.ndarray:
        """The target's path (N, 2), every 0.25 m (for plots)."""
        return self.mission.trajectory.xy.copy()

    def illumination(self, p_W: np.ndarray) -> float:
        """Light level in [0, 1] at a point (1 daylight)."""
        return float(self.mission.illumination(np.asarray(p_W, dtype=np.float64)))

    def target_primitives(self, t: float) -> Primitives:
        st = self.target_state(t)
        return self.target_parts.transformed(np.array([st.p_W[0], st.p_W[1], 0.0]), st.yaw)

    # ------------------------------------------------------------------ geometry
    def clearance(self, p_W: np.ndarray, t: Optional[float] = None) -> float:
        """Distance (m) from the point to the nearest obstacle or decoy surface (ground and target excluded);
        negative inside an obstacle. ``t`` (s): where the walking decoys are (needed when the mission has any)."""
        p = _vec("p_W", p_W, 3)
        if self._native:
            d = self._clear_scene.clearance(p)
        else:
            if self._clearance_ref is None:
                self._clearance_ref = ClearanceIndex(self._clear_prims)
            d = self._clearance_ref(p)
        if not self._walkers:
            return d
        if t is None:
            raise ValueError("this world has walking decoys: clearance needs the time t")
        for prims, walk in self._walkers:
            dx, dy = walk.offset(t)
            d = min(d, float(prims.distance(p - np.array([dx, dy, 0.0])).min()))
        return d

    def camera_pose(self, p_WB: np.ndarray, q_WB: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        """Camera position p_WC (3,) and rotation R_WC (3, 3) (optical frame) of the drone pose."""
        p = _vec("p_WB", p_WB, 3)
        q = _vec("q_WB", q_WB, 4)
        n = np.linalg.norm(q)
        if abs(n - 1.0) > 1e-3:
            raise ValueError(f"q_WB must be a unit quaternion [w, x, y, z], norm is {n:.6g}")
        R_WB = rotation_matrix(q / n)
        return p + R_WB @ self.t_BC, R_WB @ self.R_BC

    def visible_obstacles(self, p_WC: np.ndarray, R_WC: np.ndarray, radius: float = VIEW_RADIUS_M):
        """Indices of obstacles near the camera and in its view, with their screen rectangles."""
        cam = self.camera
        if self._native:
            return self._scene.visible(p_WC, R_WC, cam.fx, cam.fy, cam.cx, cam.cy, cam.width, cam.height, radius)
        d = np.hypot(self._obs_xy[:, 0] - p_WC[0], self._obs_xy[:, 1] - p_WC[1]) - self._obs_rxy
        near = np.nonzero(d < radius)[0]
        rects, vis = screen_rects(self._obs_corners[near], p_WC, R_WC, cam.fx, cam.fy, cam.cx, cam.cy, cam.width,
                                  cam.height)
        return near[vis], rects[vis], d[near[vis]]

    def _agents(self, t: float) -> Tuple[Primitives, np.ndarray, List[np.ndarray]]:
        """Target and decoys as one table sorted by primitive kind, their labels, and each agent's rows."""
        st = self.target_state(t)
        tab, rows = self._agent_table, self._agent_tgt
        c, s = np.cos(st.yaw), np.sin(st.yaw)
        R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        centre = tab.centre.copy()
        yaw = tab.yaw.copy()
        centre[rows] = tab.centre[rows] @ R.T + np.array([st.p_W[0], st.p_W[1], 0.0])  # as Primitives.transformed
        yaw[rows] += st.yaw
        for k, walk in enumerate(self.decoy_walks):
            if walk is not None:
                centre[self._agent_groups[k + 1], :2] += walk.offset(t)
        agents = Primitives(tab.kind, centre, tab.half, yaw, tab.rgba, tab.low_texture, tab.thin_m, [])
        return agents, self._agent_labels, self._agent_groups

    # ------------------------------------------------------------------ observation
    def observe(self, t: float, p_WB: np.ndarray, q_WB: np.ndarray) -> CameraFrame:
        """The camera frame seen from the drone pose at time t (s); see docs/simulation-world.md, "Interfaces"."""
        try:
            t = float(t)
        except (TypeError, ValueError):
            raise TypeError(f"t must be a float, got {type(t).__name__}") from None
        if not np.isfinite(t):
            raise ValueError(f"t must be finite, got {t}")
        p_WC, R_WC = self.camera_pose(p_WB, q_WB)
        if self.render:
            t0 = time.perf_counter()
            frame = self._renderer.observe(t, p_WC, R_WC)
            self.record_stat("render_ms", 1e3 * (time.perf_counter() - t0))
            return frame
        t0 = time.perf_counter()
        frame = self._observe_fast(t, p_WC, R_WC)
        self.record_stat("fast_ms", 1e3 * (time.perf_counter() - t0))
        return frame

    def _observe_fast(self, t: float, p_WC: np.ndarray, R_WC: np.ndarray) -> CameraFrame:
        cam = self.camera
        H, W, s = cam.height, cam.width, self.fast_stride
        idx, rects, _ = self.visible_obstacles(p_WC, R_WC)
        obs = self.obstacles
        nx, ny = self._xs.shape[0], self._ys.shape[0]
        depth_c, hit_c = self._cast_grid(self._scene, obs, p_WC, R_WC, self._xs, self._ys, idx, rects)
        lt_c, thin_c = self._lt_of_hit[hit_c + 1], self._thin_of_hit[hit_c + 1]
        z_c = depth_c.reshape(ny, nx)
        meas_c = self.stereo.apply(z_c, lt_c.reshape(ny, nx), thin_c.reshape(ny, nx), stride=s, y0=s // 2,
                                   x0=s // 2)
        depth_true = _upsample(z_c.astype(np.float32), s, H, W, self._native)
        depth_meas = _upsample(meas_c, s, H, W, self._native)
        if s > 1 and self.pixel_noise:
            self.stereo.pixel_noise(depth_meas, depth_true)  # one noise draw per pixel, not per ray
        self._coarse_lt = lt_c.reshape(ny, nx)
        self._coarse_thin = thin_c.reshape(ny, nx)
        seg = np.zeros((H, W), np.int32)

        agents, labels, groups = self._agents(t)
        if self._native:
            a_scene = _native.Scene(agents.kind, agents.centre, agents.half, agents.yaw)
            ai, ar, _ = a_scene.visible(p_WC, R_WC, cam.fx, cam.fy, cam.cx, cam.cy, W, H, np.inf)
            a_vis = np.zeros(len(agents), bool)
            a_vis[ai] = True
            a_rects = np.zeros((len(agents), 4))
            a_rects[ai] = ar
        else:
            a_scene = None
            a_rects, a_vis = screen_rects(agents.corners(), p_WC, R_WC, cam.fx, cam.fy, cam.cx, cam.cy, W, H)
        shadow = self.stereo.s.shadow_max_px
        for g in groups:
            if not a_vis[g].any():
                continue
            r = a_rects[g][a_vis[g]]
            r_lo, r_hi = r.min(axis=0), r.max(axis=0)
            umin, umax, vmin, vmax = float(r_lo[0]), float(r_hi[1]), float(r_lo[2]), float(r_hi[3])
            u0 = min(max(int(np.floor(umin)) - shadow, 0), W)
            u1 = min(max(int(np.ceil(umax)) + 3, 0), W)
            v0 = min(max(int(np.floor(vmin)) - 3, 0), H)
            v1 = min(max(int(np.ceil(vmax)) + 3, 0), H)
            if u1 <= u0 or v1 <= v0:
                continue
            extent = max(umax - umin, vmax - vmin)
            sw = max(1, int(np.ceil(extent / self.fast_window_px)))
            self._cast_window(p_WC, R_WC, u0, u1, v0, v1, idx, rects, agents, a_scene, labels, a_rects, a_vis,
                              depth_true, depth_meas, seg, sw)
        return CameraFrame(t, None, depth_meas,
                           SimTruth(depth_true, seg, self.illumination(p_WC)))

    def _cast_grid(self, scene, prims: Primitives, p_WC, R_WC, xs, ys, idx, rects, mask=None, ground=True):
        """Nearest hit on the pixel grid xs × ys: z-depth (ny·nx,) and primitive index into `prims` (−1: ground or
        nothing); candidate idx[k] is tested inside rects[k] (and where `mask`). Native, or the numpy reference."""
        cam = self.camera
        if self._native:
            z, hit = scene.cast(p_WC, R_WC, cam.fx, cam.fy, cam.cx, cam.cy, xs, ys, idx, rects, mask, ground)
            return z.ravel(), hit.ravel()
        gx, gy = np.meshgrid(xs, ys)
        D = np.stack([(gx.ravel() - cam.cx) / cam.fx, (gy.ravel() - cam.cy) / cam.fy, np.ones(gx.size)],
                     axis=1) @ R_WC.T
        ray, prim = pair_rays(rects, xs, ys)
        if mask is not None:
            keep = mask[ray]
            ray, prim = ray[keep], prim[keep]
        idx = np.asarray(idx, np.int64)
        tt = cast_rays(p_WC, D, prims.subset(idx), ray, prim)
        z, hit = first_hits(gx.size, ray, prim, tt, self._ground_t(p_WC, D) if ground else None)
        if idx.size == 0:
            return z, hit
        return z, np.where(hit >= 0, idx[np.maximum(hit, 0)], -1)

    def _cast_window(self, p_WC, R_WC, u0, u1, v0, v1, idx, rects, agents, a_scene, labels, a_rects, a_vis,
                     depth_true, depth_meas, seg, sw: int = 1) -> None:
        """Fine pass over one agent's screen window (every sw-th pixel, sw = 1: full resolution): the agents
        first, then only the obstacles that may occlude them, only at the agents' pixels; elsewhere the window
        keeps the coarse background."""
        cam = self.camera
        # Window grid: every sw-th pixel (sw = 1 unless the agent is large on the image).
        xi = np.minimum(np.arange(u0, u1, sw) + sw // 2, u1 - 1)
        yi = np.minimum(np.arange(v0, v1, sw) + sw // 2, v1 - 1)
        xs = np.arange(u0, u1, sw) + 0.5 * (sw - 1)
        ys = np.arange(v0, v1, sw) + 0.5 * (sw - 1)
        n = xs.size * ys.size
        ai = np.nonzero(a_vis)[0]
        # Agents against the (exact, full-resolution) ground: an agent pixel is one the agent wins (ties included);
        # obstacles are tested exactly below.
        z_a, hit_a = self._cast_grid(a_scene, agents, p_WC, R_WC, xs, ys, ai, a_rects[ai])
        z_bg = (depth_true[v0:v1, u0:u1] if sw == 1 else depth_true[yi][:, xi]).ravel()
        on = hit_a >= 0
        lab_px = self._agent_label_of_hit[hit_a + 1]
        z = np.where(on, z_a, z_bg)
        lt, thin = None, None  # surface attributes of the obstacles blocking agent pixels
        if on.any():
            # Occluders: obstacles overlapping the window whose nearest corner is closer than the farthest agent hit.
            overlap = (rects[:, 1] >= u0 - 0.5) & (rects[:, 0] <= u1 - 0.5) & (rects[:, 3] >= v0 - 0.5) & (
                rects[:, 2] <= v1 - 0.5)
            oi = np.nonzero(overlap)[0]
            if oi.size:
                # Cull by the window's own view pyramid (a corner-vs-plane test) and by the agents' depth.
                pc = (self._obs_corners[idx[oi]] - p_WC) @ R_WC
                x, y, zc = pc[..., 0], pc[..., 1], pc[..., 2]
                out = (x < zc * ((u0 - 0.5 - cam.cx) / cam.fx)).all(axis=1)
                out |= (x > zc * ((u1 - 0.5 - cam.cx) / cam.fx)).all(axis=1)
                out |= (y < zc * ((v0 - 0.5 - cam.cy) / cam.fy)).all(axis=1)
                out |= (y > zc * ((v1 - 0.5 - cam.cy) / cam.fy)).all(axis=1)
                out |= zc.min(axis=1) > z_a[on].max()
                oi = oi[~out]
            if oi.size:
                z_o, hit_o = self._cast_grid(self._scene, self.obstacles, p_WC, R_WC, xs, ys, idx[oi], rects[oi],
                                             mask=on, ground=False)
                blocked = on & (z_o < z_a)
                z = np.where(blocked, z_o, z)
                lab_px = np.where(blocked, 0, lab_px)
                hit_b = np.where(blocked, hit_o, -1) + 1
                lt, thin = self._lt_of_hit[hit_b], self._thin_of_hit[hit_b]
        # Background pixels keep the coarse grid's surface attributes (nearest coarse sample); agent pixels have
        # none unless an obstacle blocks them.
        s_ = self.fast_stride
        ri, ci = yi // s_, xi // s_
        lt_bg = self._coarse_lt[ri][:, ci].ravel()
        thin_bg = self._coarse_thin[ri][:, ci].ravel()
        if lt is None:
            lt, thin = lt_bg & ~on, np.where(on, np.float32(0.0), thin_bg)
        else:
            lt, thin = np.where(on, lt, lt_bg), np.where(on, thin, thin_bg)
        z = z.reshape(ys.size, xs.size).astype(np.float32)
        meas = self.stereo.apply(z, lt.reshape(z.shape), thin.reshape(z.shape), stride=sw, y0=v0, x0=u0)
        lab_px = lab_px.reshape(z.shape)
        if sw > 1 and self._native:
            _native.upsample_into(z, depth_true[v0:v1, u0:u1], sw)
            _native.upsample_into(meas, depth_meas[v0:v1, u0:u1], sw)
            _native.upsample_into(lab_px, seg[v0:v1, u0:u1], sw)
            return
        if sw > 1:
            hw, ww = v1 - v0, u1 - u0
            z, meas, lab_px = (_upsample(a, sw, hw, ww) for a in (z, meas, lab_px))
        depth_true[v0:v1, u0:u1] = z
        depth_meas[v0:v1, u0:u1] = meas
        seg[v0:v1, u0:u1] = lab_px

    @staticmethod
    def _ground_t(p_WC: np.ndarray, D: np.ndarray) -> np.ndarray:
        with np.errstate(divide="ignore", invalid="ignore"):
            tg = -p_WC[2] / D[:, 2]
        return np.where((D[:, 2] < -1e-9) & (p_WC[2] > 0), tg, np.inf)

    # ------------------------------------------------------------------ plots and stats
    def plot_obstacles(self, ax) -> None:
        """Top-down obstacle footprints (matplotlib axes): boxes as rectangles, cylinders as circles."""
        from matplotlib.collections import PatchCollection
        from matplotlib.patches import Circle, Polygon

        prims = self._clear_prims
        patches = []
        colours = []
        corners = prims.corners()
        for i in range(len(prims)):
            if prims.kind[i] == 0:
                patches.append(Circle((prims.centre[i, 0], prims.centre[i, 1]), prims.half[i, 0]))
            else:
                patches.append(Polygon(corners[i, [0, 1, 3, 2], :2], closed=True))
            colours.append(tuple(prims.rgba[i, :3]) + (0.85,))
        if patches:
            ax.add_collection(PatchCollection(patches, facecolors=colours, edgecolors="none"))
        ax.set_aspect("equal", adjustable="datalim")
        ax.autoscale_view()

    def record_stat(self, name: str, value: float) -> None:
        """One sample of a per-frame cost (``fast_ms``, ``render_ms``, ``gl_ms``, ``pool_used``, ``pool_wanted``)."""
        self._stats[name].append(value)

    def reset_stats(self) -> None:
        """Forget the per-frame costs (e.g. after a warm-up frame)."""
        self._stats = {k: [] for k in self._stats}

    @property
    def render_stats(self) -> dict:
        """Frames observed and their cost: mean ms per frame (render and fast mode), pool use."""
        st = self._stats
        out = {"mode": "render" if self.render else "fast", "frames": len(st["render_ms"]) + len(st["fast_ms"]),
               "primitives": len(self._clear_prims)}
        if st["fast_ms"]:
            out["fast_ms_mean"] = float(np.mean(st["fast_ms"]))
            out["fast_ms_median"] = float(np.median(st["fast_ms"]))
        if st["render_ms"]:
            out["render_ms_mean"] = float(np.mean(st["render_ms"]))
            out["render_ms_median"] = float(np.median(st["render_ms"]))
            out["gl_ms_mean"] = float(np.mean(st["gl_ms"]))
            out["bodies"] = self._renderer.n_slots
            out["pool_used_mean"] = float(np.mean(st["pool_used"]))
            out["pool_used_max"] = int(np.max(st["pool_used"]))
            out["pool_overflow_frames"] = int(np.sum(np.array(st["pool_wanted"]) > np.array(st["pool_used"])))
        return out


def _upsample(a: np.ndarray, s: int, H: int, W: int, native: bool = False) -> np.ndarray:
    """Nearest-neighbour upsampling of a strided grid back to (H, W)."""
    if s == 1:
        return np.ascontiguousarray(a[:H, :W])
    if native:
        out = np.empty((H, W), a.dtype)
        _native.upsample_into(np.ascontiguousarray(a), out, s)
        return out
    ny, nx = a.shape
    out = np.repeat(np.repeat(a, s, axis=1), s, axis=0)  # columns first: the row repeat is then a block copy
    return out[:H, :W] if (ny * s != H or nx * s != W) else out


def mission_duration_s(mission: Mission) -> float:
    """A mission's default length (s): the target's trajectory and 5 s after it (``World.default_duration_s``)."""
    return float(np.ceil(mission.trajectory.duration_s + 5.0))


def make_mission(name: str, seed: int) -> Mission:
    if name not in MISSIONS:
        raise ValueError(f"unknown scenario {name!r}; expected one of {', '.join(MISSIONS)}")
    return MISSIONS[name](seed)

