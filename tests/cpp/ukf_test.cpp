// Target-centric UKF: manifold utilities, convergence, delay handling, gating, rejection, covariance health.
#include <doctest.h>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <cmath>
#include <random>

#include "finite_diff.hpp"
#include "nova/estimation/sigma_points.hpp"
#include "nova/estimation/ukf.hpp"

using namespace nova;
using namespace nova::estimation;

namespace {

constexpr double kG = 9.81;
constexpr double kDt = 0.005;

UkfState random_state(std::mt19937& rng) {
  std::normal_distribution<double> n(0.0, 1.0);
  UkfState x;
  x.p_T = Vec3(n(rng), n(rng), n(rng)) * 5.0;
  x.v_T = Vec3(n(rng), n(rng), n(rng));
  x.q_TB = geometry::exp(Vec3(n(rng), n(rng), n(rng)));
  x.omega_B = Vec3(n(rng), n(rng), n(rng)) * 0.1;
  x.accel_bias = Vec3(n(rng), n(rng), n(rng)) * 0.1;
  x.gyro_bias = Vec3(n(rng), n(rng), n(rng)) * 0.01;
  return x;
}

/// Bit-identical states. `minus` goes through q⁻¹ ⊗ q, exactly the identity only without FMA contraction
/// (x·y − x·y fused is the rounding error of x·y, ~1e-18): "untouched" compares the fields themselves.
bool same_state(const UkfState& a, const UkfState& b) {
  return a.p_T == b.p_T && a.v_T == b.v_T && a.q_TB.coeffs() == b.q_TB.coeffs() && a.omega_B == b.omega_B &&
         a.accel_bias == b.accel_bias && a.gyro_bias == b.gyro_bias;
}

bool is_spd(const UkfState::Covariance& P) {
  if ((P - P.transpose()).cwiseAbs().maxCoeff() > 1e-12 * std::max(1.0, P.cwiseAbs().maxCoeff())) return false;
  Eigen::SelfAdjointEigenSolver<UkfState::Covariance> es(P);
  return es.eigenvalues().minCoeff() > 0.0;
}

/// Static robot hovering at p_T with attitude q, true biases b_a, b_g: specific force and rate with noise.
struct StaticWorld {
  Vec3 p_T{-8.0, 1.0, 3.0};
  Quat q_TB = geometry::exp(Vec3(0.05, -0.03, 0.6));
  Vec3 b_a{0.1, -0.08, 0.15};
  Vec3 b_g{0.01, -0.02, 0.015};
  std::mt19937 rng{7};
  std::normal_distribution<double> n{0.0, 1.0};
  Vec3 noise(double s) { return Vec3(n(rng), n(rng), n(rng)) * s; }
  Vec3 accel() { return q_TB.conjugate() * Vec3(0, 0, kG) + b_a + noise(0.05); }
  Vec3 gyro() { return b_g + noise(0.005); }
  Vec3 vision() { return p_T + noise(0.02); }
  Vec4 attitude() { return geometry::to_wxyz(q_TB * geometry::exp(noise(2e-4))); }
};

UkfSettings range_settings() {
  UkfSettings s;
  s.vision_noise_model = VisionNoiseModel::kRange;
  return s;
}

}  // namespace

TEST_CASE("state boxplus / boxminus are inverse and exact on identity, near-zero and random inputs") {
  std::mt19937 rng(1);
  std::normal_distribution<double> n(0.0, 1.0);
  for (int k = 0; k < 200; ++k) {
    const UkfState x = k == 0 ? UkfState{} : random_state(rng);
    UkfState::Tangent d;
    for (int i = 0; i < UkfState::kDim; ++i) d[i] = n(rng) * (k % 3 == 1 ? 1e-9 : 0.5);
    d.segment<3>(UkfState::kTheta) *= (k % 2 == 0 ? 1.0 : 0.3);
    const UkfState y = x.plus(d);
    CHECK(y.valid());
    CHECK((y.minus(x) - d).cwiseAbs().maxCoeff() < 1e-9);
    CHECK(x.plus(UkfState::Tangent::Zero()).minus(x).cwiseAbs().maxCoeff() < 1e-15);
    // right perturbation: q ⊗ exp(δθ)
    CHECK((y.q_TB.toRotationMatrix() - x.q_TB.toRotationMatrix() * geometry::exp(d.segment<3>(6)).toRotationMatrix())
              .cwiseAbs()
              .maxCoeff() < 1e-12);
  }
}

