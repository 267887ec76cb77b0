// Depth odometry: translation recovered on ray-cast planar scenes, rotation-only gives ~0, degeneracy reported,
// robustness to an independently moving patch, bad input, no allocation per call.
#include <doctest.h>

#include <Eigen/Eigenvalues>
#include <atomic>
#include <cmath>
#include <cstdlib>
#include <limits>
#include <new>
#include <random>
#include <vector>

#include "nova/estimation/depth_odometry.hpp"

#include "alloc_counter.hpp"

using namespace nova;
using namespace nova::estimation;
using perception::ImageView;
using perception::PixelRect;

namespace {

/// Plane n·X = d in T.
struct Plane {
  Vec3 n;
  double d;
};

/// A box-shaped yard in T: ground z = 0, walls x = 9, y = ±5, and a slanted panel, so all three directions are
/// observed. The body is at height ~1 m.
std::vector<Plane> yard() {
  return {{Vec3(0, 0, 1), 0.0}, {Vec3(1, 0, 0), 9.0}, {Vec3(0, 1, 0), 5.0}, {Vec3(0, -1, 0), 5.0},
          {Vec3(1, 1, 0).normalized(), 6.0}};
}

/// z-depth image of the planes seen by the camera of body pose (p_T, q_TB), 0 where nothing is hit within 30 m.
/// `noise` adds σ = noise · z² Gaussian depth noise.
std::vector<float> render(const std::vector<Plane>& planes, const Vec3& p_T, const Quat& q_TB,
                          const geometry::PinholeIntrinsics& K, const geometry::CameraExtrinsics& E, double noise = 0.0,
                          unsigned seed = 1) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> nd(0.0, 1.0);
  const Mat3 R_TC = q_TB.toRotationMatrix() * E.q_BC.toRotationMatrix();
  const Vec3 c = p_T + q_TB * E.t_BC;
  std::vector<float> out(static_cast<size_t>(K.width) * K.height, 0.0f);
  for (int y = 0; y < K.height; ++y)
    for (int x = 0; x < K.width; ++x) {
      const Vec3 d = R_TC * Vec3((x - K.cx) / K.fx, (y - K.cy) / K.fy, 1.0);
      double best = std::numeric_limits<double>::infinity();
      for (const Plane& pl : planes) {
        const double den = pl.n.dot(d);
        if (std::abs(den) < 1e-9) continue;
        const double lam = (pl.d - pl.n.dot(c)) / den;
        if (lam > 0.05 && lam < best) best = lam;
      }
      if (best < 30.0) {
        const double z = best + (noise > 0 ? noise * best * best * nd(rng) : 0.0);
        out[static_cast<size_t>(y) * K.width + x] = static_cast<float>(z);
      }
    }
  return out;
}

Quat ypr(double yaw, double pitch, double roll) {
  return Quat(Eigen::AngleAxisd(yaw, Vec3::UnitZ()) * Eigen::AngleAxisd(pitch, Vec3::UnitY()) *
              Eigen::AngleAxisd(roll, Vec3::UnitX()));
}

struct Fixture {
  geometry::PinholeIntrinsics K;
  geometry::CameraExtrinsics E;
  ImageView view(const std::vector<float>& d) const { return ImageView{d.data(), K.height, K.width}; }
};

}  // namespace

TEST_CASE("settings validate") {
  DepthOdometrySettings s;
  CHECK_NOTHROW(s.validate());
  s.stride_px = 0;
  CHECK_THROWS_AS(s.validate(), std::invalid_argument);
  s = DepthOdometrySettings();
  s.max_depth_m = s.min_depth_m;
  CHECK_THROWS_AS(s.validate(), std::invalid_argument);
  s = DepthOdometrySettings();
  s.prior_std_m = std::numeric_limits<double>::quiet_NaN();
  CHECK_THROWS_AS(s.validate(), std::invalid_argument);
}

