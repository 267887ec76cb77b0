#include <doctest.h>

#include <cmath>
#include <stdexcept>
#include <limits>
#include <random>
#include <vector>

#include "nova/perception/histogram_depth.hpp"

using namespace nova::perception;

namespace {
struct Map {
  int h, w;
  std::vector<float> d;
  Map(int h_, int w_, float v) : h(h_), w(w_), d(static_cast<size_t>(h_) * w_, v) {}
  float& at(int y, int x) { return d[static_cast<size_t>(y) * w + x]; }
  ImageView view() const { return ImageView{d.data(), h, w}; }
};
}  // namespace

TEST_CASE("box pixels are clipped and never empty inside the image") {
  PixelRect r = box_pixels(PixelBox{10, 10, 4, 6}, 64, 48);
  CHECK(r.x0 == 8);
  CHECK(r.x1 == 12);
  CHECK(r.y0 == 7);
  CHECK(r.y1 == 13);
  r = box_pixels(PixelBox{5.5, 5.5, 0, 0}, 64, 48);
  CHECK(r.area() == 1);
  CHECK(box_pixels(PixelBox{-100, 10, 20, 20}, 64, 48).empty());
  CHECK(box_pixels(PixelBox{1e300, 10, 20, 20}, 64, 48).empty());
  CHECK(box_pixels(PixelBox{32, 24, 1e300, 1e300}, 64, 48).area() == 64 * 48);
  CHECK_THROWS_AS(box_pixels(PixelBox{NAN, 10, 20, 20}, 64, 48), std::invalid_argument);
}

TEST_CASE("histogram mode survives a thin pole and clutter; baselines do not") {
  Map m(240, 160, 15.0f);
  for (int y = 20; y < 220; ++y)
    for (int x = 20; x < 140; ++x) m.at(y, x) = 6.0f + 0.01f * static_cast<float>((x + y) % 5);
  for (int y = 0; y < 240; ++y)
    for (int x = 76; x < 84; ++x) m.at(y, x) = 2.0f;
  const PixelBox box{80, 120, 120, 200};
  HistogramDepthEstimator est;
  const DepthEstimate h = est.estimate(m.view(), box);
  REQUIRE(h.valid());
  CHECK(std::fabs(h.depth_m - 6.02) < 0.15);
  CHECK(h.fraction > 0.9);
  CHECK(center_pixel_depth(m.view(), box).depth_m == doctest::Approx(2.0));
  CHECK(std::fabs(mean_depth(m.view(), box).depth_m - 6.0) > 0.15);
}

TEST_CASE("no estimate is explicit") {
  Map m(10, 10, std::numeric_limits<float>::quiet_NaN());
  m.at(0, 0) = -1.0f;
  m.at(1, 1) = std::numeric_limits<float>::infinity();
  HistogramDepthEstimator est;
  CHECK(est.estimate(m.view(), PixelBox{5, 5, 10, 10}).status == DepthStatus::NoValidPixel);
  CHECK(est.estimate(m.view(), PixelBox{50, 5, 10, 10}).status == DepthStatus::BoxOutside);
  m.at(4, 4) = 3.0f;
  const DepthEstimate one = est.estimate(m.view(), PixelBox{5, 5, 10, 10});
  CHECK(one.valid());
  CHECK(one.count == 1);
  CHECK(one.depth_m == doctest::Approx(3.0));
}

TEST_CASE("ties go to the nearer bin and huge bins hold everything") {
  Map m(1, 4, 2.0f);
  m.at(0, 2) = m.at(0, 3) = 9.0f;
  HistogramDepthEstimator est;
  CHECK(est.estimate(m.view(), PixelBox{2, 0.5, 4, 1}).depth_m == doctest::Approx(2.0));
  HistogramSettings s;
  s.bin_m = 1e4;
  HistogramDepthEstimator wide(s);
  const DepthEstimate e = wide.estimate(m.view(), PixelBox{2, 0.5, 4, 1});
  CHECK(e.count == 4);
  CHECK(e.depth_m == doctest::Approx(5.5));
}

TEST_CASE("settings are validated") {
  HistogramSettings s;
  s.bin_m = 0.0;
  CHECK_THROWS_AS(s.validate(), std::invalid_argument);
  s.bin_m = 1e-9;
  CHECK_THROWS_AS(s.validate(), std::invalid_argument);
  s = HistogramSettings();
  s.min_depth_m = 30.0;
  CHECK_THROWS_AS(HistogramDepthEstimator{s}, std::invalid_argument);
}
