#include <doctest.h>

#include <cmath>
#include <limits>
#include <random>
#include <stdexcept>
#include <vector>

#include "nova/sim/raycast.hpp"
#include "nova/sim/stereo.hpp"

using namespace nova;
using namespace nova::sim;

namespace {

Primitive box(double x, double y, double z, double hx, double hy, double hz, double yaw) {
  Primitive p;
  p.kind = PrimitiveKind::kBox;
  p.centre_W = {x, y, z};
  p.half = {hx, hy, hz};
  p.yaw = yaw;
  return p;
}

Primitive cylinder(double x, double y, double r, double z0, double z1) {
  Primitive p;
  p.kind = PrimitiveKind::kCylinder;
  p.centre_W = {x, y, 0.5 * (z0 + z1)};
  p.half = {r, r, 0.5 * (z1 - z0)};
  return p;
}

std::vector<Primitive> random_scene(std::mt19937& rng, int n) {
  std::uniform_real_distribution<double> pos(-20.0, 20.0), ext(0.1, 2.0), ang(-3.2, 3.2);
  std::vector<Primitive> prims;
  for (int i = 0; i < n; ++i) {
    if (i % 2 == 0) {
      const double z0 = std::abs(pos(rng)) * 0.1;
      prims.push_back(cylinder(pos(rng), pos(rng), ext(rng), z0, z0 + 4.0 * ext(rng)));
    } else {
      prims.push_back(box(pos(rng), pos(rng), ext(rng) * 2.0, ext(rng), ext(rng), ext(rng), ang(rng)));
    }
  }
  return prims;
}

// Camera looking along +x of W (optical z = W x, optical x = −W y, optical y = −W z).
Eigen::Matrix3d look_east() {
  Eigen::Matrix3d R;
  R << 0, 0, 1, -1, 0, 0, 0, -1, 0;
  return R;
}

}  // namespace

TEST_CASE("ray hits on boxes and cylinders are where the surfaces are") {
  const Scene s({box(10, 0, 1, 1, 2, 1, 0.0), box(10, 0, 1, 1, 2, 1, M_PI / 2), cylinder(10, 0, 0.5, 0, 3)});
  const Eigen::Vector3d o(0, 0, 1), d(1, 0, 0);
  CHECK(s.ray_hit(0, o, d, 0.05) == doctest::Approx(9.0));   // front face at x = 9
  CHECK(s.ray_hit(1, o, d, 0.05) == doctest::Approx(8.0));   // turned 90°: the 2 m half extent faces the ray
  CHECK(s.ray_hit(2, o, d, 0.05) == doctest::Approx(9.5));   // side of the cylinder
  CHECK(std::isinf(s.ray_hit(0, o, Eigen::Vector3d(-1, 0, 0), 0.05)));  // behind
  CHECK(std::isinf(s.ray_hit(0, Eigen::Vector3d(10, 0, 1), d, 0.05)));  // from inside: no hit beyond t_min
  // Straight down onto the cylinder's top cap.
  CHECK(s.ray_hit(2, Eigen::Vector3d(10.2, 0, 5), Eigen::Vector3d(0, 0, -1), 0.05) == doctest::Approx(2.0));
  CHECK(std::isinf(s.ray_hit(2, Eigen::Vector3d(10.6, 0, 5), Eigen::Vector3d(0, 0, -1), 0.05)));
  CHECK(s.distance(0, Eigen::Vector3d(0, 0, 1)) == doctest::Approx(9.0));
  CHECK(s.distance(2, Eigen::Vector3d(10, 0, 1.5)) == doctest::Approx(-0.5));  // inside: negative
}

TEST_CASE("random rays: a hit lies on the surface and nothing is hit earlier") {
  std::mt19937 rng(7);
  const Scene s(random_scene(rng, 40));
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  int hits = 0, early = 0, on_surface = 0;
  for (int trial = 0; trial < 300; ++trial) {
    const Eigen::Vector3d o(25.0 * u(rng), 25.0 * u(rng), 3.0 + 2.0 * u(rng));
    const Eigen::Vector3d d = Eigen::Vector3d(u(rng), u(rng), 0.3 * u(rng)).normalized();
    for (int i = 0; i < s.size(); ++i) {
      if (s.distance(i, o) <= 0.0) continue;  // start outside
      const double t = s.ray_hit(i, o, d, 0.05);
      if (std::isinf(t)) {
        for (double tt = 0.1; tt < 60.0; tt += 0.02) early += s.distance(i, o + tt * d) < -1e-9;
        continue;
      }
      ++hits;
      on_surface += std::abs(s.distance(i, o + t * d)) < 1e-7;
      for (double tt = 0.06; tt < t - 1e-6; tt += 0.02) early += s.distance(i, o + tt * d) < -1e-9;
    }
  }
  CHECK(hits > 100);
  CHECK(on_surface == hits);
  CHECK(early == 0);
}

