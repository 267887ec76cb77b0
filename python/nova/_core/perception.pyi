"""
Perception kernels: histogram target depth, depth completion, TTC obstacle points.
"""
from __future__ import annotations
import nova._core.geometry
import numpy
import numpy.typing
import typing
__all__: list[str] = ['CollisionPointSelector', 'CollisionSettings', 'DepthCompletion', 'DepthCompletionSettings', 'FitReport', 'HistogramDepth', 'HistogramDepthEstimator', 'HistogramSettings', 'ObstaclePoints', 'center_pixel_depth', 'collision_points', 'histogram_depth', 'mean_depth', 'speckle_labels']
class HistogramSettings:
    """
    Histogram-mode depth settings (bins start at min_depth_m).
    """
    def __init__(self, bin_m: typing.SupportsFloat | typing.SupportsIndex = 0.15, min_depth_m: typing.SupportsFloat | typing.SupportsIndex = 0.3, max_depth_m: typing.SupportsFloat | typing.SupportsIndex = 20.0, estimate: str = 'bin_mean') -> None:
        ...
    @property
    def bin_count(self) -> int:
        ...
    @property
    def bin_m(self) -> float:
        ...
    @property
    def estimate(self) -> str:
        ...
    @property
    def max_depth_m(self) -> float:
        ...
    @property
    def min_depth_m(self) -> float:
        ...
class HistogramDepth:
    """
    A target-depth estimate. `depth_m` is None (never 0 or NaN) when `valid` is False; `status` says why: 'ok', 'box_outside' or 'no_valid_pixel'.
    """
    def __bool__(self) -> bool:
        ...
    def __repr__(self) -> str:
        ...
    @property
    def count(self) -> int:
        """
        Samples behind the estimate (modal bin for the histogram).
        """
    @property
    def depth_m(self) -> typing.Any:
        """
        Depth along the optical axis (m), or None.
        """
    @property
    def fraction(self) -> float:
        """
        count / n_valid: confidence of the mode (0 when invalid).
        """
    @property
    def n_valid(self) -> int:
        """
        Valid samples inside the clipped box.
        """
    @property
    def status(self) -> str:
        ...
    @property
    def valid(self) -> bool:
        ...
class HistogramDepthEstimator:
    """
    Histogram-mode depth with a preallocated bin workspace (no allocation per call).
    """
    def __init__(self, settings: HistogramSettings = ...) -> None:
        ...
    def estimate(self, depth: typing.Any, box: typing.Any) -> HistogramDepth:
        """
        Modal depth of the valid pixels of depth (H, W) metres inside box (cx, cy, w, h) px.
        """
    @property
    def settings(self) -> HistogramSettings:
        ...
class DepthCompletionSettings:
    """
    Depth completion settings (fx and baseline_m are set by DepthCompletion).
    """
    def __init__(self, epsilon: typing.SupportsFloat | typing.SupportsIndex = 1e-06, min_depth_m: typing.SupportsFloat | typing.SupportsIndex = 0.3, max_depth_m: typing.SupportsFloat | typing.SupportsIndex = 20.0, min_valid_px: typing.SupportsInt | typing.SupportsIndex = 200, speckle_max_px: typing.SupportsInt | typing.SupportsIndex = 40, speckle_max_diff_m: typing.SupportsFloat | typing.SupportsIndex = 0.3, robust: str = 'huber', huber_delta_px: typing.SupportsFloat | typing.SupportsIndex = 1.0, robust_iterations: typing.SupportsInt | typing.SupportsIndex = 3, robust_max_px: typing.SupportsInt | typing.SupportsIndex = 20000, smoothing_alpha: typing.SupportsFloat | typing.SupportsIndex = 0.1, fx: typing.SupportsFloat | typing.SupportsIndex = 325.2, baseline_m: typing.SupportsFloat | typing.SupportsIndex = 0.095, fit_stride: typing.SupportsInt | typing.SupportsIndex = 1, min_relative_spread: typing.SupportsFloat | typing.SupportsIndex = 0.0001, flat_tolerance: typing.SupportsFloat | typing.SupportsIndex = 0.01) -> None:
        ...
    @property
    def baseline_m(self) -> float:
        ...
    @property
    def epsilon(self) -> float:
        ...
    @property
    def fit_stride(self) -> int:
        """
        The fit on every fit_stride-th pixel of every fit_stride-th row; applied at full resolution.
        """
    @property
    def flat_tolerance(self) -> float:
        """
        The fit may fall by this fraction of the mean Δ_abs across the observed Δ_rel range and still count as increasing.
        """
    @property
    def fx(self) -> float:
        ...
    @property
    def huber_delta_px(self) -> float:
        ...
    @property
    def max_depth_m(self) -> float:
        ...
    @property
    def min_depth_m(self) -> float:
        ...
    @property
    def min_relative_spread(self) -> float:
        """
        (max − min) / max(|min|, |max|) of the fit pixels' Δ_rel below this: 'rank_deficient'.
        """
    @property
    def min_valid_px(self) -> int:
        ...
    @property
    def robust(self) -> str:
        ...
    @property
    def robust_iterations(self) -> int:
        ...
    @property
    def robust_max_px(self) -> int:
        ...
    @property
    def smoothing_alpha(self) -> float:
        ...
    @property
    def speckle_max_diff_m(self) -> float:
        ...
    @property
    def speckle_max_px(self) -> int:
        ...
