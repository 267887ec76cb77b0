#pragma once
/// Speckle (small blob) filter for stereo depth, after OpenCV's filterSpeckles: 4-connected regions whose
/// neighbouring depths differ by at most `max_diff_m` form blobs; blobs of at most `max_px` pixels are removed.

#include <cstdint>
#include <vector>

#include "nova/perception/image.hpp"

namespace nova {
namespace perception {

struct SpeckleSettings {
  int max_px = 40;           ///< blobs of this many pixels or fewer are removed; 0 disables the filter
  double max_diff_m = 0.3;   ///< |D(p) − D(q)| ≤ this joins 4-neighbours p, q into one blob (m)
  void validate() const;
};

/// Per-pixel labels written by SpeckleFilter::apply.
enum SpeckleLabel : std::uint8_t {
  kInvalid = 1,  ///< out of range / not finite
  kKept = 2,     ///< valid and part of a blob larger than max_px
  kSpeckle = 3,  ///< valid but removed as a speckle
};

/// Preallocates its label and fill buffers for one image size; `apply` does not allocate after the first call
/// at a given size.
class SpeckleFilter {
 public:
  explicit SpeckleFilter(const SpeckleSettings& settings = SpeckleSettings());

  /// Labels every pixel of `depth` (kInvalid / kKept / kSpeckle) given the valid range; returns the number of
  /// pixels removed as speckles. The labels stay readable through `labels()` until the next call.
  int apply(const ImageView& depth, double min_depth_m, double max_depth_m);

  const std::uint8_t* labels() const { return labels_.data(); }
  const SpeckleSettings& settings() const { return settings_; }

 private:
  SpeckleSettings settings_;
  std::vector<std::uint8_t> labels_;
  std::vector<std::int32_t> fill_;
};

}  // namespace perception
}  // namespace nova
