#include "nova/perception/histogram_depth.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

namespace nova {
namespace perception {

const char* to_string(DepthStatus s) {
  switch (s) {
    case DepthStatus::Ok:
      return "ok";
    case DepthStatus::BoxOutside:
      return "box_outside";
    case DepthStatus::NoValidPixel:
      return "no_valid_pixel";
  }
  return "unknown";
}

void HistogramSettings::validate() const {
  if (!(std::isfinite(bin_m) && std::isfinite(min_depth_m) && std::isfinite(max_depth_m))) {
    throw std::invalid_argument("histogram settings must be finite");
  }
  if (!(bin_m > 0.0)) throw std::invalid_argument("bin_m must be > 0 m, got " + std::to_string(bin_m));
  if (!(min_depth_m >= 0.0 && min_depth_m < max_depth_m)) {
    throw std::invalid_argument("need 0 <= min_depth_m < max_depth_m, got min=" + std::to_string(min_depth_m) +
                                ", max=" + std::to_string(max_depth_m));
  }
  if ((max_depth_m - min_depth_m) / bin_m >= kMaxBins) {
    throw std::invalid_argument("bin_m=" + std::to_string(bin_m) + " gives more than " + std::to_string(kMaxBins) +
                                " bins over [" + std::to_string(min_depth_m) + ", " + std::to_string(max_depth_m) +
                                "] m");
  }
}

int HistogramSettings::bin_count() const {
  return std::max(1, static_cast<int>(std::ceil((max_depth_m - min_depth_m) / bin_m)));
}

HistogramDepthEstimator::HistogramDepthEstimator(const HistogramSettings& settings) : settings_(settings) {
  settings_.validate();
  bins_ = settings_.bin_count();
  counts_.assign(static_cast<size_t>(kLanes) * (bins_ + 1), 0);
  sums_.assign(counts_.size(), 0.0);
}

namespace {

/// idx[j] = the bin of px[j] (⌊(d − lo) / bin⌋ in double, capped at `last`), or `trash` for an invalid depth. Three
/// branch-free loops of one lane width each, because GCC does not vectorise the fused form (float → double → int
/// with selects).
void bin_indices(const float* __restrict px, float* __restrict clamped, int* __restrict valid, int* __restrict idx,
                 int len, float lof, float hif, double lo, double inv_bin, int last, int trash) {
  for (int j = 0; j < len; ++j) {
    const float d = px[j];
    const bool ok = (d > 0.0f) & (d >= lof) & (d <= hif);
    clamped[j] = ok ? d : lof;
    valid[j] = ok;
  }
  for (int j = 0; j < len; ++j) idx[j] = static_cast<int>((static_cast<double>(clamped[j]) - lo) * inv_bin);
  for (int j = 0; j < len; ++j) idx[j] = valid[j] ? std::min(idx[j], last) : trash;
}

}  // namespace

DepthEstimate HistogramDepthEstimator::estimate(const ImageView& depth, const PixelBox& box) {
  DepthEstimate out;
  const PixelRect r = box_pixels(box, depth.width, depth.height);
  if (r.empty()) {
    out.status = DepthStatus::BoxOutside;
    return out;
  }
  const double lo = settings_.min_depth_m, hi = settings_.max_depth_m;
  const double inv_bin = 1.0 / settings_.bin_m;
  const int last = bins_ - 1;
  std::fill(counts_.begin(), counts_.end(), 0);
  std::fill(sums_.begin(), sums_.end(), 0.0);
  // kLanes interleaved histograms (plus a trash bin each for invalid pixels) break the store-to-load dependency
  // of consecutive pixels hitting the same bin. Each row goes in chunks: a branch-free, vectorised pass computes
  // the bin indices, then a scalar pass scatters them.
  const int stride = bins_ + 1;
  int* counts = counts_.data();
  double* sums = sums_.data();
  const FloatDepthRange in_range(lo, hi);
  const float lof = in_range.lo, hif = in_range.hi;
  constexpr int kChunk = 256;
  int idx[kChunk], valid[kChunk];
  float clamped[kChunk];
  for (int y = r.y0; y < r.y1; ++y) {
    const float* row = depth.row(y);
    for (int x0 = r.x0; x0 < r.x1; x0 += kChunk) {
      const int len = std::min(kChunk, r.x1 - x0);
      const float* px = row + x0;
      bin_indices(px, clamped, valid, idx, len, lof, hif, lo, inv_bin, last, bins_);
      int j = 0;
      for (; j + kLanes <= len; j += kLanes)
        for (int l = 0; l < kLanes; ++l) {
          const int k = l * stride + idx[j + l];
          ++counts[k];
          sums[k] += px[j + l];  // the trash bins' sums are never read
        }
      for (; j < len; ++j) {
        ++counts[idx[j]];
        sums[idx[j]] += px[j];
      }
    }
  }
  for (int j = 1; j < kLanes; ++j)
    for (int k = 0; k < stride; ++k) {
      counts[k] += counts[j * stride + k];
      sums[k] += sums[j * stride + k];
    }
  const int n_valid = static_cast<int>(r.area() - counts[bins_]);
  out.n_valid = n_valid;
  if (n_valid == 0) {
    out.status = DepthStatus::NoValidPixel;
    return out;
  }
  int mode = 0;
  for (int k = 1; k < bins_; ++k)
    if (counts[k] > counts[mode]) mode = k;  // strict: ties keep the nearer bin
  out.status = DepthStatus::Ok;
  out.count = counts[mode];
  out.fraction = static_cast<double>(out.count) / n_valid;
  out.depth_m = settings_.estimate == HistogramEstimate::BinMean ? sums[mode] / counts[mode]
                                                                 : lo + (mode + 0.5) * settings_.bin_m;
  return out;
}

DepthEstimate center_pixel_depth(const ImageView& depth, const PixelBox& box, double min_depth_m,
                                 double max_depth_m) {
  DepthEstimate out;
  if (!(std::isfinite(box.cx) && std::isfinite(box.cy))) throw std::invalid_argument("box centre must be finite");
  const double fx = std::floor(box.cx), fy = std::floor(box.cy);
  if (fx < 0 || fy < 0 || fx >= depth.width || fy >= depth.height) {
    out.status = DepthStatus::BoxOutside;
    return out;
  }
  const float d = depth.row(static_cast<int>(fy))[static_cast<int>(fx)];
  if (!depth_in_range(d, min_depth_m, max_depth_m)) {
    out.status = DepthStatus::NoValidPixel;
    return out;
  }
  out.status = DepthStatus::Ok;
  out.depth_m = d;
  out.count = out.n_valid = 1;
  out.fraction = 1.0;
  return out;
}

DepthEstimate mean_depth(const ImageView& depth, const PixelBox& box, double min_depth_m, double max_depth_m) {
  DepthEstimate out;
  const PixelRect r = box_pixels(box, depth.width, depth.height);
  if (r.empty()) {
    out.status = DepthStatus::BoxOutside;
    return out;
  }
  double sum = 0.0;
  int n = 0;
  for (int y = r.y0; y < r.y1; ++y) {
    const float* row = depth.row(y);
    for (int x = r.x0; x < r.x1; ++x) {
      const float d = row[x];
      if (!depth_in_range(d, min_depth_m, max_depth_m)) continue;
      sum += d;
      ++n;
    }
  }
  out.n_valid = out.count = n;
  if (n == 0) {
    out.status = DepthStatus::NoValidPixel;
    return out;
  }
  out.status = DepthStatus::Ok;
  out.depth_m = sum / n;
  out.fraction = 1.0;
  return out;
}

}  // namespace perception
}  // namespace nova
