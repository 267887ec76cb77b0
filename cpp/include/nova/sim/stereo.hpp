#pragma once
/// D455-like stereo depth model on a (strided) true-depth image — the kernel of
/// python/nova/sim/world/stereo.py (StereoModel.apply), which draws the noise fields and stays the reference.
/// All arithmetic is float32, in the same order as the numpy reference, so both give the same bits.

#include <cstdint>

namespace nova {
namespace sim {

struct StereoSettings {
  float fx = 325.2f;                 ///< px
  float fb = 30.894f;                ///< f_x·B (px·m), rounded once from double
  float noise_gain = 0.0025895f;     ///< σ_d / (f_x B) (1/m): σ_z = z² · noise_gain, rounded once from double
  float z_min = 0.3f, z_max = 20.0f; ///< valid range (m)
  float hole_base = 0.25f, hole_per_m = 0.04f, hole_max = 0.9f;  ///< low-texture hole fraction min(b + k z, max)
  float thin_min_px = 5.0f;          ///< thin structures narrower than this on the image are not matched
  int shadow_max_px = 12;            ///< widest occlusion shadow (px of the full image)
};

/// One image of h × w pixels (row-major, contiguous) sampled every `stride` pixels. z_true: m, +inf = nothing;
/// normal: N(0, 1) field; blob: U(0, 1) blob field (both h × w, any row stride `field_row_stride` elements,
/// column stride `field_col_stride`); low_texture, thin_m (m, 0 = not thin) per pixel. Writes out (0 = invalid).
/// Pixel j is in an occlusion shadow when some k ∈ [1, K] (K = max(shadow_max_px / stride, 1), ≤ w − 1) has
/// d_{j+k} − d_j ≥ k·stride + 1 (disparity d = f_x B / z px).
struct StereoImage {
  int h = 0, w = 0, stride = 1;
  const float* z_true = nullptr;
  const std::uint8_t* low_texture = nullptr;
  const float* thin_m = nullptr;
  const float* normal = nullptr;
  const float* blob = nullptr;
  long field_row_stride = 0, field_col_stride = 1;
  float* out = nullptr;
  float* disparity = nullptr;  ///< h × w scratch (px)
};

/// Throws std::invalid_argument for a non-positive size or stride or a null buffer.
void apply_stereo(const StereoSettings& s, const StereoImage& img);

/// Per-pixel noise on a depth map upsampled from a coarse grid (the fast mode casts one ray per block, so its
/// stereo noise would otherwise be one draw per block, which block averaging cannot reduce). For each pixel with
/// out > 0: out = z + z² · noise_gain · normal, or 0 outside [z_min, z_max]; out == 0 stays 0 (the coarse model's
/// holes). z_true, out: h × w contiguous; normal: h × w with the given row / column strides (elements).
/// Throws std::invalid_argument for a non-positive size or a null buffer.
void add_pixel_noise(const StereoSettings& s, int h, int w, const float* z_true, const float* normal,
                     long normal_row_stride, long normal_col_stride, float* out);

}  // namespace sim
}  // namespace nova
