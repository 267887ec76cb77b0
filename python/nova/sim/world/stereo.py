"""RealSense D455-like stereo depth model applied to a true depth image.

σ_z = z² · σ_d / (f_x · B) (disparity noise σ_d px, baseline B); invalid (0) outside [z_min, z_max]; holes on
low-texture surfaces (more with range), on thin structures narrower than a few pixels, and in the occlusion
shadow left of foreground objects (background pixels the right imager cannot see).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from nova._core import sim as _native

__all__ = ["StereoModel", "StereoSettings"]


@dataclass(frozen=True)
class StereoSettings:
    sigma_disparity_px: float = 0.08  # sub-pixel matching noise (D455: ≤ 2 % at 4 m ⇒ σ_d ≲ 0.2 px)
    low_texture_hole_base: float = 0.25  # hole fraction on a low-texture surface at 0 m …
    low_texture_hole_per_m: float = 0.04  # … growing per metre of range (the projector pattern fades)
    low_texture_hole_max: float = 0.9
    thin_min_px: float = 5.0  # a thin structure narrower than this on the image is not matched
    shadow_max_px: int = 12  # widest occlusion shadow modelled (px)
    bank: int = 6  # pre-drawn noise fields (so a frame does not draw 300 k normals)
    pad: int = 64


class StereoModel:
    """Applies the stereo model to full-resolution images or to a strided grid of them."""

    def __init__(self, fx: float, baseline_m: float, z_min: float, z_max: float, height: int, width: int,
                 seed: int = 0, settings: StereoSettings = StereoSettings()) -> None:
        self.fx, self.B, self.z_min, self.z_max = float(fx), float(baseline_m), float(z_min), float(z_max)
        self.s = settings
        rng = np.random.default_rng([seed, 77])
        H, W = height + settings.pad, width + settings.pad
        self._normal = rng.standard_normal((settings.bank, H, W)).astype(np.float32)
        # Blobby uniform field for holes: coarse noise, bilinearly upsampled 8×, mapped to U(0, 1).
        coarse = rng.standard_normal((settings.bank, H // 8 + 2, W // 8 + 2))
        yy = np.arange(H) / 8.0
        xx = np.arange(W) / 8.0
        y0 = yy.astype(int)
        x0 = xx.astype(int)
        fy_ = (yy - y0)[None, :, None]
        fx_ = (xx - x0)[None, None, :]
        c00 = coarse[:, y0][:, :, x0]
        c01 = coarse[:, y0][:, :, x0 + 1]
        c10 = coarse[:, y0 + 1][:, :, x0]
        c11 = coarse[:, y0 + 1][:, :, x0 + 1]
        g = (c00 * (1 - fy_) * (1 - fx_) + c01 * (1 - fy_) * fx_ + c10 * fy_ * (1 - fx_) + c11 * fy_ * fx_)
        g /= g.std()
        self._blob = (0.5 * (1.0 + np.tanh(0.7978845608 * (g + 0.044715 * g ** 3)))).astype(np.float32)
        self._rng = np.random.default_rng([seed, 78])
        self._native = True  # False: the numpy reference below (same noise fields, same float32 arithmetic)

    def _fields(self, y0: int, x0: int, h: int, w: int, stride: int):
        k = int(self._rng.integers(self.s.bank))
        oy, ox = self._rng.integers(0, self.s.pad - 32, 2)  # 32 px spare for a grid overhanging the image
        sl = (k, slice(oy + y0, oy + y0 + h * stride, stride), slice(ox + x0, ox + x0 + w * stride, stride))
        return self._normal[sl], self._blob[sl]

    def pixel_noise(self, meas: np.ndarray, z_true: np.ndarray) -> np.ndarray:
        """Per-pixel noise, in place, on a full-resolution map `meas` upsampled from a coarse grid: every valid
        pixel (> 0) becomes z + z² σ_d/(f_x B) n with its own draw n (0 outside [z_min, z_max]); holes stay holes.
        The fast mode casts one ray per block: without this its noise would be one draw per block, which the
        depth odometry's block averages cannot reduce (docs/simulation-world.md)."""
        h, w = meas.shape
        n, _ = self._fields(0, 0, h, w, 1)
        if self._native:
            _native.pixel_noise_into(meas, z_true, n, self.fx, self.B, self.z_min, self.z_max,
                                     self.s.sigma_disparity_px)
            return meas
        z = np.where(np.isfinite(z_true), z_true, 0.0).astype(np.float32)
        o = z + z * z * np.float32(self.s.sigma_disparity_px / (self.fx * self.B)) * n
        ok = (meas > 0) & np.isfinite(z_true) & (o >= self.z_min) & (o <= self.z_max)
        meas[...] = np.where(ok, o, np.float32(0.0))
        return meas

    def apply(self, z_true: np.ndarray, low_texture: np.ndarray, thin_m: np.ndarray, *, stride: int = 1,
              y0: int = 0, x0: int = 0) -> np.ndarray:
        """Stereo depth (float32, 0 = invalid) of the true depth image `z_true` (inf = nothing).

        low_texture (bool) and thin_m (width in m of a thin structure, 0 = not thin) per pixel; `stride` is the
        pixel spacing of the grid (for the fast mode), (y0, x0) its top-left pixel in the full image.
        """
        h, w = z_true.shape
        n, u = self._fields(y0, x0, h, w, stride)
        st = self.s
        if self._native:
            return _native.stereo_apply(z_true, low_texture, thin_m, n, u, stride, self.fx, self.B, self.z_min,
                                        self.z_max, st.sigma_disparity_px, st.low_texture_hole_base,
                                        st.low_texture_hole_per_m, st.low_texture_hole_max, st.thin_min_px,
                                        st.shadow_max_px)
        z = z_true.astype(np.float32, copy=True)
        finite = np.isfinite(z)
        z[~finite] = 0.0
        fb = self.fx * self.B
        z2 = z * z
        out = z + z2 * np.float32(self.s.sigma_disparity_px / fb) * n
        bad = ~finite | (z < self.z_min) | (z > self.z_max) | (out < self.z_min) | (out > self.z_max)
        if low_texture.any():
            p = np.minimum(self.s.low_texture_hole_base + self.s.low_texture_hole_per_m * z,
                           self.s.low_texture_hole_max)
            bad |= low_texture & (u < p)
        if thin_m.any():
            with np.errstate(divide="ignore", invalid="ignore"):
                bad |= (thin_m > 0) & (self.fx * thin_m < self.s.thin_min_px * z)
        # Occlusion shadow: pixel j is hidden from the right imager if a pixel k > j has d_k − d_j ≥ (k − j).
        with np.errstate(divide="ignore"):
            d = np.where(finite & (z > 0), fb / np.maximum(z, 1e-3), 0.0).astype(np.float32)
        K = min(max(self.s.shadow_max_px // stride, 1), w - 1)
        if K >= 1:
            # Only pixels up to K left of a disparity jump (> 1 px between neighbours) can be in a shadow.
            jump = (d[:, 1:] - d[:, :-1]) > 1.0
            cs = np.zeros((h, w + K), np.int32)
            np.cumsum(jump, axis=1, out=cs[:, 1:w])
            cs[:, w:] = cs[:, w - 1:w]
            cand = (cs[:, K:K + w] - cs[:, :w]) > 0
            rr, cc = np.nonzero(cand)
            if rr.size:
                d0 = d[rr, cc]
                occ = np.zeros(rr.shape, bool)
                for k in range(1, K + 1):
                    ck = np.minimum(cc + k, w - 1)
                    occ |= (d[rr, ck] - d0) >= k * stride + 1.0
                bad[rr[occ], cc[occ]] = True
        out[bad] = 0.0
        return out
