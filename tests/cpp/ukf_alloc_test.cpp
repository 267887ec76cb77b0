// The UKF's hot paths (predict, on-time and delayed updates, re-propagation) do not allocate: every heap
// allocation of this test program is counted through a replaced global operator new.
#include <doctest.h>

#include <atomic>
#include <cstdlib>
#include <new>

#include "nova/estimation/ukf.hpp"
#include "nova/geometry/quaternion.hpp"

#include "alloc_counter.hpp"

using namespace nova;
using namespace nova::estimation;

TEST_CASE("predict and updates (on-time, delayed, gated, rejected) allocate nothing") {
  UkfSettings s;
  s.vision_noise_model = VisionNoiseModel::kRange;
  const long before_construction = g_allocations.load();
  Ukf f(s);
  CHECK(g_allocations.load() > before_construction);  // the history buffer is allocated here, once
  UkfState x0;
  x0.p_T = Vec3(-8.0, 0.0, 3.0);
  f.initialize(0.0, x0);
  const Vec3 f_B(0.0, 0.0, 9.81), w_B(0.0, 0.0, 0.3);  // level, yawing: the target stays where it is
  double t = 0.0;
  for (int k = 0; k < 300; ++k) {  // fill and wrap the ring buffer
    f.predict(t += 0.005, f_B, w_B);
    if (k % 4 == 0) f.update_attitude(t, geometry::to_wxyz(geometry::yaw_quat(0.3 * t)));
  }
  const long start = g_allocations.load();
  int applied = 0;
  for (int k = 0; k < 2000; ++k) {
    f.predict(t += 0.005, f_B, w_B);
    if (k % 6 == 0) applied += f.update_position(t - 0.04, x0.p_T) == UkfStatus::kApplied;
    if (k % 4 == 0) f.update_attitude(t, geometry::to_wxyz(geometry::yaw_quat(0.3 * t)));
    if (k % 50 == 0) {
      f.update_position(t, x0.p_T + Vec3(0.0, 5.0, 0.0));     // gated
      f.update_position(t - 10.0, x0.p_T);                     // too old
      f.predict(t, Vec3(NAN, 0.0, 0.0), w_B);                  // rejected
      f.update_position(t, x0.p_T, Mat3::Identity() * 0.01);   // explicit covariance
    }
  }
  CHECK(g_allocations.load() == start);
  CHECK(applied == 334);
  CHECK(f.counters().gated == 40);
  CHECK(f.counters().dropped_too_old == 40);
  CHECK(f.state().v_T.norm() < 0.1);
}
