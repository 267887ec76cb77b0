#pragma once
/// Histogram-mode target depth (seed: "Histogram-Based Mode Filtering"), plus the two baselines the seed's
/// ablation compares against (centre pixel, mean of valid pixels).

#include <vector>

#include "nova/perception/image.hpp"

namespace nova {
namespace perception {

/// What the histogram returns as the target depth.
enum class HistogramEstimate {
  BinMean,    ///< mean of the samples in the modal bin (default: sub-bin precision)
  BinCentre,  ///< centre of the modal bin
};

/// Why an estimate is (not) available.
enum class DepthStatus {
  Ok,
  BoxOutside,    ///< the box does not touch the image
  NoValidPixel,  ///< no depth inside the box lies in [min_depth_m, max_depth_m]
};

const char* to_string(DepthStatus s);

struct HistogramSettings {
  double bin_m = 0.15;        ///< bin width (m); bins start at min_depth_m
  double min_depth_m = 0.3;   ///< valid range (m), inclusive
  double max_depth_m = 20.0;
  HistogramEstimate estimate = HistogramEstimate::BinMean;

  /// At most this many bins: (max − min) / bin_m is capped to keep the workspace small.
  static constexpr int kMaxBins = 1 << 18;

  /// Throws std::invalid_argument unless 0 < bin_m, 0 ≤ min < max, all finite, and the bin count ≤ kMaxBins.
  void validate() const;
  int bin_count() const;
};

/// Result of one depth query. `depth_m` is meaningful only when `valid()`.
struct DepthEstimate {
  DepthStatus status = DepthStatus::NoValidPixel;
  double depth_m = 0.0;  ///< target depth along the optical axis (m)
  int count = 0;         ///< samples behind the estimate (modal bin for the histogram, all valid for the mean)
  int n_valid = 0;       ///< valid samples in the (clipped) box
  double fraction = 0.0; ///< count / n_valid: the confidence of the histogram mode
  bool valid() const { return status == DepthStatus::Ok; }
};

/// Histogram-mode depth with a preallocated bin workspace: `estimate` does not allocate.
/// Bin k holds depths in [min + k·bin_m, min + (k + 1)·bin_m) (the last bin also holds max). Ties between bins go
/// to the nearer bin.
class HistogramDepthEstimator {
 public:
  explicit HistogramDepthEstimator(const HistogramSettings& settings = HistogramSettings());

  DepthEstimate estimate(const ImageView& depth, const PixelBox& box);
  const HistogramSettings& settings() const { return settings_; }

 private:
  static constexpr int kLanes = 4;
  HistogramSettings settings_;
  int bins_ = 0;
  std::vector<int> counts_;
  std::vector<double> sums_;
};

/// Depth of the pixel containing the box centre `(floor(cx), floor(cy))`, if valid.
DepthEstimate center_pixel_depth(const ImageView& depth, const PixelBox& box, double min_depth_m = 0.3,
                                 double max_depth_m = 20.0);

/// Mean of the valid depths inside the box.
DepthEstimate mean_depth(const ImageView& depth, const PixelBox& box, double min_depth_m = 0.3,
                         double max_depth_m = 20.0);

}  // namespace perception
}  // namespace nova