class FitReport:
    """
    Outcome of one completion. status: 'ok', 'too_few_pixels', 'rank_deficient', 'singular', 'non_monotonic'; source of the applied coefficients: 'fit', 'linear_fallback', 'last_good', 'none'.
    """
    def __repr__(self) -> str:
        ...
    @property
    def a(self) -> typing.Any:
        """
        Applied a of Δ_abs = a·Δ_rel² + b·Δ_rel + c (smoothed), None without coefficients.
        """
    @property
    def b(self) -> typing.Any:
        ...
    @property
    def c(self) -> typing.Any:
        ...
    @property
    def frame_fit(self) -> typing.Any:
        """
        This frame's own quadratic (a, b, c) before smoothing, None when no fit was possible.
        """
    @property
    def has_coefficients(self) -> bool:
        ...
    @property
    def n_completed(self) -> int:
        """
        Valid (> 0) pixels of the completed map.
        """
    @property
    def n_speckle(self) -> int:
        """
        Stereo pixels removed by the speckle filter.
        """
    @property
    def n_valid(self) -> int:
        """
        Stereo pixels that entered the fit.
        """
    @property
    def rel_max(self) -> float:
        ...
    @property
    def rel_min(self) -> float:
        ...
    @property
    def residual(self) -> typing.Any:
        """
        RMS of Δ_abs − (a·Δ_rel² + b·Δ_rel + c) over the fit pixels (px), None without coefficients.
        """
    @property
    def source(self) -> str:
        ...
    @property
    def status(self) -> str:
        ...
    @property
    def used_last_good(self) -> bool:
        ...
class DepthCompletion:
    """
    Stereo depth + monocular relative disparity → completed depth (seed eqs. Δ_abs, θ*, Δ_com, D_com). Holds the smoothed coefficients across frames.
    """
    def __init__(self, fx: typing.SupportsFloat | typing.SupportsIndex, baseline_m: typing.SupportsFloat | typing.SupportsIndex, settings: typing.Any = None) -> None:
        ...
    def complete(self, stereo_depth: typing.Any, rel_disparity: typing.Any, out: typing.Any = None) -> tuple[numpy.typing.NDArray[numpy.float32], FitReport]:
        """
        Complete one frame: returns (completed depth (H, W) float32 metres, 0 = invalid; FitReport). `out` may be a preallocated (H, W) float32 array to write into.
        """
    def reset(self) -> None:
        """
        Forget the smoothed coefficients.
        """
    @property
    def coefficients(self) -> typing.Any:
        """
        The smoothed (a, b, c), None before the first good fit.
        """
    @property
    def has_coefficients(self) -> bool:
        ...
    @property
    def settings(self) -> DepthCompletionSettings:
        ...
class CollisionSettings:
    """
    High-risk collision point selection settings.
    """
    def __init__(self, grid_cols: typing.SupportsInt | typing.SupportsIndex = 17, grid_rows: typing.SupportsInt | typing.SupportsIndex = 17, cell_px: typing.SupportsInt | typing.SupportsIndex = 0, k: typing.SupportsInt | typing.SupportsIndex = 10, robot_qx_m: typing.SupportsFloat | typing.SupportsIndex = 0.4, robot_qy_m: typing.SupportsFloat | typing.SupportsIndex = 0.2, corridor: str = 'optical_axis', min_speed_mps: typing.SupportsFloat | typing.SupportsIndex = 0.3, min_depth_m: typing.SupportsFloat | typing.SupportsIndex = 0.3, max_depth_m: typing.SupportsFloat | typing.SupportsIndex = 20.0) -> None:
        ...
    @property
    def cell_px(self) -> int:
        ...
    @property
    def corridor(self) -> str:
        ...
    @property
    def grid_cols(self) -> int:
        ...
    @property
    def grid_rows(self) -> int:
        ...
    @property
    def k(self) -> int:
        ...
    @property
    def max_depth_m(self) -> float:
        ...
    @property
    def min_depth_m(self) -> float:
        ...
    @property
    def min_speed_mps(self) -> float:
        ...
    @property
    def robot_qx_m(self) -> float:
        ...
    @property
    def robot_qy_m(self) -> float:
        ...
