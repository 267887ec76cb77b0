"""
Simulator geometry: analytic ray casting and exact clearance.
"""
from __future__ import annotations
import numpy
import numpy.typing
import typing
__all__: list[str] = ['Scene', 'stereo_apply', 'upsample_into']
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