TEST_CASE("boxminus derivative is the identity at the origin (finite differences)") {
  std::mt19937 rng(3);
  const UkfState x = random_state(rng);
  const auto f = [&x](const Eigen::VectorXd& d) -> Eigen::VectorXd {
    return x.plus(UkfState::Tangent(d)).minus(x);
  };
  const Eigen::MatrixXd J = testing::numeric_jacobian(f, Eigen::VectorXd::Zero(UkfState::kDim));
  CHECK(testing::relative_error(J, Eigen::MatrixXd::Identity(UkfState::kDim, UkfState::kDim)) < 1e-8);
}

TEST_CASE("Merwe weights sum to one and reproduce the covariance; chi2 quantiles") {
  for (double alpha : {1e-3, 0.3, 1.0}) {
    MerweWeights<UkfState::kDim> w(alpha, 2.0, 0.0);
    CHECK(w.wm.sum() == doctest::Approx(1.0).epsilon(1e-9));
    // Σ Wc_i (γ L e_i)(γ L e_i)ᵀ over ± points = P  ⇔  2 W_i γ² = 1
    CHECK(2.0 * w.wc[1] * w.gamma * w.gamma == doctest::Approx(1.0));
  }
  CHECK_THROWS_AS(MerweWeights<3>(0.0, 2.0, 0.0), std::invalid_argument);
  CHECK(chi2_quantile_3dof(0.95) == doctest::Approx(7.814727903).epsilon(1e-8));
  CHECK(chi2_quantile_3dof(0.999) == doctest::Approx(16.26623620).epsilon(1e-8));
  CHECK(chi2_quantile(0.975, 6) == doctest::Approx(14.44937534).epsilon(1e-8));
  CHECK(chi2_quantile(0.025, 6) == doctest::Approx(1.237344246).epsilon(1e-8));
  CHECK(chi2_quantile(0.975, 18) == doctest::Approx(31.52637844).epsilon(1e-8));
  CHECK(chi2_quantile(0.5, 1) == doctest::Approx(0.4549364231).epsilon(1e-8));
  CHECK(chi2_quantile(0.95, 3) == doctest::Approx(chi2_quantile_3dof(0.95)).epsilon(1e-10));
}

TEST_CASE("settings are validated with the field's name") {
  UkfSettings s;
  s.accel_noise = Vec3(0.1, -1.0, 0.1);
  CHECK_THROWS_WITH_AS(Ukf{s}, doctest::Contains("accel_noise"), std::invalid_argument);
  s = UkfSettings{};
  s.gate_probability = 1.0;
  CHECK_THROWS_WITH_AS(Ukf{s}, doctest::Contains("gate_probability"), std::invalid_argument);
}

TEST_CASE("a static robot converges, biases included") {
  StaticWorld w;
  Ukf f(range_settings());
  UkfState x0;
  x0.p_T = w.p_T + Vec3(0.5, -0.4, 0.3);
  x0.q_TB = w.q_TB * geometry::exp(Vec3(0.02, -0.02, 0.03));
  f.initialize(0.0, x0);
  double t = 0.0;
  for (int k = 1; k <= 200 * 60; ++k) {
    t = k * kDt;
    REQUIRE(f.predict(t, w.accel(), w.gyro()) == UkfStatus::kApplied);
    if (k % 6 == 0) f.update_position(t, w.vision());
    if (k % 4 == 0) f.update_attitude(t, w.attitude());
  }
  const UkfState& x = f.state();
  const auto& P = f.covariance();
  CHECK((x.p_T - w.p_T).norm() < 0.05);
  for (int i = 0; i < 3; ++i) {  // errors consistent with the covariance (within 4σ)
    CHECK(std::abs(x.p_T[i] - w.p_T[i]) < 4.0 * std::sqrt(P(i, i)));
    CHECK(std::abs(x.v_T[i]) < 4.0 * std::sqrt(P(3 + i, 3 + i)));
  }
  CHECK(x.v_T.head<2>().norm() < 0.1);
  CHECK(geometry::log(w.q_TB.conjugate() * x.q_TB).norm() < 1e-3);
  CHECK((x.accel_bias - w.b_a).norm() < 0.05);
  CHECK((x.gyro_bias - w.b_g).norm() < 0.005);
  for (int i = 0; i < 3; ++i) {
    CHECK(std::abs(x.accel_bias[i] - w.b_a[i]) < 4.0 * std::sqrt(P(12 + i, 12 + i)));
    CHECK(std::abs(x.gyro_bias[i] - w.b_g[i]) < 4.0 * std::sqrt(P(15 + i, 15 + i)));
  }
  CHECK(!f.stale());
  CHECK(f.counters().gated <= 30);  // 0.1 % gate on ~2000 + 3000 updates
}

