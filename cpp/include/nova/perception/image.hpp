#pragma once
/// Non-owning views of row-major single-channel float32 images (depth maps, disparity maps).
/// Pixel (x, y): column x (right), row y (down); pixel x spans [x, x + 1) so its centre is x + 0.5 in box
/// coordinates, while geometry::back_project takes the integer pixel index (x, y) as the ray's pixel.

#include <cmath>
#include <cstddef>
#include <limits>

namespace nova {
namespace perception {

/// Read-only view: `data[y * width + x]`, contiguous rows.
struct ImageView {
  const float* data = nullptr;
  int height = 0;
  int width = 0;

  const float* row(int y) const { return data + static_cast<std::ptrdiff_t>(y) * width; }
  std::ptrdiff_t size() const { return static_cast<std::ptrdiff_t>(height) * width; }
};

/// Writable view with the same layout.
struct MutableImageView {
  float* data = nullptr;
  int height = 0;
  int width = 0;

  float* row(int y) const { return data + static_cast<std::ptrdiff_t>(y) * width; }
  std::ptrdiff_t size() const { return static_cast<std::ptrdiff_t>(height) * width; }
  operator ImageView() const { return ImageView{data, height, width}; }
};

/// A depth in metres is usable when finite and inside [min_m, max_m] (0, negatives, NaN, ±inf never are).
inline bool depth_in_range(float d, double min_m, double max_m) {
  return d > 0.0f && d >= min_m && d <= max_m;  // NaN fails every comparison; +inf fails d <= max_m
}

/// The same test on float bounds, for vectorised loops: `depth_in_range(d, min_m, max_m)` equals
/// `d > 0 && d >= lo && d <= hi` for every float d with lo the least float ≥ min_m and hi the greatest finite float
/// ≤ max_m (a float-vs-double comparison is exact, so rounding the bounds inward loses nothing).
struct FloatDepthRange {
  float lo, hi;
  FloatDepthRange(double min_m, double max_m) {
    constexpr float kInf = std::numeric_limits<float>::infinity();
    lo = static_cast<float>(min_m);
    if (static_cast<double>(lo) < min_m) lo = std::nextafter(lo, kInf);
    hi = static_cast<float>(max_m);
    if (static_cast<double>(hi) > max_m) hi = std::nextafter(hi, -kInf);
    if (hi > std::numeric_limits<float>::max()) hi = std::numeric_limits<float>::max();  // +inf is never in range
  }
  bool operator()(float d) const { return d > 0.0f && d >= lo && d <= hi; }
};

/// Axis-aligned box in pixels, centre format: centre (cx, cy), size (w, h).
struct PixelBox {
  double cx = 0.0;
  double cy = 0.0;
  double w = 0.0;
  double h = 0.0;
};

/// Integer pixel rectangle `[x0, x1) × [y0, y1)`.
struct PixelRect {
  int x0 = 0, y0 = 0, x1 = 0, y1 = 0;
  bool empty() const { return x1 <= x0 || y1 <= y0; }
  long long area() const { return empty() ? 0 : static_cast<long long>(x1 - x0) * (y1 - y0); }
};

/// Pixels a box touches, clipped to the image: columns `floor(cx − w/2) … ceil(cx + w/2) − 1` (at least one
/// column), likewise rows. Empty when the box lies fully outside. Box values must be finite, w, h ≥ 0.
PixelRect box_pixels(const PixelBox& box, int width, int height);

}  // namespace perception
}  // namespace nova