TEST_CASE("a known translation is recovered with a known rotation") {
  Fixture f;
  DepthOdometry odo(f.K, f.E);
  const auto planes = yard();
  struct Case {
    Vec3 p0, dp;
    Quat q0, q1;
  };
  const Case cases[] = {
      {Vec3(0, 0, 1.0), Vec3(0.10, 0.0, 0.0), Quat::Identity(), Quat::Identity()},
      {Vec3(0.5, -0.3, 1.2), Vec3(0.12, -0.05, 0.03), ypr(0.3, 0.05, -0.02), ypr(0.33, 0.08, 0.0)},
      {Vec3(-1.0, 1.0, 0.8), Vec3(-0.02, 0.08, -0.04), ypr(0.6, -0.1, 0.05), ypr(0.55, -0.06, 0.02)},
  };
  for (const Case& c : cases) {
    const auto d0 = render(planes, c.p0, c.q0, f.K, f.E);
    const auto d1 = render(planes, c.p0 + c.dp, c.q1, f.K, f.E);
    const DepthOdometryResult& r = odo.estimate(f.view(d0), c.q0, f.view(d1), c.q1);
    CAPTURE(r.delta_p_T.transpose());
    CHECK(r.status == DepthOdometryStatus::kOk);
    CHECK((r.delta_p_T - c.dp).norm() < 3e-3);
    CHECK(r.n_inliers > 1000);
    // Λ symmetric positive definite, covariance its (regularised) inverse.
    CHECK((r.information_T - r.information_T.transpose()).norm() < 1e-9 * r.information_T.norm());
    CHECK(r.information_eigenvalues(0) > 0.0);
    CHECK(r.covariance_T.determinant() > 0.0);
    CHECK(r.time_us > 0.0);
  }
}

TEST_CASE("the guess does not bias a well-observed solution") {
  Fixture f;
  DepthOdometry odo(f.K, f.E);
  const auto planes = yard();
  const Vec3 p0(0, 0, 1), dp(0.3, 0.1, 0.0);
  const Quat q = ypr(0.1, 0.0, 0.0);
  const auto d0 = render(planes, p0, q, f.K, f.E), d1 = render(planes, p0 + dp, q, f.K, f.E);
  for (const Vec3& guess : {Vec3(0, 0, 0), Vec3(0.3, 0.1, 0.0), Vec3(0.5, -0.1, 0.1)}) {
    const DepthOdometryResult& r = odo.estimate(f.view(d0), q, f.view(d1), q, guess);
    CAPTURE(guess.transpose());
    CAPTURE(r.delta_p_T.transpose());
    CHECK((r.delta_p_T - dp).norm() < 5e-3);
  }
}

TEST_CASE("the normal-consistency check drops edge samples and keeps the plane interiors") {
  Fixture f;
  DepthOdometrySettings st;
  st.normal_consistency = 0.94;
  DepthOdometry checked(f.K, f.E, st), plain(f.K, f.E);
  const auto planes = yard();
  const Vec3 p0(0, 0, 1), dp(0.1, -0.05, 0.02);
  const Quat q = ypr(0.2, 0.02, 0.0);
  const auto d0 = render(planes, p0, q, f.K, f.E), d1 = render(planes, p0 + dp, q, f.K, f.E);
  const int n_plain = plain.estimate(f.view(d0), q, f.view(d1), q).n_samples;
  const DepthOdometryResult& r = checked.estimate(f.view(d0), q, f.view(d1), q);
  CHECK(r.n_samples < n_plain);          // samples next to the planes' intersections are gone
  CHECK(r.n_samples > 0.8 * n_plain);    // most are plane interiors
  CHECK((r.delta_p_T - dp).norm() < 3e-3);
  st.normal_consistency = 1.5;
  CHECK_THROWS_AS(st.validate(), std::invalid_argument);
}

TEST_CASE("rotation only gives ~zero translation") {
  Fixture f;
  DepthOdometry odo(f.K, f.E);
  const auto planes = yard();
  const Vec3 p0(0.2, 0.1, 1.0);
  const Quat q0 = ypr(0.2, 0.0, 0.0), q1 = ypr(0.26, 0.04, -0.03);  // ≈ 4° of rotation between frames
  const auto d0 = render(planes, p0, q0, f.K, f.E), d1 = render(planes, p0, q1, f.K, f.E);
  const DepthOdometryResult& r = odo.estimate(f.view(d0), q0, f.view(d1), q1);
  CAPTURE(r.delta_p_T.transpose());
  CHECK(r.status == DepthOdometryStatus::kOk);
  CHECK(r.delta_p_T.norm() < 2e-3);
  // Ignoring the rotation would explain it as a large translation: the rotation input matters.
  const DepthOdometryResult& wrong = odo.estimate(f.view(d0), q0, f.view(d1), q0);
  CHECK(wrong.delta_p_T.norm() > 0.05);
}