TEST_CASE("clearance through the grid equals the brute-force minimum") {
  std::mt19937 rng(3);
  const Scene s(random_scene(rng, 60), SceneSettings{4.0, 3.0});
  std::uniform_real_distribution<double> u(-60.0, 60.0), z(0.0, 6.0);
  for (int k = 0; k < 3000; ++k) {
    const Eigen::Vector3d p(u(rng), u(rng), z(rng));
    double brute = std::numeric_limits<double>::infinity();
    for (int i = 0; i < s.size(); ++i) brute = std::min(brute, s.distance(i, p));
    REQUIRE(s.clearance(p) == brute);
  }
  CHECK(std::isinf(Scene({}).clearance(Eigen::Vector3d::Zero())));
}

TEST_CASE("bad scenes are rejected") {
  CHECK_THROWS_AS(Scene({box(0, 0, 0, 0.0, 1, 1, 0)}), std::invalid_argument);
  CHECK_THROWS_AS(Scene({box(NAN, 0, 0, 1, 1, 1, 0)}), std::invalid_argument);
  CHECK_THROWS_AS(Scene({}, SceneSettings{0.0, 1.0}), std::invalid_argument);
}

TEST_CASE("cast: per-ray nearest of ground and candidates, rectangles and mask respected") {
  const Scene s({box(10, 0, 1, 0.5, 1, 1, 0.2), cylinder(6, 1.0, 0.3, 0, 2)});
  CastProblem pb;
  pb.p_WC = {0, 0, 1.5};
  pb.R_WC = look_east();
  const int nx = 40, ny = 30;
  pb.xs.resize(nx);
  pb.ys.resize(ny);
  for (int i = 0; i < nx; ++i) pb.xs[i] = 8.0 * i + 3.5;
  for (int j = 0; j < ny; ++j) pb.ys[j] = 16.0 * j + 3.5;
  pb.idx.resize(2);
  pb.idx << 0, 1;
  pb.rects.resize(2, 4);
  pb.rects.row(0) << -1e3, 1e3, -1e3, 1e3;
  pb.rects.row(1) << -1e3, 1e3, -1e3, 1e3;
  CastResult res;
  s.cast(pb, res);
  int n_box = 0, n_cyl = 0, n_ground = 0;
  for (int j = 0; j < ny; ++j) {
    for (int i = 0; i < nx; ++i) {
      const double a = (pb.xs[i] - pb.K.cx) / pb.K.fx, b = (pb.ys[j] - pb.K.cy) / pb.K.fy;
      const Eigen::Vector3d D = pb.R_WC * Eigen::Vector3d(a, b, 1.0);
      double want = D.z() < -1e-9 ? -pb.p_WC.z() / D.z() : std::numeric_limits<double>::infinity();
      int id = -1;
      for (int k = 0; k < 2; ++k) {
        const double t = s.ray_hit(k, pb.p_WC, D, pb.t_min);
        if (t <= want && std::isfinite(t)) {
          want = t;
          id = k;
        }
      }
      const long r = j * nx + i;
      CHECK(res.hit[r] == id);
      if (std::isfinite(want)) CHECK(res.depth[r] == doctest::Approx(want).epsilon(1e-12));
      n_box += id == 0;
      n_cyl += id == 1;
      n_ground += id == -1 && std::isfinite(want);
    }
  }
  CHECK(n_box > 5);
  CHECK(n_cyl > 5);
  CHECK(n_ground > 100);
  // A rectangle that excludes every pixel, and a mask that excludes every ray: only the ground remains.
  CastProblem none = pb;
  none.rects.row(0) << 1e3, 2e3, 1e3, 2e3;
  none.mask.assign(nx * ny, 0);
  CastResult r2;
  s.cast(none, r2);
  CHECK((r2.hit.array() == -1).all());
  none.idx[0] = 5;
  CHECK_THROWS_AS(s.cast(none, r2), std::invalid_argument);
}

TEST_CASE("visible: in front and near, not behind or beyond the radius") {
  const Scene s({box(10, 0, 1, 0.5, 0.5, 1, 0), box(-10, 0, 1, 0.5, 0.5, 1, 0), box(60, 0, 1, 0.5, 0.5, 1, 0),
                 box(0.3, 0, 1.5, 1.0, 1.0, 1.0, 0)});  // the last straddles the near plane
  Eigen::VectorXi idx;
  PixelRects rects;
  Eigen::VectorXd dist;
  const geometry::PinholeIntrinsics K;
  const int n = s.visible(Eigen::Vector3d(0, 0, 1.5), look_east(), K, 45.0, 0.05, idx, rects, dist);
  REQUIRE(n == 2);
  CHECK(idx[0] == 0);
  CHECK(idx[1] == 3);
  // Box 0 spans y ∈ [−0.5, 0.5] at x = 9.5 … 10.5: u = cx ± fx·0.5/9.5 at its nearest face.
  CHECK(rects(0, 0) == doctest::Approx(K.cx - K.fx * 0.5 / 9.5));
  CHECK(rects(0, 1) == doctest::Approx(K.cx + K.fx * 0.5 / 9.5));
  CHECK(dist[0] == doctest::Approx(10.0 - std::sqrt(0.5)));
  CHECK(rects(1, 0) == doctest::Approx(-2.0));  // clipped
}

