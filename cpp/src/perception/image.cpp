#include "nova/perception/image.hpp"

#include <algorithm>
#include <stdexcept>
#include <string>

namespace nova {
namespace perception {

namespace {
/// floor / ceil to int, saturated to a range wide enough for any image (no overflow on huge boxes).
int clamp_to_int(double v, int lo, int hi) { return static_cast<int>(std::min<double>(std::max<double>(v, lo), hi)); }
}  // namespace

PixelRect box_pixels(const PixelBox& box, int width, int height) {
  if (!(std::isfinite(box.cx) && std::isfinite(box.cy) && std::isfinite(box.w) && std::isfinite(box.h))) {
    throw std::invalid_argument("box (cx, cy, w, h) must be finite");
  }
  if (box.w < 0.0 || box.h < 0.0) {
    throw std::invalid_argument("box size must be >= 0 px (got w=" + std::to_string(box.w) +
                                ", h=" + std::to_string(box.h) + ")");
  }
  const int lo = -1, hix = width + 1, hiy = height + 1;
  int x0 = clamp_to_int(std::floor(box.cx - 0.5 * box.w), lo, hix);
  int x1 = clamp_to_int(std::ceil(box.cx + 0.5 * box.w), lo, hix);
  int y0 = clamp_to_int(std::floor(box.cy - 0.5 * box.h), lo, hiy);
  int y1 = clamp_to_int(std::ceil(box.cy + 0.5 * box.h), lo, hiy);
  if (x1 <= x0) x1 = x0 + 1;
  if (y1 <= y0) y1 = y0 + 1;
  PixelRect r{std::max(x0, 0), std::max(y0, 0), std::min(x1, width), std::min(y1, height)};
  return r;
}

}  // namespace perception
}  // namespace nova
