#include "nova/perception/speckle_filter.hpp"

#include <cmath>
#include <stdexcept>
#include <string>

namespace nova {
namespace perception {

namespace {
constexpr std::uint8_t kUnvisited = 0;
constexpr std::uint8_t kInFill = 4;
}  // namespace

void SpeckleSettings::validate() const {
  if (max_px < 0) throw std::invalid_argument("speckle max_px must be >= 0, got " + std::to_string(max_px));
  if (!(std::isfinite(max_diff_m) && max_diff_m > 0.0)) {
    throw std::invalid_argument("speckle max_diff_m must be finite and > 0 m, got " + std::to_string(max_diff_m));
  }
}

SpeckleFilter::SpeckleFilter(const SpeckleSettings& settings) : settings_(settings) { settings_.validate(); }

int SpeckleFilter::apply(const ImageView& depth, double min_depth_m, double max_depth_m) {
  const std::ptrdiff_t n = depth.size();
  if (static_cast<std::ptrdiff_t>(labels_.size()) != n) {
    labels_.resize(n);
    fill_.resize(n);
  }
  const float* d = depth.data;
  std::uint8_t* lab = labels_.data();
  const std::uint8_t unfiltered = settings_.max_px == 0 ? std::uint8_t{kKept} : kUnvisited;
  for (std::ptrdiff_t i = 0; i < n; ++i) lab[i] = depth_in_range(d[i], min_depth_m, max_depth_m) ? unfiltered : std::uint8_t{kInvalid};
  if (settings_.max_px == 0) return 0;

  const int W = depth.width, H = depth.height;
  const double thr = settings_.max_diff_m;
  const std::int32_t max_px = settings_.max_px;
  std::int32_t* fill = fill_.data();
  int removed = 0;
  for (std::ptrdiff_t start = 0; start < n; ++start) {
    if (lab[start] != kUnvisited) continue;
    // Breadth-first fill; stops as soon as the blob is known to be large (too many pixels, or it touches a blob
    // already kept), so each pixel is expanded at most once over the whole image.
    std::int32_t head = 0, tail = 0;
    fill[tail++] = static_cast<std::int32_t>(start);
    lab[start] = kInFill;
    bool big = false;
    while (head < tail && !big) {
      const std::int32_t p = fill[head++];
      const int y = p / W, x = p - y * W;
      const double dp = d[p];
      std::int32_t nb[4];
      int m = 0;
      if (x > 0) nb[m++] = p - 1;
      if (x + 1 < W) nb[m++] = p + 1;
      if (y > 0) nb[m++] = p - W;
      if (y + 1 < H) nb[m++] = p + W;
      for (int k = 0; k < m; ++k) {
        const std::int32_t q = nb[k];
        const std::uint8_t lq = lab[q];
        if (lq != kUnvisited && lq != kKept) continue;
        if (!(std::fabs(dp - static_cast<double>(d[q])) <= thr)) continue;
        if (lq == kKept) {
          big = true;
          break;
        }
        lab[q] = kInFill;
        fill[tail++] = q;
      }
      if (tail > max_px) big = true;
    }
    const std::uint8_t mark = big ? kKept : kSpeckle;
    for (std::int32_t k = 0; k < tail; ++k) lab[fill[k]] = mark;
    if (!big) removed += tail;
  }
  return removed;
}

}  // namespace perception
}  // namespace nova
