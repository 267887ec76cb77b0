#pragma once
/// Speckle (small blob) filter for stereo depth, after OpenCV's filterSpeckles: 4-connected regions whose
/// neighbouring depths differ by at most `max_diff_m` form blobs; blobs of at most `max_px` pixels are removed.
/// Implemented as one-pass run-based union-find labelling (no flood fill, no per-pixel search): each row is cut into
/// runs of joined pixels (branch-free join masks first), a run unions with the runs above it, and only the runs of
/// small blobs are rewritten at the end; two rows of labels are kept, not a label image.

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

/// Per-pixel labels written by SpeckleFilter::write_labels.
enum SpeckleLabel : std::uint8_t {
  kInvalid = 1,  ///< out of range / not finite
  kKept = 2,     ///< valid and part of a blob larger than max_px
  kSpeckle = 3,  ///< valid but removed as a speckle
};

/// Buffers are sized for one image size on the first call; `apply` does not allocate afterwards.
class SpeckleFilter {
 public:
  explicit SpeckleFilter(const SpeckleSettings& settings = SpeckleSettings());

  /// Labels the blobs of `depth` given the valid range; returns the number of pixels removed as speckles.
  int apply(const ImageView& depth, double min_depth_m, double max_depth_m);

  /// After `apply`: pixel p (row-major index) is valid and not a speckle.
  bool kept(std::ptrdiff_t p) const { return state_[p] == kKept; }

  /// After `apply`: the SpeckleLabel of each pixel (row-major, size of the last image).
  const std::uint8_t* labels() const { return state_.data(); }

  /// After `apply`: one SpeckleLabel per pixel into `out` (size of the last image).
  void write_labels(std::uint8_t* out) const;

  const SpeckleSettings& settings() const { return settings_; }

 private:
  std::int32_t find(std::int32_t a);

  SpeckleSettings settings_;
  std::ptrdiff_t n_ = 0;
  int width_ = 0;
  /// A run: pixels [start, start + len) of one row joined left to right, provisional label `label`.
  struct Run {
    std::int32_t start, len, label;
  };
  std::vector<std::uint8_t> state_;   ///< SpeckleLabel per pixel
  std::vector<std::uint8_t> join_;    ///< per column of the current row: bit 0 joined left, bit 1 joined up
  std::vector<std::int32_t> rows_;    ///< provisional label per column of the previous and current row, −1 none
  std::vector<Run> runs_;             ///< every run of the image, in scan order
  std::vector<std::int32_t> parent_;  ///< union-find forest over provisional labels, parent ≤ label
  std::vector<std::int32_t> count_;   ///< pixels per provisional label, then per root
};

}  // namespace perception
}  // namespace nova
