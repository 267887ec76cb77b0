#include "nova/sim/labels.hpp"

#include <algorithm>
#include <stdexcept>
#include <string>

namespace nova {
namespace sim {

void label_boxes(const std::int32_t* seg, long h, long w, long row_stride, LabelBoxes& out) {
  std::int32_t kmax = 0, kmin = 0;
  for (long r = 0; r < h; ++r) {
    const std::int32_t* row = seg + r * row_stride;
    for (long c = 0; c < w; ++c) {  // branch-free: vectorises
      kmax = std::max(kmax, row[c]);
      kmin = std::min(kmin, row[c]);
    }
  }
  if (kmin < 0) throw std::invalid_argument("segmentation label " + std::to_string(kmin) + " is negative");
  const std::size_t K = static_cast<std::size_t>(kmax) + 1;
  out.count.assign(K, 0);
  out.box.assign(4 * K, 0);
  std::vector<long> x0(K, w), x1(K, -1), y0(K, h), y1(K, -1);
  for (long r = 0; r < h; ++r) {
    const std::int32_t* row = seg + r * row_stride;
    long c = 0;
    while (c < w) {
      // Runs of one label along the row: one update per run.
      const std::int32_t l = row[c];
      long e = c + 1;
      while (e < w && row[e] == l) ++e;
      const std::size_t k = static_cast<std::size_t>(l);
      out.count[k] += e - c;
      x0[k] = std::min(x0[k], c);
      x1[k] = std::max(x1[k], e - 1);
      y0[k] = std::min(y0[k], r);
      y1[k] = std::max(y1[k], r);
      c = e;
    }
  }
  for (std::size_t k = 0; k < K; ++k) {
    if (out.count[k] == 0) continue;
    out.box[4 * k + 0] = x0[k];
    out.box[4 * k + 1] = x1[k] + 1;
    out.box[4 * k + 2] = y0[k];
    out.box[4 * k + 3] = y1[k] + 1;
  }
}

}  // namespace sim
}  // namespace nova
