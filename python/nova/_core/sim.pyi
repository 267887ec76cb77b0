"""
Simulator geometry: analytic ray casting and exact clearance.
"""
from __future__ import annotations
import numpy
import numpy.typing
import typing
__all__: list[str] = ['Scene', 'VehicleKernel', 'compose_relative_disparity', 'decode_render', 'disparity_runs', 'label_boxes', 'pixel_noise_into', 'stereo_apply', 'upsample_into']
class Scene:
    """
    Vertical cylinders (kind 0: radius half[0], half-height half[2]) and yaw-rotated boxes (kind 1)
    in the world frame W (z up, ground z = 0), with an exact uniform-grid clearance index.
    """
    def __init__(self, kind: typing.Any, centre: typing.Any, half: typing.Any, yaw: typing.Any, cell_m: typing.SupportsFloat | typing.SupportsIndex = 8.0, margin_m: typing.SupportsFloat | typing.SupportsIndex = 8.0) -> None:
        """
        kind (N,) 0/1, centre (N, 3) m, half (N, 3) m (> 0), yaw (N,) rad; clearance grid cell and margin (m).
        """
    def __len__(self) -> int:
        ...
    def cast(self, p_WC: typing.Any, R_WC: typing.Any, fx: typing.SupportsFloat | typing.SupportsIndex, fy: typing.SupportsFloat | typing.SupportsIndex, cx: typing.SupportsFloat | typing.SupportsIndex, cy: typing.SupportsFloat | typing.SupportsIndex, xs: typing.Any, ys: typing.Any, idx: typing.Any, rects: typing.Any, mask: typing.Any = None, ground: bool = True, t_min: typing.SupportsFloat | typing.SupportsIndex = 0.05) -> tuple:
        """
        Ray-cast the pixel grid (xs (nx,), ys (ny,) ascending pixel centres) from the camera pose p_WC, R_WC
        (optical frame). Candidate idx[k] is tested on the pixels inside rects[k] = [u0, u1, v0, v1] (and in
        mask (ny*nx,) bool if given); ground: the plane z = 0 is a surface. Returns (depth (ny, nx) float64 z-depth
        m, +inf = nothing; hit (ny, nx) int32 scene index, -1 = ground or nothing).
        """
    def clearance(self, p_W: typing.Any) -> float:
        """
        Distance (m) from p_W to the nearest surface, negative inside (+inf: empty scene).
        """
    def distance(self, p_W: typing.Any) -> numpy.typing.NDArray[numpy.float64]:
        """
        Signed distance (m) from p_W to every primitive's surface, (N,).
        """
    def visible(self, p_WC: typing.Any, R_WC: typing.Any, fx: typing.SupportsFloat | typing.SupportsIndex, fy: typing.SupportsFloat | typing.SupportsIndex, cx: typing.SupportsFloat | typing.SupportsIndex, cy: typing.SupportsFloat | typing.SupportsIndex, width: typing.SupportsInt | typing.SupportsIndex, height: typing.SupportsInt | typing.SupportsIndex, radius_m: typing.SupportsFloat | typing.SupportsIndex = 45.0, z_near: typing.SupportsFloat | typing.SupportsIndex = 0.05) -> tuple[numpy.typing.NDArray[numpy.int64], numpy.typing.NDArray[numpy.float64], numpy.typing.NDArray[numpy.float64]]:
        """
        Primitives that may be visible from the camera p_WC, R_WC: footprint within radius_m (m) and bounding
        corners on the width x height image (near-plane clipped). Returns (idx (P,) int64 ascending, rects (P, 4)
        [u0, u1, v0, v1] px clipped to [-2, max(W, H) + 2], dist (P,) m horizontal distance to the footprint).
        """
class VehicleKernel:
    """
    The simulated vehicle's plant + PX4-like rate loop in C++ (the kernel of
    nova.sim.vehicle.Plant.advance; Plant.step and InnerLoop.motor_commands are the reference,
    bit-identical).
    """
    state_size: typing.ClassVar[int] = 27
    def __init__(self, mass_kg: typing.SupportsFloat | typing.SupportsIndex, inertia: typing.Any, mixer: typing.Any, mixer_inverse: typing.Any, rotor_drag: typing.Any, wind_mean: typing.Any, motor_tau_s: typing.SupportsFloat | typing.SupportsIndex, gust_std: typing.SupportsFloat | typing.SupportsIndex, gust_tau_s: typing.SupportsFloat | typing.SupportsIndex, ground_z: typing.SupportsFloat | typing.SupportsIndex, u_min: typing.SupportsFloat | typing.SupportsIndex, u_max: typing.SupportsFloat | typing.SupportsIndex, rate_kp: typing.Any, rate_ki: typing.Any, rate_max: typing.Any, integrator_limit: typing.SupportsFloat | typing.SupportsIndex) -> None:
        """
        True mass (kg), diagonal inertia (3,) kg m^2, mixer A (4, 4) and the rate loop's nominal inverse (4, 4),
        rotor drag (3,) 1/s, mean wind (3,) m/s in W, motor lag (s), OU gust std (m/s) and time constant (s),
        ground height (m), motor range, rate-loop gains (3,), rate limits (3,) rad/s, integrator clamp (rad).
        """
    def advance(self, state: typing.Any, n: typing.SupportsInt | typing.SupportsIndex, dt: typing.SupportsFloat | typing.SupportsIndex, thrust_N: typing.SupportsFloat | typing.SupportsIndex, body_rates: typing.Any, armed: bool, noise: typing.Any = None) -> None:
        """
        Advance state (27,) float64 in place by n ticks of dt (s) with the command held. Layout: p_W (3), v_W
        (3), q_WB (4), w_B (3), u (4), a_W (3), gust_W (3), rate-loop integral (3), on_ground (0/1). noise:
        (>= n, 3) standard normals, one row per tick (required when gust_std > 0).
        """
