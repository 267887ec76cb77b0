#include <doctest.h>

#include <cmath>
#include <random>

#include "finite_diff.hpp"
#include "nova/geometry/camera.hpp"
#include "nova/geometry/frames.hpp"
#include "nova/geometry/quaternion.hpp"

using namespace nova;
using namespace nova::geometry;

namespace {
bool near(const Vec3& a, const Vec3& b, double tol = 1e-12) { return (a - b).norm() < tol; }
}  // namespace

TEST_CASE("quaternions are [w, x, y, z] and Hamilton") {
  const Quat q = from_wxyz(Vec4(0.0, 0.0, 0.0, 1.0));  // 180° about z
  CHECK(q.w() == doctest::Approx(0.0));
  CHECK(q.z() == doctest::Approx(1.0));
  CHECK(near(rotate(q, Vec3(1, 0, 0)), Vec3(-1, 0, 0)));
  // Hamilton: i * j = k.
  const Quat i(0, 1, 0, 0), j(0, 0, 1, 0);
  CHECK(near(to_wxyz(i * j).tail<3>(), Vec3(0, 0, 1)));
  CHECK(to_wxyz(i * j)[0] == doctest::Approx(0.0));
  // 90° about z maps x to y (active rotation).
  CHECK(near(rotate(yaw_quat(M_PI / 2), Vec3(1, 0, 0)), Vec3(0, 1, 0)));
}

TEST_CASE("from_wxyz normalises and rejects bad input") {
  const Quat q = from_wxyz(Vec4(2.0, 0.0, 0.0, 0.0));
  CHECK(q.norm() == doctest::Approx(1.0));
  CHECK_THROWS_AS(from_wxyz(Vec4(0, 0, 0, 0)), std::invalid_argument);
  CHECK_THROWS_AS(from_wxyz(Vec4(NAN, 0, 0, 1)), std::invalid_argument);
}

TEST_CASE("the seed extrinsic q_BC maps the optical frame to FLU body") {
  const CameraExtrinsics ext;  // seed defaults
  CHECK(ext.q_BC.norm() == doctest::Approx(1.0));
  CHECK(near(rotate(ext.q_BC, Vec3(0, 0, 1)), Vec3(1, 0, 0)));   // optical axis → forward
  CHECK(near(rotate(ext.q_BC, Vec3(1, 0, 0)), Vec3(0, -1, 0)));  // camera right → body −y
  CHECK(near(rotate(ext.q_BC, Vec3(0, 1, 0)), Vec3(0, 0, -1)));  // camera down → body −z
  // Full transform includes t_BC.
  CHECK(near(camera_to_body(ext, Vec3(0, 0, 5)), Vec3(5.061, 0.047, -0.065)));
  CHECK(near(body_to_camera(ext, camera_to_body(ext, Vec3(0.3, -0.2, 7))), Vec3(0.3, -0.2, 7)));
}

TEST_CASE("pinhole back-projection follows the seed equation and inverts project") {
  const PinholeIntrinsics K;  // seed defaults
  const Vec3 p = back_project(K, 400.0, 100.0, 8.0);
  CHECK(p.x() == doctest::Approx((400.0 - 323.1) * 8.0 / 325.2));
  CHECK(p.y() == doctest::Approx((100.0 - 246.9) * 8.0 / 430.9));
  CHECK(p.z() == doctest::Approx(8.0));
  const Eigen::Vector2d px = project(K, p);
  CHECK(px.x() == doctest::Approx(400.0));
  CHECK(px.y() == doctest::Approx(100.0));
  CHECK(unit_ray(K, K.cx, K.cy).isApprox(Vec3(0, 0, 1)));
  PinholeIntrinsics bad = K;
  bad.fx = -1.0;
  CHECK_THROWS_AS(bad.validate(), std::invalid_argument);
}

TEST_CASE("target frame: the robot sits at -(q_TB * target_B)") {
  // Level drone, target 10 m straight ahead: the robot is 10 m behind the target along −x of T.
  CHECK(near(robot_in_target(Quat::Identity(), Vec3(10, 0, 0)), Vec3(-10, 0, 0)));
  // Drone yawed +90°: body forward is T's +y, so the robot is at −10 y.
  CHECK(near(robot_in_target(yaw_quat(M_PI / 2), Vec3(10, 0, 0)), Vec3(0, -10, 0), 1e-12));
  // A point in B goes to T consistently with the robot position.
  const Quat q = exp(Vec3(0.1, -0.2, 0.3));
  const Vec3 target_B(6, 1, -2);
  const Vec3 p_T = robot_in_target(q, target_B);
  CHECK(near(body_point_to_target(q, p_T, target_B), Vec3::Zero(), 1e-12));
}

TEST_CASE("exp/log round-trip, double cover and yaw helpers on seeded random inputs") {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-3.0, 3.0);
  for (int k = 0; k < 200; ++k) {
    Vec3 r(u(rng), u(rng), u(rng));
    if (r.norm() > M_PI - 1e-3) r *= (M_PI - 1e-3) / r.norm();
    if (k == 0) r.setZero();
    if (k == 1) r = Vec3(1e-9, -2e-9, 3e-9);
    const Quat q = exp(r);
    CHECK(q.norm() == doctest::Approx(1.0));
    CHECK(near(log(q), r, 1e-9));
    const Quat neg(-q.w(), -q.x(), -q.y(), -q.z());
    CHECK(near(log(neg), r, 1e-9));
    // yaw_only keeps the yaw and removes roll/pitch.
    const Quat y = yaw_only(q);
    CHECK(yaw(y) == doctest::Approx(yaw(q)).epsilon(1e-9));
    CHECK(std::abs(pitch(y)) < 1e-12);
    CHECK(std::abs(roll(y)) < 1e-12);
  }
  CHECK(yaw(yaw_quat(0.7)) == doctest::Approx(0.7));
}

TEST_CASE("d/dr exp(r) ⊙ v matches finite differences at zero: -skew(v)") {
  const Vec3 v(0.3, -1.2, 2.0);
  auto f = [&](const Eigen::VectorXd& r) -> Eigen::VectorXd { return exp(Vec3(r)) * v; };
  const Eigen::MatrixXd J = nova::testing::numeric_jacobian(f, Eigen::VectorXd::Zero(3));
  CHECK(nova::testing::relative_error(J, -skew(v)) < 1e-7);
  CHECK(near(skew(Vec3(1, 2, 3)) * Vec3(-1, 0.5, 4), Vec3(1, 2, 3).cross(Vec3(-1, 0.5, 4))));
}
