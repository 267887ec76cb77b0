"""Adapters from the pipeline's small stage interfaces to the native modules (built by their packages'
``*_from_config`` factories). Tests inject fakes with the same interfaces."""

from __future__ import annotations

from typing import Any, Optional, Tuple

import numpy as np

from nova.config import NovaConfig
from nova.pipeline.messages import Box, Crop, ObstacleScope

__all__ = ["NativeKernels", "NativeOdometry", "UkfEstimator", "default_odometry"]


class NativeKernels:
    """The perception kernels of :mod:`nova._core.perception` plus the adaptive zoom state machine."""

    MIN_STEREO_FRACTION = 0.2
    """The box's histogram uses the stereo depth when at least this fraction of it (and 30 px) is valid stereo."""

    def __init__(self, config: NovaConfig) -> None:
        from nova.perception import (AdaptiveZoom, cell_selector_from_config, collision_selector_from_config,
                                     depth_completion_from_config, histogram_estimator_from_config)

        pc, cam = config.perception, config.camera
        self._hist = histogram_estimator_from_config(pc)
        # The completed depth is clamped to the camera's range: the clamped far value would pile every background
        # pixel into one bin and win the mode, so the histogram on completed depth stops just short of it.
        self._hist_completed = histogram_estimator_from_config(
            pc, max_depth_m=min(pc.histogram.max_depth_m, cam.depth_max_m) - 1e-3)
        self._completion = depth_completion_from_config(pc, cam)
        self._selector = collision_selector_from_config(config)
        self._cells = cell_selector_from_config(config)
        self._zoom = AdaptiveZoom.from_config(pc, cam)
        self._out: Optional[np.ndarray] = None
        self.last_fit: Any = None

    def crop(self) -> Crop:
        return tuple(int(c) for c in self._zoom.window())  # type: ignore[return-value]

    def zoom_update(self, box: Optional[Box]) -> None:
        if box is None and self._zoom.full_frame:
            # Already searching the full frame: keep it there without counting misses (grow_factor ** misses
            # overflows after ~1750 consecutive misses).
            self._zoom.reset()
            return
        self._zoom.update(box)

    def complete_depth(self, depth_m: np.ndarray, rel: Optional[np.ndarray]) -> np.ndarray:
        if rel is None:
            return depth_m
        if self._out is None or self._out.shape != depth_m.shape:
            self._out = np.empty(depth_m.shape, dtype=np.float32)
        out, self.last_fit = self._completion.complete(depth_m, rel, out=self._out)
        return out

    def interpolated_depth(self, stereo_m: np.ndarray, completed_m: np.ndarray,
                           rel: Optional[np.ndarray]) -> np.ndarray:
        """The completed depth where it is a measurement or an interpolation: stereo pixels, and filled pixels whose
        relative disparity lies inside the range the frame's fit saw. Outside it the polynomial extrapolates (the
        sky, the far ground: in an empty trail world they came out at 12–20 m, at the drone's height, in the plan
        corridor) — 0 there, for the obstacle points."""
        fit = self.last_fit
        if rel is None or completed_m is stereo_m or fit is None or not fit.has_coefficients:
            return completed_m
        filled = ~(stereo_m > 0)
        outside = filled & ((rel < fit.rel_min) | (rel > fit.rel_max))
        if not outside.any():
            return completed_m
        out = completed_m.copy()
        out[outside] = 0.0
        return out

    def target_depth(self, stereo_m: np.ndarray, completed_m: np.ndarray, box: Box) -> Optional[float]:
        """Histogram-mode depth in the box: on the stereo depth when ≥ 20 % of the box has valid stereo (metric,
        unbiased), else on the completed depth (holes, low texture, beyond the stereo range)."""
        est = self._hist.estimate(stereo_m, box)
        area = max(1.0, float(box[2]) * float(box[3]))
        if est.valid and est.n_valid >= max(30.0, self.MIN_STEREO_FRACTION * area):
            return float(est.depth_m)
        if completed_m is stereo_m:
            return float(est.depth_m) if est.valid else None
        est = self._hist_completed.estimate(completed_m, box)
        return float(est.depth_m) if est.valid else None

    def obstacle_points(self, depth_m: np.ndarray, v_C: np.ndarray, p_T: np.ndarray, q_TB: np.ndarray,
                        scope: Optional[ObstacleScope] = None) -> np.ndarray:
        if scope is None:
            pts = self._selector.select(depth_m, v_C, q_TB, p_T)
        else:
            pts = self._selector.select_in_scope(depth_m, v_C, q_TB, p_T, path_T=scope.path_T,
                                                 path_radius_m=scope.path_radius_m,
                                                 exclude_radius_m=scope.exclude_radius_m, min_z_T=scope.min_z_T,
                                                 exclude_box=scope.exclude_box,
                                                 min_z_per_depth2=scope.min_z_per_depth2)
        return np.asarray(pts.points_T, dtype=float).reshape(-1, 3)

    def geometry_points(self, depth_m: np.ndarray, p_T: np.ndarray, q_TB: np.ndarray,
                        scope: ObstacleScope) -> np.ndarray:
        """Every cell's nearest point in T (the same grid and exclusions as the TTC points, ranked by depth, no
        corridor): the selector in the plan corridor mode with a tube that holds everything."""
        pts = self._cells.select_in_scope(depth_m, np.zeros(3), q_TB, p_T, path_T=np.asarray(p_T, dtype=float)[None],
                                          path_radius_m=1e9, exclude_radius_m=scope.exclude_radius_m,
                                          min_z_T=scope.min_z_T, exclude_box=scope.exclude_box,
                                          min_z_per_depth2=scope.min_z_per_depth2)
        return np.asarray(pts.points_T, dtype=float).reshape(-1, 3)