def compose_relative_disparity(p_runs: typing.Any, run_start: typing.Any, gain: typing.Any, noise: typing.Any, scale: typing.SupportsFloat | typing.SupportsIndex, noise_gain: typing.SupportsFloat | typing.SupportsIndex, offset: typing.SupportsFloat | typing.SupportsIndex) -> numpy.typing.NDArray[numpy.float32]:
    """
    SIMULATED mono-depth pass 2: r = max(scale * p * gain + noise_gain * noise * 0.2 + offset, 0) (float32,
    (H, W)) with p = p_runs[j] on run j's pixels (run_start from disparity_runs). The kernel of
    nova.depth.SimulatedRelativeDisparity, bit-identical to its numpy reference.
    """
def decode_render(id_rgb: typing.Any, depth_buffer: typing.Any, segid_table: typing.Any, geom_label: typing.Any, geom_prim: typing.Any, low_texture: typing.Any, thin_m: typing.Any, geom_objtype: typing.SupportsInt | typing.SupportsIndex, c_coef: typing.SupportsFloat | typing.SupportsIndex, d_coef: typing.SupportsFloat | typing.SupportsIndex, far_thr: typing.SupportsFloat | typing.SupportsIndex) -> tuple:
    """
    Decode one MuJoCo segmentation-flag render read with mjr_readPixels (id colours (H, W, 3) uint8, depth
    buffer (H, W) float32, bottom row first) into (z (H, W) float32 m, +inf = nothing or far; seg int32 labels;
    low_texture bool; thin_m float32), top row first: depth = d / (buffer + c) in double, seg id = r + 256 g +
    65536 b -> (objid, objtype) by segid_table (K, 2), model geom -> geom_label / geom_prim (ngeom + 1,), obstacle
    -> low_texture / thin_m (P,). Same bits as mujoco.Renderer's depth and segmentation passes + numpy.
    """
def disparity_runs(depth_m: typing.Any, d_out: typing.Any = None, start_out: typing.Any = None) -> tuple:
    """
    SIMULATED mono-depth pass 1: d = 1 / max(z, 1e-3) (float32) where depth_m (H, W) is finite and > 0, else 0,
    run-length compacted in row-major order. Returns (d_runs (K,) float32, run_start (K,) int32 first pixel),
    views into d_out / start_out (scratch of >= H*W entries, reused across frames) when given.
    """
def label_boxes(seg: typing.Any) -> tuple:
    """
    Per-label pixel count (K,) int64 and bounding box (K, 4) int64 [x0, x1, y0, y1] (half-open px, zeros when
    absent) of an (H, W) int32 segmentation (labels >= 0; any row stride), K = max label + 1, in one pass.
    """
def pixel_noise_into(out: typing.Any, z_true: typing.Any, normal: typing.Any, fx: typing.SupportsFloat | typing.SupportsIndex, baseline_m: typing.SupportsFloat | typing.SupportsIndex, z_min: typing.SupportsFloat | typing.SupportsIndex, z_max: typing.SupportsFloat | typing.SupportsIndex, sigma_disparity_px: typing.SupportsFloat | typing.SupportsIndex) -> None:
    """
    Per-pixel stereo noise in place on a depth map upsampled from a coarse grid: every out > 0 becomes
    z_true + z_true^2 sigma_d/(fx B) * normal, or 0 outside [z_min, z_max]; out == 0 (a hole) stays 0.
    out: C-contiguous float32 (H, W); z_true, normal: (H, W) (normal may be a strided view).
    """
def stereo_apply(z_true: typing.Any, low_texture: typing.Any, thin_m: typing.Any, normal: typing.Any, blob: typing.Any, stride: typing.SupportsInt | typing.SupportsIndex, fx: typing.SupportsFloat | typing.SupportsIndex, baseline_m: typing.SupportsFloat | typing.SupportsIndex, z_min: typing.SupportsFloat | typing.SupportsIndex, z_max: typing.SupportsFloat | typing.SupportsIndex, sigma_disparity_px: typing.SupportsFloat | typing.SupportsIndex, hole_base: typing.SupportsFloat | typing.SupportsIndex, hole_per_m: typing.SupportsFloat | typing.SupportsIndex, hole_max: typing.SupportsFloat | typing.SupportsIndex, thin_min_px: typing.SupportsFloat | typing.SupportsIndex, shadow_max_px: typing.SupportsInt | typing.SupportsIndex) -> numpy.typing.NDArray[numpy.float32]:
    """
    D455-like stereo depth (float32 (h, w), 0 = invalid) of the true depth z_true (h, w) m (inf = nothing),
    sampled every `stride` px: noise z + z^2 sigma_d/(fx B) * normal, holes where low_texture and
    blob < min(hole_base + hole_per_m z, hole_max), thin_m (m) narrower than thin_min_px on the image,
    outside [z_min, z_max], and in the occlusion shadow (d_{j+k} - d_j >= k stride + 1, k <= shadow_max_px /
    stride). normal, blob: (h, w) pre-drawn fields. The kernel of nova.sim.world.stereo.StereoModel.apply.
    """
def upsample_into(src: typing.Any, dst: typing.Any, stride: typing.SupportsInt | typing.SupportsIndex) -> None:
    """
    Nearest-neighbour upsampling in place: dst[r, c] = src[r // stride, c // stride] (float32, float64 or
    int32; dst may be a row slice of a larger C-contiguous array; src must cover ceil(H/stride) x
    ceil(W/stride)).
    """