class ObstaclePoints:
    """
    Up to K high-risk points, smallest TTC (or depth, when hovering) first.
    """
    def __len__(self) -> int:
        ...
    @property
    def corridor(self) -> str:
        """
        Corridor centre used: 'optical_axis' or 'velocity'.
        """
    @property
    def corridor_centre_px(self) -> tuple[float, float]:
        ...
    @property
    def depth_m(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        (n,) depth of each point (m).
        """
    @property
    def mode(self) -> str:
        """
        'ttc', or 'depth' below min_speed_mps.
        """
    @property
    def n(self) -> int:
        ...
    @property
    def n_cells(self) -> int:
        """
        Cells with a threatening pixel.
        """
    @property
    def n_excluded_px(self) -> int:
        """
        Pixels that would have been their cell's minimum, left out as the target or the ground.
        """
    @property
    def n_in_corridor(self) -> int:
        """
        Of those, inside the corridor.
        """
    @property
    def pixels(self) -> numpy.typing.NDArray[numpy.int32]:
        """
        (n, 2) pixel (x, y) of each point.
        """
    @property
    def points_B(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        (n, 3) points in the body frame (m).
        """
    @property
    def points_C(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        (n, 3) points in the camera frame (m).
        """
    @property
    def points_T(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        (n, 3) points in the target frame (m).
        """
    @property
    def ttc_s(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        (n,) time to collision (s); +inf when ranked by depth.
        """
class CollisionPointSelector:
    """
    Collision point selection for one camera; buffers prepared once.
    """
    def __init__(self, intrinsics: nova._core.geometry.PinholeIntrinsics, extrinsics: nova._core.geometry.CameraExtrinsics, settings: CollisionSettings = ...) -> None:
        ...
    def select(self, depth: typing.Any, v_C: typing.Any, q_TB: typing.Any, p_T: typing.Any) -> ObstaclePoints:
        """
        Select the points for one depth map (H, W) m, velocity v_C (3,) m/s, attitude q_TB [w, x, y, z], robot position p_T (3,) m.
        """
    def select_in_scope(self, depth: typing.Any, v_C: typing.Any, q_TB: typing.Any, p_T: typing.Any, path_T: typing.Any = None, path_radius_m: typing.SupportsFloat | typing.SupportsIndex = 0.0, exclude_radius_m: typing.SupportsFloat | typing.SupportsIndex = 0.0, min_z_T: typing.Any = None, exclude_box: typing.Any = None, min_z_per_depth2: typing.SupportsFloat | typing.SupportsIndex = 0.0) -> ObstaclePoints:
        """
        select() with what is known beside the image (all in T at the frame's time): path_T (N, 3) m, the planned path through the static world, whose path_radius_m tube is the corridor when the settings' corridor is 'plan'; pixels within exclude_radius_m of T's origin (the target) and at or below min_z_T (the ground; None: no ground; raised per pixel by min_z_per_depth2 × D² |r_z|, D its depth and r_z its ray's vertical component in T per metre of depth), and those inside exclude_box (x0, y0, x1, y1) px (the target's box) within 2 exclude_radius_m of T's origin, are left out before the cell minima and the top-K.
        """
    @property
    def grid_cols(self) -> int:
        ...
    @property
    def grid_rows(self) -> int:
        ...
    @property
    def settings(self) -> CollisionSettings:
        ...
def center_pixel_depth(depth: typing.Any, box: typing.Any, min_depth_m: typing.SupportsFloat | typing.SupportsIndex = 0.3, max_depth_m: typing.SupportsFloat | typing.SupportsIndex = 20.0) -> HistogramDepth:
    """
    Baseline: the depth of the pixel (floor(cx), floor(cy)) at the box centre.
    """
def collision_points(depth: typing.Any, v_C: typing.Any, intrinsics: nova._core.geometry.PinholeIntrinsics, extrinsics: nova._core.geometry.CameraExtrinsics, q_TB: typing.Any, p_T: typing.Any, settings: typing.Any = None) -> ObstaclePoints:
    """
    High-risk collision points (seed: TTC T = D / (v_C · R), 17×17 grid minima, corridor filter, top-K), back-projected to C, B and T.
    """
def histogram_depth(depth: typing.Any, box: typing.Any, bin_m: typing.SupportsFloat | typing.SupportsIndex = 0.15, min_depth_m: typing.SupportsFloat | typing.SupportsIndex = 0.3, max_depth_m: typing.SupportsFloat | typing.SupportsIndex = 20.0, estimate: str = 'bin_mean') -> HistogramDepth:
    """
    Histogram-mode target depth (seed: histogram-based mode filtering). depth: (H, W) metres (0, negative, NaN, inf are invalid); box: (cx, cy, w, h) px, clipped to the image. estimate: 'bin_mean' (mean of the modal bin's samples) or 'bin_centre'.
    """
def mean_depth(depth: typing.Any, box: typing.Any, min_depth_m: typing.SupportsFloat | typing.SupportsIndex = 0.3, max_depth_m: typing.SupportsFloat | typing.SupportsIndex = 20.0) -> HistogramDepth:
    """
    Baseline: the mean of the valid depths inside the box.
    """
def speckle_labels(depth: typing.Any, max_px: typing.SupportsInt | typing.SupportsIndex = 40, max_diff_m: typing.SupportsFloat | typing.SupportsIndex = 0.3, min_depth_m: typing.SupportsFloat | typing.SupportsIndex = 0.3, max_depth_m: typing.SupportsFloat | typing.SupportsIndex = 20.0) -> tuple[numpy.typing.NDArray[numpy.uint8], int]:
    """
    Speckle filter labels (H, W) uint8: 1 invalid, 2 kept, 3 removed speckle; and the number removed.
    """