class NativeOdometry:
    """:class:`nova._core.estimation.DepthOdometry` for the configured camera
    (:func:`nova.estimation.depth_odometry_from_config`)."""

    def __init__(self, config: NovaConfig, settings: Any = None) -> None:
        from nova.estimation import depth_odometry_from_config

        self._odo = depth_odometry_from_config(config, settings)

    def estimate_next(self, depth1: np.ndarray, q_TB0: np.ndarray, q_TB1: np.ndarray, guess: np.ndarray,
                      exclude0: Optional[Box], exclude1: Optional[Box]) -> Any:
        """Frame 0 = the previous call's (or set_last's) depth."""
        return self._odo.estimate_next(depth1, q_TB0, q_TB1, guess, exclude0, exclude1)

    def set_last(self, depth: np.ndarray) -> None:
        self._odo.set_last(depth)


def default_odometry(config: NovaConfig) -> Optional[NativeOdometry]:
    try:
        return NativeOdometry(config)
    except ImportError:  # a build without the native estimation module: IMU-only world velocity
        return None


class UkfEstimator:
    """:class:`nova._core.estimation.Ukf` behind the pipeline's estimator interface."""

    def __init__(self, config: NovaConfig) -> None:
        from nova.estimation import UkfStatus, ukf_from_config

        self._ukf = ukf_from_config(config)
        self._ok = (UkfStatus.applied, UkfStatus.reinitialized)
        self._t_imu: Optional[float] = None
        self.last_status: Any = None

    @property
    def ukf(self) -> Any:
        return self._ukf

    def initialize(self, t: float, p_T: np.ndarray, q_TB: np.ndarray) -> None:
        # Start at the latest IMU time so the following IMU samples predict forward from there.
        t0 = t if self._t_imu is None else max(t, self._t_imu)
        self._ukf.initialize(t0, p_T, q_TB=q_TB)

    def predict(self, sample: Any) -> None:
        self._t_imu = float(sample.t)
        if self._ukf.initialized:
            self.last_status = self._ukf.predict(sample.t, sample.accel_B, sample.gyro_B)

    def update_attitude(self, t: float, q_TB: np.ndarray) -> None:
        if self._ukf.initialized:
            self._ukf.update_attitude(t, q_TB)

    def update_position(self, t: float, p_T: np.ndarray, depth_m: float) -> bool:
        self.last_status = self._ukf.update_position(t, p_T, range=float(depth_m))
        return self.last_status in self._ok

    def state(self) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        f = self._ukf
        return f.p_T, f.v_T, f.q_TB, f.omega_B

    def biases(self) -> Tuple[np.ndarray, np.ndarray]:
        """(accelerometer bias, gyroscope bias) in B."""
        return self._ukf.accel_bias, self._ukf.gyro_bias
