/// The perception hot paths do not allocate once their buffers are sized: every global operator new in this
/// binary is counted.
#include <doctest.h>

#include <atomic>
#include <cstdlib>
#include <new>
#include <vector>

#include "nova/perception/perception.hpp"

#include "alloc_counter.hpp"

using namespace nova;
using namespace nova::perception;

TEST_CASE("histogram, depth completion and collision points do not allocate per frame") {
  geometry::PinholeIntrinsics K;
  geometry::CameraExtrinsics E;
  const int H = K.height, W = K.width;
  std::vector<float> depth(static_cast<size_t>(H) * W), rel(depth.size()), out(depth.size());
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W; ++x) {
      const float d = 2.0f + 6.0f * y / H + ((x * 7 + y * 3) % 97 == 0 ? 9.0f : 0.0f);
      depth[static_cast<size_t>(y) * W + x] = (x + y) % 23 == 0 ? 0.0f : d;
      rel[static_cast<size_t>(y) * W + x] = 1.0f / d;
    }
  const ImageView dv{depth.data(), H, W}, rv{rel.data(), H, W};
  const MutableImageView ov{out.data(), H, W};
  HistogramDepthEstimator hist;
  DepthCompletion dc;
  CollisionPointSelector sel(K, E);
  dc.complete(dv, rv, ov);  // first frame sizes the buffers
  const long before = g_allocations.load();
  for (int i = 0; i < 3; ++i) {
    CHECK(hist.estimate(dv, PixelBox{320, 240, 120, 240}).valid());
    CHECK(dc.complete(dv, rv, ov).status == FitStatus::Ok);
    sel.select(dv, Vec3(0.2, 0.1, 2.0), Quat::Identity(), Vec3::Zero());
    sel.select(dv, Vec3::Zero(), Quat::Identity(), Vec3::Zero());
  }
  CHECK(g_allocations.load() == before);
  std::vector<int> control(10);  // the counter does see allocations
  CHECK(g_allocations.load() > before);
}
