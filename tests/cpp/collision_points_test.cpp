#include <doctest.h>

#include <cmath>
#include <stdexcept>
#include <vector>

#include "nova/perception/collision_points.hpp"

using namespace nova;
using namespace nova::perception;

TEST_CASE("a wall ahead: sorted TTCs inside the corridor, frames through geometry") {
  geometry::PinholeIntrinsics K;
  geometry::CameraExtrinsics E;
  std::vector<float> d(static_cast<size_t>(K.width) * K.height, 4.0f);
  CollisionSettings s;
  s.robot_qx_m = 3.0;
  s.robot_qy_m = 2.0;
  CollisionPointSelector sel(K, E, s);
  const Quat q = geometry::yaw_quat(0.3);
  const Vec3 p_T(-5, 1, 2), v(0.0, 0.0, 2.0);
  const ObstaclePoints& out = sel.select(ImageView{d.data(), K.height, K.width}, v, q, p_T);
  REQUIRE(!out.points.empty());
  CHECK(out.points.size() <= 10);
  CHECK(out.mode == RankingMode::Ttc);
  CHECK(out.points.front().ttc_s == doctest::Approx(2.0).epsilon(1e-3));
  for (size_t i = 0; i < out.points.size(); ++i) {
    const ObstaclePoint& p = out.points[i];
    if (i > 0) CHECK(p.ttc_s >= out.points[i - 1].ttc_s);
    CHECK(std::fabs(p.x - K.cx) <= 0.5 * s.robot_qx_m * K.fx / p.depth_m);
    const Vec3 r = geometry::unit_ray(K, p.x, p.y);
    CHECK(p.ttc_s == doctest::Approx(p.depth_m / v.dot(r)).epsilon(1e-12));
    CHECK((p.p_B - geometry::camera_to_body(E, p.p_C)).norm() < 1e-12);
    CHECK((p.p_T - geometry::body_point_to_target(q, p_T, p.p_B)).norm() < 1e-12);
  }
}

TEST_CASE("moving away gives nothing; hovering ranks by depth") {
  geometry::PinholeIntrinsics K;
  geometry::CameraExtrinsics E;
  std::vector<float> d(static_cast<size_t>(K.width) * K.height, 6.0f);
  d[static_cast<size_t>(250) * K.width + 322] = 1.5f;
  CollisionPointSelector sel(K, E);
  const ImageView view{d.data(), K.height, K.width};
  CHECK(sel.select(view, Vec3(0, 0, -1), Quat::Identity(), Vec3::Zero()).points.empty());
  const ObstaclePoints& hover = sel.select(view, Vec3::Zero(), Quat::Identity(), Vec3::Zero());
  REQUIRE(!hover.points.empty());
  CHECK(hover.mode == RankingMode::Depth);
  CHECK(std::isinf(hover.points.front().ttc_s));
  CHECK(hover.points.front().depth_m == doctest::Approx(1.5));
}

TEST_CASE("grid and settings validation") {
  geometry::PinholeIntrinsics K;
  geometry::CameraExtrinsics E;
  CollisionSettings s;
  s.cell_px = 64;
  CollisionPointSelector sel(K, E, s);
  CHECK(sel.grid_cols() == 10);
  CHECK(sel.grid_rows() == 8);
  s = CollisionSettings();
  s.grid_cols = 1000;
  CHECK_THROWS_AS(CollisionPointSelector(K, E, s), std::invalid_argument);
  CollisionPointSelector ok(K, E);
  std::vector<float> small(100, 1.0f);
  CHECK_THROWS_AS(ok.select(ImageView{small.data(), 10, 10}, Vec3(0, 0, 1), Quat::Identity(), Vec3::Zero()),
                  std::invalid_argument);
}