TEST_CASE("stereo kernel: range limits, noise scale, low-texture holes, occlusion shadow") {
  const int h = 2, w = 30;
  std::vector<float> z(h * w, 5.0f), thin(h * w, 0.0f), normal(h * w, 1.0f), blob(h * w, 0.5f), out(h * w),
      disp(h * w);
  std::vector<std::uint8_t> lt(h * w, 0);
  for (int c = 20; c < w; ++c) z[c] = 2.0f;  // row 0: foreground on the right
  z[w + 0] = std::numeric_limits<float>::infinity();
  z[w + 1] = 25.0f;
  z[w + 2] = 0.1f;
  lt[w + 3] = 1;  // 0.5 < 0.25 + 0.04·5 = 0.45? no: kept
  lt[w + 4] = 1;
  blob[w + 4] = 0.1f;  // hole
  StereoSettings s;
  s.fb = static_cast<float>(325.2 * 0.095);
  s.noise_gain = static_cast<float>(0.08 / (325.2 * 0.095));
  StereoImage im{h, w, 1, z.data(), lt.data(), thin.data(), normal.data(), blob.data(), w, 1, out.data(), disp.data()};
  apply_stereo(s, im);
  CHECK(out[w + 0] == 0.0f);
  CHECK(out[w + 1] == 0.0f);
  CHECK(out[w + 2] == 0.0f);
  CHECK(out[w + 3] > 0.0f);
  CHECK(out[w + 4] == 0.0f);
  CHECK(out[w + 10] == doctest::Approx(5.0 + 25.0 * 0.08 / (325.2 * 0.095)).epsilon(1e-5));
  // Disparity 15.4 px at 2 m vs 6.2 px at 5 m: a 9.3 px jump shadows up to 8 px left of the foreground.
  int shadow = 0;
  for (int c = 0; c < 20; ++c) shadow += out[c] == 0.0f;
  CHECK(shadow == 8);
  for (int c = 12; c < 20; ++c) CHECK(out[c] == 0.0f);
  CHECK(out[20] > 0.0f);
}

TEST_CASE("pixel noise on an upsampled map: own draw per pixel, holes kept, range checked, strided field") {
  const int h = 2, w = 4;
  std::vector<float> z = {5.0f, 5.0f, 5.0f, 5.0f, std::numeric_limits<float>::infinity(), 19.99f, 0.302f, 5.0f};
  std::vector<float> out = {4.9f, 4.9f, 0.0f, 4.9f, 4.9f, 19.9f, 0.35f, 4.9f};  // the coarse model's values
  // Field of 2 × 8 floats read at column stride 2: per-pixel draws +1, −1, +2, −2, …
  std::vector<float> field(16, 0.0f);
  const float draws[8] = {1.0f, -1.0f, 2.0f, -2.0f, 1.0f, 30.0f, -30.0f, 0.0f};
  for (int i = 0; i < 8; ++i) field[(i / w) * 8 + (i % w) * 2] = draws[i];
  StereoSettings s;
  s.noise_gain = static_cast<float>(0.08 / (325.2 * 0.095));
  add_pixel_noise(s, h, w, z.data(), field.data(), 8, 2, out.data());
  const float k = s.noise_gain;
  CHECK(out[0] == 5.0f + 5.0f * 5.0f * k * 1.0f);
  CHECK(out[1] == 5.0f + 5.0f * 5.0f * k * -1.0f);
  CHECK(out[2] == 0.0f);  // a hole stays a hole
  CHECK(out[3] == 5.0f + 5.0f * 5.0f * k * -2.0f);
  CHECK(out[4] == 0.0f);  // nothing hit
  CHECK(out[5] == 0.0f);  // pushed beyond z_max by its draw
  CHECK(out[6] == 0.0f);  // pushed below z_min
  CHECK(out[7] == 5.0f);  // a zero draw: the true depth, not the coarse model's
  CHECK_THROWS_AS(add_pixel_noise(s, 0, w, z.data(), field.data(), 8, 2, out.data()), std::invalid_argument);
  CHECK_THROWS_AS(add_pixel_noise(s, h, w, nullptr, field.data(), 8, 2, out.data()), std::invalid_argument);
}
