#include "nova/perception/speckle_filter.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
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

namespace {

/// state = kKept where the depth is usable, kInvalid elsewhere (branch-free, vectorises).
void classify_row(const float* __restrict row, std::uint8_t* __restrict st, int W, FloatDepthRange in_range) {
  const float lo = in_range.lo, hi = in_range.hi;
  for (int x = 0; x < W; ++x) {
    const float d = row[x];
    st[x] = ((d > 0.0f) & (d >= lo) & (d <= hi)) ? std::uint8_t{kKept} : std::uint8_t{kInvalid};
  }
}

/// join bit 0: pixel x and x − 1 both usable and |ΔD| ≤ thr; bit 1: likewise with the pixel above (branch-free).
/// The differences are taken in double, exactly as the per-pixel definition states.
void join_row(const float* __restrict row, const float* __restrict up, const std::uint8_t* __restrict st,
              const std::uint8_t* __restrict st_up, std::uint8_t* __restrict join, int W, double thr) {
  join[0] = 0;
  for (int x = 1; x < W; ++x) {
    const bool both = (st[x] == kKept) & (st[x - 1] == kKept);
    const bool near = std::fabs(static_cast<double>(row[x]) - static_cast<double>(row[x - 1])) <= thr;
    join[x] = (both & near) ? std::uint8_t{1} : std::uint8_t{0};
  }
  if (up == nullptr) return;
  for (int x = 0; x < W; ++x) {
    const bool both = (st[x] == kKept) & (st_up[x] == kKept);
    const bool near = std::fabs(static_cast<double>(row[x]) - static_cast<double>(up[x])) <= thr;
    join[x] = static_cast<std::uint8_t>(join[x] | ((both & near) ? 2 : 0));
  }
}

}  // namespace

int SpeckleFilter::apply(const ImageView& depth, double min_depth_m, double max_depth_m) {
  const std::ptrdiff_t n = depth.size();
  const int W = depth.width, H = depth.height;
  if (n_ != n || width_ != W) {
    state_.resize(n);
    join_.resize(W);
    rows_.resize(2 * static_cast<std::size_t>(W));
    runs_.resize(n);  // at most one run per pixel
    parent_.resize(n);
    count_.resize(n);
    n_ = n;
    width_ = W;
  }
  std::uint8_t* state = state_.data();
  const FloatDepthRange in_range(min_depth_m, max_depth_m);
  for (int y = 0; y < H; ++y) classify_row(depth.row(y), state + static_cast<std::ptrdiff_t>(y) * W, W, in_range);
  if (settings_.max_px == 0) return 0;

  const double thr = settings_.max_diff_m;
  std::int32_t* parent = parent_.data();
  std::int32_t* count = count_.data();
  std::uint8_t* join = join_.data();
  Run* runs = runs_.data();
  std::int32_t next = 0, n_runs = 0;
  std::int32_t last_a = -1, last_b = -1;  // last union, often repeated
  for (int y = 0; y < H; ++y) {
    const float* row = depth.row(y);
    const std::uint8_t* st = state + static_cast<std::ptrdiff_t>(y) * W;
    join_row(row, y > 0 ? depth.row(y - 1) : nullptr, st, y > 0 ? st - W : nullptr, join, W, thr);
    std::int32_t* Lc = rows_.data() + (y & 1) * static_cast<std::ptrdiff_t>(W);
    const std::int32_t* Lu = rows_.data() + ((y + 1) & 1) * static_cast<std::ptrdiff_t>(W);
    int x = 0;
    while (x < W) {
      if (st[x] != kKept) {
        Lc[x++] = -1;
        continue;
      }
      const int s = x;
      std::int32_t l = -1, prev_up = -1;
      do {
        if (join[x] & 2) {
          const std::int32_t lu = Lu[x];
          if (lu != prev_up) {
            prev_up = lu;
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
        ++x;
      } while (x < W && (join[x] & 1));
      if (l < 0) {
        l = next++;
        parent[l] = l;
        count[l] = 0;
      }
      count[l] += x - s;
      std::fill(Lc + s, Lc + x, l);
      runs[n_runs++] = Run{static_cast<std::int32_t>(static_cast<std::ptrdiff_t>(y) * W + s), x - s, l};
    }
  }
  // parent[l] ≤ l: one increasing sweep flattens every label onto its root; then sizes per root.
  for (std::int32_t l = 0; l < next; ++l) {
    parent[l] = parent[parent[l]];
    if (parent[l] != l) count[parent[l]] += count[l];
  }
  // Only runs of small blobs are rewritten; `count` of a root is its blob size.
  int removed = 0;
  const std::int32_t max_px = settings_.max_px;
  for (std::int32_t r = 0; r < n_runs; ++r) {
    const Run& run = runs[r];
    if (count[parent[run.label]] > max_px) continue;
    std::memset(state + run.start, kSpeckle, static_cast<std::size_t>(run.len));
    removed += run.len;
  }
  return removed;
}

void SpeckleFilter::write_labels(std::uint8_t* out) const {
  if (n_ > 0) std::memcpy(out, state_.data(), static_cast<std::size_t>(n_));
}

}  // namespace perception
}  // namespace nova
