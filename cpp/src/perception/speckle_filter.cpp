#include "nova/perception/speckle_filter.hpp"

#include <cmath>
#include <stdexcept>
#include <string>

namespace nova {
namespace perception {

void SpeckleSettings::validate() const {
  if (max_px < 0) throw std::invalid_argument("speckle max_px must be >= 0, got " + std::to_string(max_px));
  if (!(std::isfinite(max_diff_m) && max_diff_m > 0.0)) {
    throw std::invalid_argument("speckle max_diff_m must be finite and > 0 m, got " + std::to_string(max_diff_m));
  }
}

SpeckleFilter::SpeckleFilter(const SpeckleSettings& settings) : settings_(settings) { settings_.validate(); }

std::int32_t SpeckleFilter::find(std::int32_t a) {
  std::int32_t* parent = parent_.data();
  while (parent[a] != a) {
    parent[a] = parent[parent[a]];  // path halving keeps parent ≤ label
    a = parent[a];
  }
  return a;
}

void SpeckleFilter::size_buffers(std::ptrdiff_t n) {
  if (n_ != n) {
    labels_.resize(n);
    parent_.resize(n);
    count_.resize(n);
    keep_.resize(n + 1);
    n_ = n;
  }
}

std::int32_t SpeckleFilter::label_pixels(const ImageView& depth, double min_depth_m, double max_depth_m) {
  const int W = depth.width, H = depth.height;
  std::int32_t* L = labels_.data();
  const double thr = settings_.max_diff_m;
  std::int32_t* parent = parent_.data();
  std::int32_t* count = count_.data();
  std::int32_t next = 0;
  std::int32_t last_a = -1, last_b = -1;  // last union, often repeated along a run
  for (int y = 0; y < H; ++y) {
    const float* row = depth.row(y);
    const float* up = y > 0 ? depth.row(y - 1) : nullptr;
    std::int32_t* Lr = L + static_cast<std::ptrdiff_t>(y) * W;
    const std::int32_t* Lu = y > 0 ? Lr - W : nullptr;
    double d_left = 0.0;
    std::int32_t l_left = -1;
    for (int x = 0; x < W; ++x) {
      const float df = row[x];
      if (!depth_in_range(df, min_depth_m, max_depth_m)) {
        Lr[x] = -1;
        l_left = -1;
        continue;
      }
      const double d = df;
      std::int32_t l = (l_left >= 0 && std::fabs(d - d_left) <= thr) ? l_left : -1;
      // Joined to the left pixel, whose label the pixel above carries too: the up test could only join a label
      // with itself (the common case inside a blob), so it is skipped.
      if (up != nullptr && !(l >= 0 && Lu[x] == l)) {
        const std::int32_t lu = Lu[x];
        if (lu >= 0 && std::fabs(d - static_cast<double>(up[x])) <= thr) {
          if (l < 0) {
            l = lu;
          } else if (l != lu && !(l == last_a && lu == last_b)) {
            last_a = l;
            last_b = lu;
            const std::int32_t ra = find(l), rb = find(lu);
            if (ra < rb) parent[rb] = ra;
            else if (rb < ra) parent[ra] = rb;
          }
        }
      }
      if (l < 0) {
        l = next++;
        parent[l] = l;
        count[l] = 0;
      }
      ++count[l];
      Lr[x] = l;
      l_left = l;
      d_left = d;
    }
  }
  return next;
}

void SpeckleFilter::blob_sizes(std::int32_t n_labels) {
  // parent[l] ≤ l: one increasing sweep flattens every label onto its root; then sizes per root.
  std::int32_t* parent = parent_.data();
  std::int32_t* count = count_.data();
  for (std::int32_t l = 0; l < n_labels; ++l) {
    parent[l] = parent[parent[l]];
    if (parent[l] != l) count[parent[l]] += count[l];
  }
}

int SpeckleFilter::mark_kept(std::int32_t n_labels) {
  const std::int32_t* parent = parent_.data();
  const std::int32_t* count = count_.data();
  int removed = 0;
  const std::int32_t max_px = settings_.max_px;
  std::uint8_t* keep = keep_.data() + 1;
  keep[-1] = 0;
  for (std::int32_t l = 0; l < n_labels; ++l) {
    const bool root = parent[l] == l;
    keep[l] = count[parent[l]] > max_px ? 1 : 0;
    if (root && !keep[l]) removed += count[l];
  }
  return removed;
}

int SpeckleFilter::apply(const ImageView& depth, double min_depth_m, double max_depth_m) {
  const std::ptrdiff_t n = depth.size();
  size_buffers(n);
  if (settings_.max_px == 0) {
    std::int32_t* L = labels_.data();
    for (std::ptrdiff_t i = 0; i < n; ++i) L[i] = depth_in_range(depth.data[i], min_depth_m, max_depth_m) ? 0 : -1;
    keep_[0] = 0;
    keep_[1] = 1;
    return 0;
  }
  const std::int32_t n_labels = label_pixels(depth, min_depth_m, max_depth_m);
  blob_sizes(n_labels);
  return mark_kept(n_labels);
}

void SpeckleFilter::write_labels(std::uint8_t* out) const {
  for (std::ptrdiff_t i = 0; i < n_; ++i) {
    const std::int32_t l = labels_[i];
    out[i] = l < 0 ? std::uint8_t{kInvalid} : (keep_[l + 1] ? std::uint8_t{kKept} : std::uint8_t{kSpeckle});
  }
}

}  // namespace perception
}  // namespace nova