TEST_CASE("a delayed measurement gives the same estimate as the on-time one") {
  StaticWorld w;
  // Moving robot: constant forward acceleration and yaw rate, so the replay has something to get wrong.
  const Vec3 f_B(0.5, 0.0, kG), w_B(0.0, 0.0, 0.2);
  UkfState x0;
  x0.p_T = w.p_T;
  Ukf on_time(range_settings()), delayed(range_settings());
  on_time.initialize(0.0, x0);
  delayed.initialize(0.0, x0);
  std::mt19937 rng(11);
  std::normal_distribution<double> n(0.0, 0.05);
  struct Meas { double t; Vec3 z; };
  std::vector<Meas> pending;
  for (int k = 1; k <= 400; ++k) {
    const double t = k * kDt;
    on_time.predict(t, f_B, w_B);
    delayed.predict(t, f_B, w_B);
    if (k % 5 == 2) {  // vision stamped 2 ms after this sample, delivered 40 ms later
      const Meas m{t + 0.002, on_time.state().p_T + 0.2 * Vec3(n(rng), n(rng), n(rng))};
      CHECK(on_time.update_position(m.t, m.z) == UkfStatus::kApplied);
      pending.push_back(m);
    }
    if (k % 4 == 0) {
      const Vec4 q = geometry::to_wxyz(on_time.state().q_TB);
      on_time.update_attitude(t, q);
      delayed.update_attitude(t, q);
    }
    while (!pending.empty() && pending.front().t + 0.040 <= t) {
      CHECK(delayed.update_position(pending.front().t, pending.front().z) == UkfStatus::kApplied);
      pending.erase(pending.begin());
    }
  }
  // Bring the on-time filter's last measurements into the delayed one too, then compare.
  for (const Meas& m : pending) delayed.update_position(m.t, m.z);
  CHECK((on_time.state().p_T - delayed.state().p_T).norm() < 1e-9);
  CHECK((on_time.state().v_T - delayed.state().v_T).norm() < 1e-9);
  CHECK(geometry::log(on_time.state().q_TB.conjugate() * delayed.state().q_TB).norm() < 1e-9);
  CHECK((on_time.covariance() - delayed.covariance()).cwiseAbs().maxCoeff() < 1e-9);
  CHECK(delayed.counters().delayed_updates > 50);
  CHECK(on_time.time() == delayed.time());
}

TEST_CASE("too-old measurements are dropped and counted, state untouched") {
  UkfSettings s = range_settings();
  s.delay_buffer_s = 0.1;
  Ukf f(s);
  UkfState x0;
  x0.p_T = Vec3(-8, 0, 3);
  f.initialize(0.0, x0);
  for (int k = 1; k <= 100; ++k) f.predict(k * kDt, Vec3(0, 0, kG), Vec3::Zero());
  const UkfState before = f.state();
  CHECK(f.update_position(0.5 - 0.2, Vec3(-8, 0, 3)) == UkfStatus::kDroppedTooOld);
  CHECK(f.counters().dropped_too_old == 1);
  CHECK(same_state(f.state(), before));
  CHECK(f.update_position(0.5 - 0.05, Vec3(-8, 0, 3)) == UkfStatus::kApplied);
}

