#include <doctest.h>

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <random>
#include <vector>

#include "nova/perception/depth_completion.hpp"
#include "nova/perception/speckle_filter.hpp"

using namespace nova::perception;

namespace {
constexpr int H = 60, W = 80;
constexpr double kFB = 325.2 * 0.095;

/// Relative disparity of a smooth scene and the stereo depth that a known (a, b, c) maps it to.
void synth(double a, double b, double c, std::vector<float>& rel, std::vector<float>& depth) {
  rel.resize(H * W);
  depth.resize(H * W);
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W; ++x) {
      const double r = 0.3 + 0.5 * y / H + 0.2 * std::sin(x / 9.0);
      rel[y * W + x] = static_cast<float>(r);
      const float rf = rel[y * W + x];
      depth[y * W + x] = static_cast<float>(kFB / ((a * rf + b) * rf + c));
    }
}

DepthCompletionSettings exact_settings() {
  DepthCompletionSettings s;
  s.epsilon = 1e-12;
  s.smoothing_alpha = 1.0;
  s.robust = RobustLoss::None;
  s.max_depth_m = 1e3;
  s.min_depth_m = 0.01;
  return s;
}
}  // namespace

TEST_CASE("the fit recovers known coefficients on noise-free data") {
  std::vector<float> rel, depth, out(H * W);
  synth(4.0, 30.0, 0.5, rel, depth);
  DepthCompletion dc(exact_settings());
  const FitReport rep = dc.complete(ImageView{depth.data(), H, W}, ImageView{rel.data(), H, W},
                                    MutableImageView{out.data(), H, W});
  CHECK(rep.status == FitStatus::Ok);
  CHECK(rep.source == CoefficientSource::Fit);
  CHECK(rep.applied.a == doctest::Approx(4.0).epsilon(1e-4));
  CHECK(rep.applied.b == doctest::Approx(30.0).epsilon(1e-5));
  CHECK(rep.applied.c == doctest::Approx(0.5).epsilon(1e-4));
  CHECK(rep.residual_px < 1e-4);
  for (int i = 0; i < H * W; ++i) REQUIRE(out[i] == doctest::Approx(depth[i]).epsilon(1e-5));
}

TEST_CASE("degenerate frames keep the last good coefficients") {
  std::vector<float> rel, depth, out(H * W);
  synth(1.0, 20.0, 0.3, rel, depth);
  DepthCompletion dc(exact_settings());
  const ImageView rv{rel.data(), H, W};
  const MutableImageView ov{out.data(), H, W};
  std::vector<float> none(H * W, 0.0f);
  FitReport rep = dc.complete(ImageView{none.data(), H, W}, rv, ov);
  CHECK(rep.status == FitStatus::TooFewPixels);
  CHECK(rep.source == CoefficientSource::None);
  CHECK(out[0] == 0.0f);
  dc.complete(ImageView{depth.data(), H, W}, rv, ov);
  const DisparityPolynomial good = dc.coefficients();
  std::vector<float> flat(H * W, 0.3f);
  rep = dc.complete(ImageView{depth.data(), H, W}, ImageView{flat.data(), H, W}, ov);
  CHECK(rep.status == FitStatus::RankDeficient);
  CHECK(rep.source == CoefficientSource::LastGood);
  CHECK(dc.coefficients().b == good.b);
  // A relative spread of 1e-6 (a few float32 steps) is rank-deficient as well, whatever the stereo says.
  std::vector<float> narrow(H * W);
  for (int i = 0; i < H * W; ++i) narrow[i] = static_cast<float>(0.3 * (1.0 + 1e-6 * i / (H * W)));
  rep = dc.complete(ImageView{depth.data(), H, W}, ImageView{narrow.data(), H, W}, ov);
  CHECK(rep.status == FitStatus::RankDeficient);
  CHECK(rep.source == CoefficientSource::LastGood);
}

TEST_CASE("a flat fit (constant depth) is valid and completes to that depth") {
  std::vector<float> rel, depth, out(H * W);
  synth(1.0, 20.0, 0.3, rel, depth);
  std::fill(depth.begin(), depth.end(), 4.0f);
  for (RobustLoss loss : {RobustLoss::None, RobustLoss::Huber}) {
    DepthCompletionSettings s = exact_settings();
    s.robust = loss;
    DepthCompletion dc(s);
    const FitReport rep = dc.complete(ImageView{depth.data(), H, W}, ImageView{rel.data(), H, W},
                                      MutableImageView{out.data(), H, W});
    CHECK(rep.status == FitStatus::Ok);
    CHECK(rep.source == CoefficientSource::Fit);
    CHECK(std::fabs(rep.applied.a) < 1e-9);
    CHECK(std::fabs(rep.applied.b) < 1e-9);
    for (int i = 0; i < H * W; ++i) REQUIRE(out[i] == doctest::Approx(4.0).epsilon(1e-5));
  }
}

TEST_CASE("two Δ_rel levels: a singular quadratic, the linear fit through both") {
  std::vector<float> rel(H * W), depth(H * W), out(H * W);
  for (int i = 0; i < H * W; ++i) {
    const bool near = (i % W) >= W / 2;
    rel[i] = near ? 0.5f : 0.25f;
    depth[i] = near ? 2.0f : 4.0f;
  }
  DepthCompletion dc(exact_settings());
  const FitReport rep = dc.complete(ImageView{depth.data(), H, W}, ImageView{rel.data(), H, W},
                                    MutableImageView{out.data(), H, W});
  CHECK(rep.status == FitStatus::Singular);
  CHECK(rep.source == CoefficientSource::LinearFallback);
  CHECK(rep.applied.a == 0.0);
  for (int i = 0; i < H * W; ++i) REQUIRE(out[i] == doctest::Approx(depth[i]).epsilon(1e-5));
}

TEST_CASE("speckle filter: small blobs removed, large kept, labels consistent") {
  std::vector<float> d(H * W, 5.0f);
  for (int y = 10; y < 13; ++y)
    for (int x = 10; x < 13; ++x) d[y * W + x] = 1.0f;  // 9 px
  d[0] = NAN;
  SpeckleFilter f(SpeckleSettings{40, 0.3});
  const int removed = f.apply(ImageView{d.data(), H, W}, 0.3, 20.0);
  CHECK(removed == 9);
  std::vector<std::uint8_t> lab(H * W);
  f.write_labels(lab.data());
  CHECK(lab[0] == kInvalid);
  CHECK(lab[11 * W + 11] == kSpeckle);
  CHECK(lab[30 * W + 30] == kKept);
  CHECK_FALSE(f.kept(11 * W + 11));
  CHECK(f.kept(30 * W + 30));
  // A snake-shaped blob (many provisional labels merging) larger than max_px is kept.
  std::vector<float> s(H * W, 0.0f);
  for (int y = 0; y < H; y += 2)
    for (int x = 0; x < W; ++x) s[y * W + x] = 3.0f;
  for (int y = 1; y < H; y += 2) s[y * W + ((y / 2) % 2 ? 0 : W - 1)] = 3.0f;
  CHECK(f.apply(ImageView{s.data(), H, W}, 0.3, 20.0) == 0);
}
