#include <doctest.h>

#include <cmath>
#include <limits>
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

namespace {

/// A depth map of `far` m with a square patch of `near` m centred on pixel (x, y), half size `half` px.
std::vector<float> with_patch(const geometry::PinholeIntrinsics& K, float far, float near, int x, int y, int half) {
  std::vector<float> d(static_cast<size_t>(K.width) * K.height, far);
  for (int r = y - half; r <= y + half; ++r)
    for (int c = x - half; c <= x + half; ++c) d[static_cast<size_t>(r) * K.width + c] = near;
  return d;
}

}  // namespace

TEST_CASE("plan corridor: a point near the planned path is kept wherever it lies in the image") {
  geometry::PinholeIntrinsics K;
  geometry::CameraExtrinsics E;
  E.t_BC = Vec3::Zero();
  CollisionSettings s;
  s.corridor = CorridorCentre::Plan;
  CollisionPointSelector sel(K, E, s);
  // Level drone at the origin of T looking along +x (body forward): a patch 8 m ahead, 150 px left of the principal
  // point, i.e. ≈ 3.7 m to the left: far outside the seed's 0.4 m optical-axis tube.
  const int px = static_cast<int>(K.cx) - 150, py = static_cast<int>(K.cy);
  std::vector<float> d = with_patch(K, 19.0f, 8.0f, px, py, 4);
  const ImageView view{d.data(), K.height, K.width};
  const Vec3 v_C(0, 0, 10);
  const Vec3 seen = geometry::body_point_to_target(
      Quat::Identity(), Vec3::Zero(), geometry::camera_to_body(E, geometry::back_project(K, px, py, 8.0)));
  REQUIRE(seen.y() > 3.0);

  CHECK(sel.select(view, v_C, Quat::Identity(), Vec3::Zero()).corridor_used == CorridorCentre::OpticalAxis);

  SelectionScope toward;  // a path that swerves left through the patch
  toward.path_T = {Vec3::Zero(), Vec3(4, seen.y() * 0.5, 0), Vec3(8, seen.y(), 0)};
  toward.path_radius_m = 1.0;
  const ObstaclePoints& hit = sel.select(view, v_C, Quat::Identity(), Vec3::Zero(), toward);
  CHECK(hit.corridor_used == CorridorCentre::Plan);
  REQUIRE(!hit.points.empty());
  for (const ObstaclePoint& p : hit.points) CHECK(p.depth_m == doctest::Approx(8.0));
  CHECK((hit.points.front().p_T - seen).norm() < 0.2);

  SelectionScope straight;  // straight ahead: the patch is 3.7 m from it, the far wall lies beyond 1 m of it
  straight.path_T = {Vec3::Zero(), Vec3(8, 0, 0)};
  straight.path_radius_m = 1.0;
  const ObstaclePoints& miss = sel.select(view, v_C, Quat::Identity(), Vec3::Zero(), straight);
  for (const ObstaclePoint& p : miss.points) CHECK(p.depth_m != doctest::Approx(8.0));
}

TEST_CASE("scope exclusions act before the cell minima: the obstacle behind the target is found") {
  geometry::PinholeIntrinsics K;
  geometry::CameraExtrinsics E;
  E.t_BC = Vec3::Zero();
  CollisionSettings s;
  s.robot_qx_m = 4.0;
  s.robot_qy_m = 4.0;
  s.k = 1;
  CollisionPointSelector sel(K, E, s);
  // The target's patch 5 m ahead on the axis in front of a wall at 9 m; the drone 5 m behind T's origin.
  const int cx = static_cast<int>(K.cx), cy = static_cast<int>(K.cy);
  std::vector<float> d = with_patch(K, 9.0f, 5.0f, cx, cy, 30);
  const ImageView view{d.data(), K.height, K.width};
  const Vec3 p_T(-5, 0, 0), v_C(0, 0, 5);
  const ObstaclePoints& plain = sel.select(view, v_C, Quat::Identity(), p_T);
  REQUIRE(plain.points.size() == 1);
  CHECK(plain.points.front().depth_m == doctest::Approx(5.0));

  SelectionScope sphere;
  sphere.exclude_radius_m = 1.0;
  const ObstaclePoints& out = sel.select(view, v_C, Quat::Identity(), p_T, sphere);
  REQUIRE(out.points.size() == 1);
  CHECK(out.points.front().depth_m == doctest::Approx(9.0));
  CHECK(out.n_excluded_px > 0);
  CHECK(out.corridor_used == CorridorCentre::OpticalAxis);

  // The box widens the sphere to 2 exclude_radius_m on the target's pixels: a 0.3 m sphere leaves the patch's
  // rim (up to 0.58 m from T's origin), the box around it takes the rim too.
  SelectionScope box;
  box.exclude_radius_m = 0.3;
  CHECK(sel.select(view, v_C, Quat::Identity(), p_T, box).points.front().depth_m == doctest::Approx(5.0));
  box.exclude_x0 = cx - 31;
  box.exclude_x1 = cx + 32;
  box.exclude_y0 = cy - 31;
  box.exclude_y1 = cy + 32;
  CHECK(sel.select(view, v_C, Quat::Identity(), p_T, box).points.front().depth_m == doctest::Approx(9.0));
  // A pole 3 m in front of the drone, inside the target's box, is no part of the target: it is kept.
  std::vector<float> pole = d;
  for (int r = cy - 30; r <= cy + 30; ++r) pole[static_cast<size_t>(r) * K.width + cx] = 3.0f;
  CHECK(sel.select(ImageView{pole.data(), K.height, K.width}, v_C, Quat::Identity(), p_T, box)
            .points.front()
            .depth_m == doctest::Approx(3.0));

  SelectionScope ground;  // everything at or below 10 m up is "ground": nothing is left
  ground.min_z_T = 10.0;
  CHECK(sel.select(view, v_C, Quat::Identity(), p_T, ground).points.empty());
}

TEST_CASE("scope validation") {
  geometry::PinholeIntrinsics K;
  geometry::CameraExtrinsics E;
  CollisionPointSelector sel(K, E);
  std::vector<float> d(static_cast<size_t>(K.width) * K.height, 4.0f);
  const ImageView view{d.data(), K.height, K.width};
  SelectionScope bad;
  bad.path_radius_m = -1.0;
  CHECK_THROWS_AS(sel.select(view, Vec3(0, 0, 1), Quat::Identity(), Vec3::Zero(), bad), std::invalid_argument);
  bad = SelectionScope();
  bad.path_T = {Vec3(0, std::nan(""), 0)};
  CHECK_THROWS_AS(sel.select(view, Vec3(0, 0, 1), Quat::Identity(), Vec3::Zero(), bad), std::invalid_argument);
  bad = SelectionScope();
  bad.min_z_T = std::numeric_limits<double>::infinity();
  CHECK_THROWS_AS(sel.select(view, Vec3(0, 0, 1), Quat::Identity(), Vec3::Zero(), bad), std::invalid_argument);
  bad = SelectionScope();
  bad.min_z_per_depth2 = -1e-3;
  CHECK_THROWS_AS(sel.select(view, Vec3(0, 0, 1), Quat::Identity(), Vec3::Zero(), bad), std::invalid_argument);
}
