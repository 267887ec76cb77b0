"""The attitude source's roll/pitch error from the ground in the stereo depth (docs/estimation.md, "Tilt error").

A flight controller without velocity aiding holds its tilt with the accelerometer, which accelerating flight
biases (0.5–1°). Rotated with that attitude, the specific force keeps a part of gravity in the horizontal plane,
b_t = g · (δ_y, −δ_x) in T, which the world-velocity filter integrates into v_W; along a corridor the depth
odometry cannot correct it. A level ground seen with the same attitude is tilted by the same error: its normal
in T is n = R_δ e_z ≈ (δ_y, −δ_x, 1), so a plane z = a x + b y + c fitted to the ground's points (T axes,
relative to the drone) gives b_t = −g (a, b), with the least-squares covariance g² σ_r² (XᵀWX)⁻¹ of (a, b). The
fit is weighted by 1/z⁴ (z the camera depth): a stereo depth's error grows as z², and far points, whose depth
a disparity error also biases, would otherwise tilt the plane along the view.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

import numpy as np

from nova.config.pipeline import WorldVelocityConfig
from nova.pipeline.camera import CameraGeometry
from nova.pipeline.messages import Box
from nova.rotations import rotation_matrix

__all__ = ["GroundPlaneTilt", "TiltMeasurement"]

GRAVITY_MPS2 = 9.81


@dataclass(frozen=True)
class TiltMeasurement:
    """The horizontal acceleration bias the attitude's tilt error makes, measured on the ground plane."""

    bias_T_mps2: np.ndarray
    """b_t = −g (a, b) (m/s², T's x and y)."""
    covariance_T: np.ndarray
    """Its 2 × 2 covariance ((m/s²)²), inflated and floored."""
    n_points: int
    tilt_deg: float
    """The fitted plane's angle to T's horizontal (°)."""


class GroundPlaneTilt:
    """Fits the ground plane in one depth image; :meth:`measure` returns a :class:`TiltMeasurement` or None."""

    def __init__(self, camera: CameraGeometry, settings: WorldVelocityConfig) -> None:
        self.camera = camera
        self.settings = settings
        self._grid = None  # (shape, rows, cols, unit rays in B without t_BC)

    def _rays(self, shape):
        if self._grid is None or self._grid[0] != shape:
            k = self.settings.ground_plane_stride_px
            rows, cols = np.mgrid[k // 2:shape[0]:k, k // 2:shape[1]:k]
            rows, cols = rows.ravel(), cols.ravel()
            c = self.camera
            # the camera's image may be a scaled copy of the configured one (rendering scale): scale the pixels
            sx, sy = c.image_size[0] / shape[1], c.image_size[1] / shape[0]
            rays_C = np.stack([((cols + 0.5) * sx - 0.5 - c.cx) / c.fx, ((rows + 0.5) * sy - 0.5 - c.cy) / c.fy,
                               np.ones(rows.size)], 1)
            self._grid = (shape, rows, cols, rays_C @ c.R_BC.T)
        return self._grid[1:]

    def measure(self, depth_m: np.ndarray, q_TB: np.ndarray, ground_below_drone_m: float,
                exclude: Optional[Box] = None) -> Optional[TiltMeasurement]:
        """depth_m: the stereo depth (m, 0 invalid); q_TB: the frame's attitude; ground_below_drone_m: the ground's
        height relative to the drone (m, T's z, negative below), the first pass's guess; exclude: a box (the
        target's) whose pixels are left out. None when too few ground points, too narrow a patch or too steep."""
        s = self.settings
        depth = np.asarray(depth_m)
        if depth.ndim != 2:
            raise ValueError(f"depth_m must be a 2-D image, got shape {depth.shape}")
        if not math.isfinite(ground_below_drone_m):
            return None
        rows, cols, rays_B = self._rays(depth.shape)
        z = depth[rows, cols].astype(np.float64)
        ok = np.isfinite(z) & (z > 0.0)
        if exclude is not None:
            sx, sy = self.camera.image_size[0] / depth.shape[1], self.camera.image_size[1] / depth.shape[0]
            x, y, w, h = exclude
            ok &= ~((np.abs(cols * sx - x) <= w / 2) & (np.abs(rows * sy - y) <= h / 2))
        if np.count_nonzero(ok) < s.ground_plane_min_points:
            return None
        R = rotation_matrix(np.asarray(q_TB, dtype=float) / np.linalg.norm(q_TB))
        p = (rays_B[ok] * z[ok, None] + self.camera.t_BC) @ R.T  # T axes, relative to the drone
        z_ok = z[ok]
        w_all = (np.median(z_ok) / z_ok) ** 4
        inl = np.abs(p[:, 2] - ground_below_drone_m) < 0.5
        fit = None
        for _ in range(3):
            if np.count_nonzero(inl) < s.ground_plane_min_points:
                return None
            q, w = p[inl], w_all[inl]
            xy0 = (w @ q[:, :2]) / w.sum()
            X = np.column_stack([q[:, 0] - xy0[0], q[:, 1] - xy0[1], np.ones(len(q))])
            sw = np.sqrt(w)
            sol, *_ = np.linalg.lstsq(X * sw[:, None], q[:, 2] * sw, rcond=None)
            fit = (sol, xy0, X, q, w)
            res = p[:, 2] - (sol[0] * (p[:, 0] - xy0[0]) + sol[1] * (p[:, 1] - xy0[1]) + sol[2])
            inl = np.abs(res) < s.ground_plane_gate_m
        sol, xy0, X, q, w = fit
        n = len(q)
        C_xy = np.cov(q[:, :2].T)
        if n < s.ground_plane_min_points or np.linalg.eigvalsh(C_xy)[0] < s.ground_plane_min_extent_m ** 2:
            return None
        a, b = float(sol[0]), float(sol[1])
        tilt = math.degrees(math.atan(math.hypot(a, b)))
        if tilt > s.ground_plane_max_tilt_deg:
            return None
        r = q[:, 2] - X @ sol
        var_r = float(w @ (r * r)) / max(n - 3, 1)  # the weights' unit: the residual variance of a weight-1 point
        cov_ab = var_r * np.linalg.inv((X * w[:, None]).T @ X)[:2, :2] * s.ground_plane_inflation
        cov = GRAVITY_MPS2 ** 2 * cov_ab + np.eye(2) * s.ground_plane_floor_mps2 ** 2
        return TiltMeasurement(np.array([-GRAVITY_MPS2 * a, -GRAVITY_MPS2 * b]), 0.5 * (cov + cov.T), n, tilt)
