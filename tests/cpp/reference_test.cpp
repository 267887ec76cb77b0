#include <doctest.h>

#include <cmath>
#include <limits>
#include <stdexcept>

#include "nova/control/reference.hpp"

using namespace nova::control;

namespace {

const Eigen::Vector4d kLevel(1.0, 0.0, 0.0, 0.0);

RefMatrix reference(const Eigen::Vector3d& p_T, const Eigen::Vector2d& goal_direction) {
  ReferenceSettings s;
  RefMatrix out;
  // 5 s after the start: past the 1 s ramp, every row is the goal.
  make_reference(p_T, kLevel, std::numeric_limits<double>::quiet_NaN(), 5.0, s, out, Eigen::Vector3d::Zero(), 0.0,
                 0.0, goal_direction);
  return out;
}

}  // namespace

TEST_CASE("the goal lies at d_safe on the line of sight without a goal direction") {
  const RefMatrix r = reference(Eigen::Vector3d(-9.0, 3.0, 1.0), Eigen::Vector2d::Zero());
  const Eigen::Vector2d los = Eigen::Vector2d(-9.0, 3.0).normalized();
  for (int k = 0; k < r.rows(); ++k) {
    CHECK(r(k, kIp + 0) == doctest::Approx(6.0 * los[0]));
    CHECK(r(k, kIp + 1) == doctest::Approx(6.0 * los[1]));
  }
}

TEST_CASE("a goal direction moves the goal along it, still at d_safe, whatever its length") {
  const Eigen::Vector3d p(-9.0, 3.0, 1.0);
  const RefMatrix a = reference(p, Eigen::Vector2d(0.0, -2.5));
  const RefMatrix b = reference(p, Eigen::Vector2d(0.0, -0.01));
  CHECK(a(0, kIp + 0) == doctest::Approx(0.0).epsilon(1e-12));
  CHECK(a(0, kIp + 1) == doctest::Approx(-6.0));
  CHECK((a - b).cwiseAbs().maxCoeff() < 1e-12);
  // Only the goal moves: the yaw reference (line of sight without a pixel) and the height are the same.
  const RefMatrix los = reference(p, Eigen::Vector2d::Zero());
  CHECK((a.block(0, kIq, a.rows(), 4) - los.block(0, kIq, a.rows(), 4)).cwiseAbs().maxCoeff() < 1e-12);
  CHECK(a(0, kIp + 2) == doctest::Approx(los(0, kIp + 2)));
}

TEST_CASE("a non-finite goal direction is refused") {
  ReferenceSettings s;
  RefMatrix out;
  const double nan = std::numeric_limits<double>::quiet_NaN();
  CHECK_THROWS_AS(make_reference(Eigen::Vector3d(-6.0, 0.0, 0.0), kLevel, nan, 5.0, s, out, Eigen::Vector3d::Zero(),
                                 0.0, 0.0, Eigen::Vector2d(nan, 1.0)),
                  std::invalid_argument);
}
