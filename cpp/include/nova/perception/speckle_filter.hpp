#pragma once
/// Speckle (small blob) filter for stereo depth, after OpenCV's filterSpeckles: 4-connected regions whose
/// neighbouring depths differ by at most `max_diff_m` form blobs; blobs of at most `max_px` pixels are removed.
/// Implemented as one-pass union-find connected-component labelling (no flood fill, no per-pixel search).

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
  bool kept(std::ptrdiff_t p) const { return keep_[labels_[p] + 1] != 0; }

  /// After `apply`: one SpeckleLabel per pixel into `out` (size of the last image).
  void write_labels(std::uint8_t* out) const;

  const SpeckleSettings& settings() const { return settings_; }

 private:
  std::int32_t find(std::int32_t a);
  /// The buffers sized for n pixels (reallocated only when n changes).
  void size_buffers(std::ptrdiff_t n);
  /// One raster pass: a provisional label per valid pixel (joined to its left and upper neighbours within
  /// max_diff_m, the unions recorded in parent_, pixels counted per label); returns the number of labels.
  std::int32_t label_pixels(const ImageView& depth, double min_depth_m, double max_depth_m);
  /// Every label flattened onto its root, the pixel counts summed per root.
  void blob_sizes(std::int32_t n_labels);
  /// keep_ per label (its blob is larger than max_px); returns the pixels removed as speckles.
  int mark_kept(std::int32_t n_labels);

  SpeckleSettings settings_;
  std::ptrdiff_t n_ = 0;
  std::vector<std::int32_t> labels_;  ///< provisional blob label per pixel, −1 invalid
  std::vector<std::int32_t> parent_;  ///< union-find forest over provisional labels, parent ≤ label
  std::vector<std::int32_t> count_;   ///< pixels per provisional label, then per root
  std::vector<std::uint8_t> keep_;    ///< per label + 1: its blob is larger than max_px (keep_[0]: invalid, 0)
};

}  // namespace perception
}  // namespace nova