TEST_CASE("a lone ground plane is degenerate: only its normal direction is observed") {
  Fixture f;
  DepthOdometry odo(f.K, f.E);
  const std::vector<Plane> ground = {{Vec3(0, 0, 1), 0.0}};
  const Quat q = ypr(0.0, 0.35, 0.0);  // pitched down 20° so the ground fills the view
  const Vec3 p0(0, 0, 1.5), dp(0.2, 0.1, -0.05);
  const auto d0 = render(ground, p0, q, f.K, f.E), d1 = render(ground, p0 + dp, q, f.K, f.E);
  const Vec3 guess(0.1, 0.0, 0.0);
  const DepthOdometryResult& r = odo.estimate(f.view(d0), q, f.view(d1), q, guess);
  CAPTURE(r.information_eigenvalues.transpose());
  CAPTURE(r.delta_p_T.transpose());
  CHECK(r.status == DepthOdometryStatus::kDegenerate);
  CHECK(r.information_eigenvalues(1) < 1e-6 * r.information_eigenvalues(2));
  // The strong direction is the plane normal and its component is measured; the others stay at the guess.
  Eigen::SelfAdjointEigenSolver<Mat3> es(r.information_T);
  CHECK(std::abs(std::abs(es.eigenvectors().col(2).z()) - 1.0) < 1e-6);
  CHECK(std::abs(r.delta_p_T.z() - dp.z()) < 2e-3);
  CHECK(std::abs(r.delta_p_T.x() - guess.x()) < 0.03);  // the truth is 0.1 m away: not measured
  CHECK(std::abs(r.delta_p_T.y() - guess.y()) < 0.03);
  CHECK(r.covariance_T(0, 0) > 100.0 * r.covariance_T(2, 2));
}

TEST_CASE("noisy depth: unbiased within its reported covariance") {
  Fixture f;
  DepthOdometry odo(f.K, f.E);
  const auto planes = yard();
  const Vec3 p0(0, 0, 1), dp(0.1, -0.05, 0.02);
  const Quat q = ypr(0.2, 0.02, 0.0);
  Vec3 mean = Vec3::Zero();
  const int n = 8;
  for (int k = 0; k < n; ++k) {
    const auto d0 = render(planes, p0, q, f.K, f.E, 0.003, 10 + 2 * k);
    const auto d1 = render(planes, p0 + dp, q, f.K, f.E, 0.003, 11 + 2 * k);
    const DepthOdometryResult& r = odo.estimate(f.view(d0), q, f.view(d1), q);
    CAPTURE(r.delta_p_T.transpose());
    CAPTURE(r.n_samples);
    CAPTURE(r.n_inliers);
    CAPTURE(r.iterations);
    CAPTURE(r.rms_residual_m);
    CHECK(r.usable());
    CHECK((r.delta_p_T - dp).norm() < 0.02);
    mean += r.delta_p_T / n;
  }
  CHECK((mean - dp).norm() < 5e-3);
}

TEST_CASE("an exclusion rect removes an independently moving object") {
  Fixture f;
  DepthOdometry odo(f.K, f.E);
  const auto planes = yard();
  const Vec3 p0(0, 0, 1), dp(0.1, 0.0, 0.0);
  const Quat q = Quat::Identity();
  auto d0 = render(planes, p0, q, f.K, f.E), d1 = render(planes, p0 + dp, q, f.K, f.E);
  // A "target" 4 m ahead that keeps its distance: the same depth in both frames over a 120 × 200 px box.
  const PixelRect box{260, 140, 380, 340};
  for (int y = box.y0; y < box.y1; ++y)
    for (int x = box.x0; x < box.x1; ++x) {
      d0[static_cast<size_t>(y) * f.K.width + x] = 4.0f;
      d1[static_cast<size_t>(y) * f.K.width + x] = 4.0f;
    }
  const double err_all = (odo.estimate(f.view(d0), q, f.view(d1), q).delta_p_T - dp).norm();
  const DepthOdometryResult& excl = odo.estimate(f.view(d0), q, f.view(d1), q, Vec3::Zero(), box, box);
  CAPTURE(excl.delta_p_T.transpose());
  CHECK((excl.delta_p_T - dp).norm() < 3e-3);
  CHECK(err_all > 3.0 * (excl.delta_p_T - dp).norm());  // a near object moving with the drone pulls the estimate
}

TEST_CASE("estimate_next reuses the previous frame and equals estimate") {
  Fixture f;
  DepthOdometry a(f.K, f.E), b(f.K, f.E);
  const auto planes = yard();
  const Quat q0 = ypr(0.1, 0.0, 0.0), q1 = ypr(0.12, 0.01, 0.0), q2 = ypr(0.15, 0.0, 0.01);
  const auto d0 = render(planes, Vec3(0, 0, 1), q0, f.K, f.E), d1 = render(planes, Vec3(0.1, 0, 1), q1, f.K, f.E),
             d2 = render(planes, Vec3(0.2, 0.02, 1), q2, f.K, f.E);
  CHECK(b.estimate_next(f.view(d0), q0, q0).status == DepthOdometryStatus::kInvalidInput);  // nothing before
  CHECK(b.estimate_next(f.view(d1), q0, q1).delta_p_T.isApprox(a.estimate(f.view(d0), q0, f.view(d1), q1).delta_p_T));
  const Vec3 next = b.estimate_next(f.view(d2), q1, q2).delta_p_T;
  CHECK(next.isApprox(a.estimate(f.view(d1), q1, f.view(d2), q2).delta_p_T));
  CHECK((next - Vec3(0.1, 0.02, 0.0)).norm() < 3e-3);
  DepthOdometry c(f.K, f.E);
  CHECK(c.set_last(f.view(d1)));
  CHECK(c.estimate_next(f.view(d2), q1, q2).delta_p_T.isApprox(next));
}