TEST_CASE("gating rejects an injected 5 m outlier and counts it") {
  StaticWorld w;
  Ukf f(range_settings());
  UkfState x0;
  x0.p_T = w.p_T;
  x0.q_TB = w.q_TB;
  f.initialize(0.0, x0);
  for (int k = 1; k <= 400; ++k) {
    f.predict(k * kDt, w.accel(), w.gyro());
    if (k % 6 == 0) f.update_position(k * kDt, w.vision());
    if (k % 4 == 0) f.update_attitude(k * kDt, w.attitude());
  }
  const UkfState before = f.state();
  const auto P_before = f.covariance();
  const std::uint64_t gated = f.counters().gated;
  CHECK(f.update_position(f.time(), w.p_T + Vec3(0.0, 5.0, 0.0)) == UkfStatus::kGated);
  CHECK(f.counters().gated == gated + 1);
  CHECK(f.last_nis() > f.gate_threshold());
  CHECK(same_state(f.state(), before));
  CHECK((f.covariance() - P_before).norm() == 0.0);
  CHECK(f.update_position(f.time(), w.vision()) == UkfStatus::kApplied);  // the next good one still goes in
  // A delayed outlier is gated too.
  f.predict(f.time() + kDt, w.accel(), w.gyro());
  f.predict(f.time() + kDt, w.accel(), w.gyro());
  CHECK(f.update_position(f.time() - 0.007, w.p_T + Vec3(5.0, 0.0, 0.0)) == UkfStatus::kGated);
}

TEST_CASE("non-finite inputs and time going backwards are rejected, state untouched") {
  Ukf f{UkfSettings{}};
  CHECK(f.predict(0.1, Vec3(0, 0, kG), Vec3::Zero()) == UkfStatus::kNotInitialized);
  UkfState x0;
  x0.p_T = Vec3(-8, 0, 3);
  f.initialize(0.0, x0);
  f.predict(kDt, Vec3(0, 0, kG), Vec3::Zero());
  const UkfState before = f.state();
  const auto P = f.covariance();
  const double nan = std::nan(""), inf = INFINITY;
  CHECK(f.predict(2 * kDt, Vec3(nan, 0, kG), Vec3::Zero()) == UkfStatus::kRejectedNonFinite);
  CHECK(f.predict(2 * kDt, Vec3(0, 0, kG), Vec3(0, inf, 0)) == UkfStatus::kRejectedNonFinite);
  CHECK(f.predict(nan, Vec3(0, 0, kG), Vec3::Zero()) == UkfStatus::kRejectedNonFinite);
  CHECK(f.predict(kDt, Vec3(0, 0, kG), Vec3::Zero()) == UkfStatus::kRejectedTimeBackwards);
  CHECK(f.predict(0.0, Vec3(0, 0, kG), Vec3::Zero()) == UkfStatus::kRejectedTimeBackwards);
  CHECK(f.update_position(kDt, Vec3(nan, 0, 3)) == UkfStatus::kRejectedNonFinite);
  CHECK(f.update_position(nan, Vec3(-8, 0, 3)) == UkfStatus::kRejectedNonFinite);
  CHECK(f.update_position(kDt, Vec3(-8, 0, 3), Mat3::Identity() * nan) == UkfStatus::kRejectedNonFinite);
  CHECK(f.update_position(kDt, Vec3(-8, 0, 3), -Mat3::Identity()) == UkfStatus::kRejectedInvalid);
  CHECK(f.update_position_range(kDt, Vec3(-8, 0, 3), inf) == UkfStatus::kRejectedNonFinite);
  CHECK(f.update_attitude(kDt, Vec4(1, 0, nan, 0)) == UkfStatus::kRejectedNonFinite);
  CHECK(f.update_attitude(kDt, Vec4::Zero()) == UkfStatus::kRejectedInvalid);
  CHECK(f.update_position(kDt + 1.0, Vec3(-8, 0, 3)) == UkfStatus::kRejectedFuture);
  CHECK(f.predict(kDt + 100.0, Vec3(0, 0, kG), Vec3::Zero()) == UkfStatus::kRejectedTimeJump);
  CHECK(f.predict(2 * kDt, Vec3(0, 0, 1e200), Vec3::Zero()) == UkfStatus::kRejectedInvalid);
  CHECK(f.update_position(kDt, Vec3(-8e10, 0, 3)) == UkfStatus::kRejectedInvalid);
  CHECK(f.update_position_range(kDt, Vec3(-8, 0, 3), 1e300) == UkfStatus::kRejectedInvalid);
  CHECK(same_state(f.state(), before));
  CHECK((f.covariance() - P).norm() == 0.0);
  CHECK(f.time() == kDt);
  CHECK(f.counters().rejected_nonfinite == 8);
  CHECK(f.counters().rejected_time == 4);
  CHECK(std::string(to_string(UkfStatus::kRejectedNonFinite)).find("non-finite") != std::string::npos);
  CHECK_THROWS_AS(f.initialize(nan, x0), std::invalid_argument);
  UkfState bad = x0;
  bad.v_T[1] = nan;
  CHECK_THROWS_AS(f.initialize(0.0, bad), std::invalid_argument);
}

