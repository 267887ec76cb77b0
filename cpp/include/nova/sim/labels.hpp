#pragma once
/// Per-label pixel counts and bounding boxes of a segmentation image in one pass (the simulated detector and the
/// identity metric read these from the renderer's segmentation).

#include <cstdint>
#include <vector>

namespace nova {
namespace sim {

struct LabelBoxes {
  std::vector<std::int64_t> count;  ///< pixels per label 0 … K − 1
  std::vector<std::int64_t> box;    ///< K × 4 row-major [x0, x1, y0, y1] half-open px; (0, 0, 0, 0) when absent
};

/// Labels of an h × w image (row stride `row_stride` elements), all in [0, 2^31). K = max label + 1 (≥ 1).
/// Throws std::invalid_argument for a negative label.
void label_boxes(const std::int32_t* seg, long h, long w, long row_stride, LabelBoxes& out);

}  // namespace sim
}  // namespace nova
