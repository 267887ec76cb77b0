#include "nova/sim/stereo.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace nova {
namespace sim {

void apply_stereo(const StereoSettings& s, const StereoImage& im) {
  if (im.h <= 0 || im.w <= 0 || im.stride <= 0) throw std::invalid_argument("stereo image needs h, w, stride > 0");
  if (!im.z_true || !im.low_texture || !im.thin_m || !im.normal || !im.blob || !im.out || !im.disparity) {
    throw std::invalid_argument("stereo image has a null buffer");
  }
  const float fb = s.fb;
  const float k_noise = s.noise_gain;
  const int w = im.w;
  for (int r = 0; r < im.h; ++r) {
    const float* nrow = im.normal + r * im.field_row_stride;
    const float* urow = im.blob + r * im.field_row_stride;
    for (int c = 0; c < w; ++c) {
      const long i = static_cast<long>(r) * w + c;
      const float zt = im.z_true[i];
      const bool finite = std::isfinite(zt);
      const float z = finite ? zt : 0.0f;
      const float n = nrow[c * im.field_col_stride];
      const float o = z + z * z * k_noise * n;
      bool bad = !finite || z < s.z_min || z > s.z_max || o < s.z_min || o > s.z_max;
      if (im.low_texture[i]) {
        const float p = std::min(s.hole_base + s.hole_per_m * z, s.hole_max);
        bad = bad || urow[c * im.field_col_stride] < p;
      }
      const float th = im.thin_m[i];
      if (th > 0.0f && s.fx * th < s.thin_min_px * z) bad = true;
      im.disparity[i] = (finite && z > 0.0f) ? fb / std::max(z, 1e-3f) : 0.0f;
      im.out[i] = bad ? 0.0f : o;
    }
  }
  const int K = std::min(std::max(s.shadow_max_px / im.stride, 1), w - 1);
  if (K < 1) return;
  for (int r = 0; r < im.h; ++r) {
    const float* d = im.disparity + static_cast<long>(r) * w;
    float* out = im.out + static_cast<long>(r) * w;
    // Only pixels up to K left of a disparity jump (> 1 px between neighbours) can be in a shadow.
    int next_jump = w;  // smallest m ≥ j with d[m+1] − d[m] > 1
    for (int j = w - 2; j >= 0; --j) {
      if (d[j + 1] - d[j] > 1.0f) next_jump = j;
      if (next_jump - j >= K) continue;
      const int kmax = std::min(K, w - 1 - j);
      for (int k = 1; k <= kmax; ++k) {
        if (d[j + k] - d[j] >= static_cast<float>(k * im.stride) + 1.0f) {
          out[j] = 0.0f;
          break;
        }
      }
    }
  }
}

void add_pixel_noise(const StereoSettings& s, int h, int w, const float* z_true, const float* normal,
                     long normal_row_stride, long normal_col_stride, float* out) {
  if (h <= 0 || w <= 0) throw std::invalid_argument("pixel noise needs h, w > 0");
  if (!z_true || !normal || !out) throw std::invalid_argument("pixel noise has a null buffer");
  const float k_noise = s.noise_gain;
  for (int r = 0; r < h; ++r) {
    const float* nrow = normal + r * normal_row_stride;
    const float* zrow = z_true + static_cast<long>(r) * w;
    float* orow = out + static_cast<long>(r) * w;
    for (int c = 0; c < w; ++c) {
      if (!(orow[c] > 0.0f)) continue;
      const float z = zrow[c];
      const float o = z + z * z * k_noise * nrow[c * normal_col_stride];
      orow[c] = (std::isfinite(z) && o >= s.z_min && o <= s.z_max) ? o : 0.0f;
    }
  }
}

}  // namespace sim
}  // namespace nova
