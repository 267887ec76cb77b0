#pragma once
/// Nearest-neighbour upsampling of a strided sample grid back to pixels (the fast mode's coarse grid and large
/// agent windows): dst(r, c) = src(r / s, c / s) for the H × W destination (src must cover ⌈H/s⌉ × ⌈W/s⌉).

#include <algorithm>
#include <cstring>
#include <stdexcept>
#include <string>

namespace nova {
namespace sim {

/// Row strides in elements; columns are contiguous in both. Throws std::invalid_argument when src is too small.
template <typename T>
void upsample_nearest(const T* src, long h, long w, long src_row_stride, T* dst, long H, long W, long dst_row_stride,
                      int s) {
  if (s < 1 || H < 0 || W < 0 || (H + s - 1) / s > h || (W + s - 1) / s > w) {
    throw std::invalid_argument("upsample: a " + std::to_string(h) + " x " + std::to_string(w) +
                                " grid at stride " + std::to_string(s) + " cannot fill " + std::to_string(H) + " x " +
                                std::to_string(W));
  }
  for (long r = 0; r < H; ++r) {
    T* out = dst + r * dst_row_stride;
    if (r % s != 0) {  // same source row as the one above
      std::memcpy(out, out - dst_row_stride, static_cast<std::size_t>(W) * sizeof(T));
      continue;
    }
    const T* in = src + (r / s) * src_row_stride;
    for (long c0 = 0, k = 0; c0 < W; c0 += s, ++k) std::fill(out + c0, out + std::min(W, c0 + s), in[k]);
  }
}

}  // namespace sim
}  // namespace nova