TEST_CASE("empty or mismatched input") {
  Fixture f;
  DepthOdometry odo(f.K, f.E);
  std::vector<float> zeros(static_cast<size_t>(f.K.width) * f.K.height, 0.0f);
  const Vec3 guess(0.1, 0.2, 0.3);
  const DepthOdometryResult& r = odo.estimate(f.view(zeros), Quat::Identity(), f.view(zeros), Quat::Identity(), guess);
  CHECK(r.status == DepthOdometryStatus::kTooFewPoints);
  CHECK(!r.usable());
  CHECK((r.delta_p_T - guess).norm() == 0.0);
  CHECK(r.information_T.norm() == 0.0);
  const ImageView small{zeros.data(), 10, 10};
  CHECK(odo.estimate(small, Quat::Identity(), f.view(zeros), Quat::Identity()).status ==
        DepthOdometryStatus::kInvalidInput);
  const Quat nan(std::numeric_limits<double>::quiet_NaN(), 0, 0, 0);
  CHECK(odo.estimate(f.view(zeros), nan, f.view(zeros), Quat::Identity()).status ==
        DepthOdometryStatus::kInvalidInput);
}

TEST_CASE("estimate does not allocate") {
  Fixture f;
  DepthOdometry odo(f.K, f.E);
  const auto planes = yard();
  const auto d0 = render(planes, Vec3(0, 0, 1), Quat::Identity(), f.K, f.E);
  const auto d1 = render(planes, Vec3(0.1, 0, 1), Quat::Identity(), f.K, f.E);
  const long before = g_allocations.load();
  for (int i = 0; i < 3; ++i) {
    odo.estimate(f.view(d0), Quat::Identity(), f.view(d1), Quat::Identity());
    odo.estimate_next(f.view(d0), Quat::Identity(), Quat::Identity());
    odo.set_last(f.view(d1));
  }
  CHECK(g_allocations.load() == before);
}

TEST_CASE("a lone plane is degenerate with min_information = 0 too: no sign test on a rounding-level eigenvalue") {
  Fixture f;
  DepthOdometrySettings st;
  st.min_information = 0.0;
  DepthOdometry odo(f.K, f.E, st);
  const std::vector<Plane> ground = {{Vec3(0, 0, 1), 0.0}};
  const Vec3 p0(0, 0, 1.5), dp(0.2, 0.1, -0.05);
  for (int k = 0; k < 12; ++k) {  // λ_min of Λ is ±1e-16 λ_max here: its sign depends on the pose and the build
    const Quat q = ypr(0.1 * k, 0.25 + 0.02 * k, 0.0);
    const auto d0 = render(ground, p0, q, f.K, f.E), d1 = render(ground, p0 + dp, q, f.K, f.E);
    const DepthOdometryResult& r = odo.estimate(f.view(d0), q, f.view(d1), q, Vec3(0.1, 0.0, 0.0));
    CAPTURE(k);
    CAPTURE(r.information_eigenvalues.transpose());
    CHECK(r.status == DepthOdometryStatus::kDegenerate);
  }
}

TEST_CASE("normal_consistency = 1 keeps the plane interiors: normals of one plane are parallel up to rounding") {
  Fixture f;
  DepthOdometrySettings st;
  st.normal_consistency = 1.0;
  DepthOdometry checked(f.K, f.E, st), loose(f.K, f.E, [] { DepthOdometrySettings s; s.normal_consistency = 0.94; return s; }());
  const auto planes = yard();
  const Vec3 p0(0, 0, 1), dp(0.1, -0.05, 0.02);
  const Quat q = ypr(0.2, 0.05, 0.0);
  const auto d0 = render(planes, p0, q, f.K, f.E), d1 = render(planes, p0 + dp, q, f.K, f.E);
  const int n_loose = loose.estimate(f.view(d0), q, f.view(d1), q).n_samples;
  const DepthOdometryResult& r = checked.estimate(f.view(d0), q, f.view(d1), q);
  CHECK(r.n_samples > 0.9 * n_loose);
  CHECK(r.status == DepthOdometryStatus::kOk);
}