TEST_CASE("target loss: covariance grows, stale flag, far re-acquisition re-initialises position") {
  StaticWorld w;
  Ukf f(range_settings());
  UkfState x0;
  x0.p_T = w.p_T;
  x0.q_TB = w.q_TB;
  f.initialize(0.0, x0);
  double t = 0.0;
  int k = 0;
  for (; k < 400; ++k) {
    t = (k + 1) * kDt;
    f.predict(t, w.accel(), w.gyro());
    if (k % 6 == 0) f.update_position(t, w.vision());
    if (k % 4 == 0) f.update_attitude(t, w.attitude());
  }
  const double var0 = f.covariance().block<3, 3>(0, 0).trace();
  CHECK(!f.stale());
  for (; k < 400 + 400; ++k) {  // 2 s without vision
    t = (k + 1) * kDt;
    f.predict(t, w.accel(), w.gyro());
    if (k % 4 == 0) f.update_attitude(t, w.attitude());
  }
  CHECK(f.stale());
  CHECK(f.covariance().block<3, 3>(0, 0).trace() > 10.0 * var0);
  // The target re-appears 6 m away from where the filter thinks it is.
  const Vec3 far = w.p_T + Vec3(6.0, 0.0, 0.0);
  CHECK(f.update_position(t, far) == UkfStatus::kReinitialized);
  CHECK((f.state().p_T - far).norm() < 1e-12);
  CHECK(!f.stale());
  CHECK(f.counters().reinitializations == 1);
  CHECK(is_spd(f.covariance()));
  // While not stale the same kind of jump is gated.
  CHECK(f.update_position(t, far + Vec3(0, 6.0, 0)) == UkfStatus::kGated);
}

TEST_CASE("covariance stays symmetric positive definite over 1e5 steps") {
  StaticWorld w;
  Ukf f(range_settings());
  UkfState x0;
  x0.p_T = w.p_T;
  x0.q_TB = w.q_TB;
  f.initialize(0.0, x0);
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  bool spd = true;
  int checked = 0;
  for (int k = 1; k <= 100000; ++k) {
    const double t = k * kDt;
    // tumbling, accelerating robot; vision lost for 3 s every 20 s; attitude at 50 Hz
    const Vec3 f_B = Vec3(2.0 * std::sin(0.3 * t), 2.0 * std::cos(0.2 * t), kG) + w.noise(0.05);
    const Vec3 w_B = Vec3(0.5 * std::sin(0.7 * t), 0.3 * std::cos(0.5 * t), 0.8 * u(rng));
    REQUIRE(f.predict(t, f_B, w_B) == UkfStatus::kApplied);
    const bool lost = std::fmod(t, 20.0) > 17.0;
    if (!lost && k % 6 == 0) f.update_position(t - 0.04, f.state().p_T + w.noise(0.05));
    if (k % 4 == 0) f.update_attitude(t, geometry::to_wxyz(f.state().q_TB * geometry::exp(w.noise(2e-4))));
    if (k % 997 == 0) {
      spd = spd && is_spd(f.covariance());
      ++checked;
    }
  }
  CHECK(spd);
  CHECK(checked == 100);
  CHECK(is_spd(f.covariance()));
  CHECK(f.covariance().allFinite());
  CHECK(f.counters().covariance_repairs == 0);
  CHECK(f.state().valid());
}
