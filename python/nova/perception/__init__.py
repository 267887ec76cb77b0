"""Perception: target depth from a box, depth completion, time-to-collision obstacle points, adaptive zoom.

The kernels are native (:mod:`nova._core.perception`, C++17); this package re-exports them, builds their
settings from the typed configuration, and holds the pure-Python zoom window and the numpy references
(:mod:`nova.perception.reference`, used by tests and `nova bench kernels`).

Depth maps are (H, W) metres, float32 C-contiguous arrays pass zero-copy, other real dtypes are converted;
0, negatives, NaN and ±inf are invalid pixels. Boxes are (cx, cy, w, h) px.
"""

from __future__ import annotations

from typing import Optional

from nova._core import geometry as _geometry
from nova._core.perception import (
    CollisionPointSelector,
    CollisionSettings,
    DepthCompletion,
    DepthCompletionSettings,
    FitReport,
    HistogramDepth,
    HistogramDepthEstimator,
    HistogramSettings,
    ObstaclePoints,
    center_pixel_depth,
    collision_points,
    histogram_depth,
    mean_depth,
    speckle_labels,
)
from nova.perception.zoom import AdaptiveZoom, crop_to_image, image_to_crop, input_scale

__all__ = [
    "AdaptiveZoom",
    "CollisionPointSelector",
    "CollisionSettings",
    "DepthCompletion",
    "DepthCompletionSettings",
    "FitReport",
    "HistogramDepth",
    "HistogramDepthEstimator",
    "HistogramSettings",
    "ObstaclePoints",
    "camera_models",
    "cell_selector_from_config",
    "center_pixel_depth",
    "collision_points",
    "collision_selector_from_config",
    "collision_settings_from_config",
    "crop_to_image",
    "depth_completion_from_config",
    "depth_completion_settings_from_config",
    "histogram_estimator_from_config",
    "histogram_settings_from_config",
    "histogram_depth",
    "image_to_crop",
    "input_scale",
    "mean_depth",
    "speckle_labels",
]


def camera_models(cfg):
    """(PinholeIntrinsics, CameraExtrinsics) from a NovaConfig's camera and extrinsics sections."""
    cam, ext = cfg.camera, cfg.extrinsics
    K = _geometry.PinholeIntrinsics(fx=cam.fx, fy=cam.fy, cx=cam.cx, cy=cam.cy, width=cam.width, height=cam.height)
    return K, _geometry.CameraExtrinsics(q_BC=ext.q_BC, t_BC=ext.t_BC)


def histogram_settings_from_config(perception, *, max_depth_m: Optional[float] = None) -> HistogramSettings:
    """From `cfg.perception` (its `histogram` section); `max_depth_m` replaces its max_depth_m."""
    h = perception.histogram
    return HistogramSettings(bin_m=h.bin_m, min_depth_m=h.min_depth_m,
                             max_depth_m=h.max_depth_m if max_depth_m is None else max_depth_m, estimate=h.estimate)


def histogram_estimator_from_config(perception, *, max_depth_m: Optional[float] = None) -> HistogramDepthEstimator:
    return HistogramDepthEstimator(histogram_settings_from_config(perception, max_depth_m=max_depth_m))


def depth_completion_settings_from_config(perception, camera) -> DepthCompletionSettings:
    """From `cfg.perception.depth_completion` and `cfg.camera` (focal length, baseline, valid stereo range)."""
    d = perception.depth_completion
    return DepthCompletionSettings(
        epsilon=d.epsilon, min_depth_m=camera.depth_min_m, max_depth_m=camera.depth_max_m,
        min_valid_px=d.min_valid_px, speckle_max_px=d.speckle_max_px, speckle_max_diff_m=d.speckle_max_diff_m,
        robust=d.robust, huber_delta_px=d.huber_delta_px, robust_iterations=d.robust_iterations,
        smoothing_alpha=d.smoothing_alpha, fx=camera.fx, baseline_m=camera.baseline_m, fit_stride=d.fit_stride,
        min_relative_spread=d.min_relative_spread, flat_tolerance=d.flat_tolerance,
    )


def depth_completion_from_config(perception, camera) -> DepthCompletion:
    s = depth_completion_settings_from_config(perception, camera)
    return DepthCompletion(camera.fx, camera.baseline_m, s)


def collision_settings_from_config(perception, camera) -> CollisionSettings:
    """From `cfg.perception.obstacles` and the camera's valid depth range."""
    o = perception.obstacles
    return CollisionSettings(
        grid_cols=o.grid_cols, grid_rows=o.grid_rows, cell_px=o.cell_px, k=o.k, robot_qx_m=o.robot_qx_m,
        robot_qy_m=o.robot_qy_m, corridor=o.corridor, min_speed_mps=o.min_speed_mps,
        min_depth_m=camera.depth_min_m, max_depth_m=camera.depth_max_m,
    )


def cell_selector_from_config(cfg) -> CollisionPointSelector:
    """The geometry memory's selector (``pipeline.geometry_memory``): the obstacle grid's every cell, its nearest
    pixel (ranked by depth: no speed reaches min_speed_mps), within the memory's range; with a scope whose plan
    tube holds everything, no corridor."""
    K, E = camera_models(cfg)
    o, cam, g = cfg.perception.obstacles, cfg.camera, cfg.pipeline.geometry_memory
    p = o.cell_px
    n_cells = (-(-cam.width // p)) * (-(-cam.height // p)) if p > 0 else o.grid_cols * o.grid_rows
    return CollisionPointSelector(K, E, CollisionSettings(
        grid_cols=o.grid_cols, grid_rows=o.grid_rows, cell_px=o.cell_px, k=n_cells,
        robot_qx_m=o.robot_qx_m, robot_qy_m=o.robot_qy_m, corridor="plan", min_speed_mps=1e9,
        min_depth_m=cam.depth_min_m, max_depth_m=max(cam.depth_min_m + 1e-3, min(cam.depth_max_m, g.max_range_m))))


def collision_selector_from_config(cfg) -> CollisionPointSelector:
    """A CollisionPointSelector for the configured camera (from a whole NovaConfig)."""
    K, E = camera_models(cfg)
    return CollisionPointSelector(K, E, collision_settings_from_config(cfg.perception, cfg.camera))
