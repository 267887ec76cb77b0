#include <doctest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <random>
#include <vector>

#include "finite_diff.hpp"
#include "nova/control/cbf.hpp"
#include "nova/control/quadrotor.hpp"

using namespace nova::control;
using nova::testing::numeric_jacobian;
using nova::testing::relative_error;

namespace {

StateVec random_state(std::mt19937& rng, double scale) {
  std::normal_distribution<double> n(0.0, 1.0);
  StateVec x;
  for (int i = 0; i < kNx; ++i) x[i] = scale * n(rng);
  Eigen::Vector4d q(1.0 + n(rng) * scale, n(rng) * scale, n(rng) * scale, n(rng) * scale);
  x.segment<4>(kIq) = q.normalized();
  return x;
}

InputVec random_input(std::mt19937& rng) {
  std::uniform_real_distribution<double> u(0.05, 8.0);
  return InputVec(u(rng), u(rng), u(rng), u(rng));
}

/// The seed's model (no drag) and one with NOVA's plant's rotor drag and the origin of T moving through the air.
std::vector<QuadrotorParams> model_variants() {
  QuadrotorParams drag;
  drag.drag_xy = 0.3;
  drag.drag_z = 0.1;
  drag.air_velocity = Eigen::Vector3d(4.0, -2.5, 0.7);
  return {QuadrotorParams{}, drag};
}

}  // namespace

TEST_CASE("hover input holds a level hover: f(x_hover, u_hover) = 0") {
  QuadrotorParams P;
  StateVec x = StateVec::Zero();
  x[kIq] = 1.0;
  x[2] = 3.0;
  const InputVec u = InputVec::Constant(P.hover_input());
  CHECK(quadrotor_dynamics(x, u, P).norm() < 1e-12);
  CHECK((rk4_step(x, u, 0.2, P) - x).norm() < 1e-12);
  // u = 8 on all motors ≈ 4 m g (thrust-to-weight 4)
  CHECK(P.max_thrust() == doctest::Approx(4.0 * P.mass * P.gravity).epsilon(1e-3));
}

TEST_CASE("mixer: roll, pitch and yaw torques have the documented signs") {
  QuadrotorParams P;
  const double h = P.hover_input();
  // more thrust on the left motors (1 rear-left, 2 front-left) rolls right-side down: +x torque
  CHECK(mixer_torque(InputVec(h, h + 1, h + 1, h), P)[0] > 0);
  // more thrust on the front motors (0, 2) pitches nose up: −y torque (FLU)
  CHECK(mixer_torque(InputVec(h + 1, h, h + 1, h), P)[1] < 0);
  CHECK(mixer_torque(InputVec(h, h, h + 1, h + 1), P)[2] > 0);
  CHECK(mixer_torque(InputVec::Constant(h), P).norm() < 1e-12);
}

TEST_CASE("dynamics Jacobians match finite differences") {
  for (const QuadrotorParams& P : model_variants()) {
    std::mt19937 rng(7);
    for (double scale : {0.0, 1e-3, 0.5, 2.0}) {
      for (int trial = 0; trial < 5; ++trial) {
        const StateVec x = scale == 0.0 ? [] { StateVec z = StateVec::Zero(); z[kIq] = 1; return z; }()
                                        : random_state(rng, scale);
        const InputVec u = random_input(rng);
        StateVec f;
        MatA Jx;
        MatB Ju;
        quadrotor_dynamics_jacobian(x, u, P, f, Jx, Ju);
        const Eigen::MatrixXd Nx = numeric_jacobian(
            [&](const Eigen::VectorXd& xx) -> Eigen::VectorXd { return quadrotor_dynamics(xx, u, P); }, x);
        const Eigen::MatrixXd Nu = numeric_jacobian(
            [&](const Eigen::VectorXd& uu) -> Eigen::VectorXd { return quadrotor_dynamics(x, uu, P); }, u);
        CHECK(relative_error(Jx, Nx) < 1e-7);
        CHECK(relative_error(Ju, Nu) < 1e-7);
      }
    }
  }
}


TEST_CASE("RK4 step sensitivities match finite differences") {
  for (const QuadrotorParams& P : model_variants()) {
    std::mt19937 rng(11);
    for (double scale : {0.0, 1e-3, 0.3, 1.5}) {
      for (int trial = 0; trial < 5; ++trial) {
        StateVec x = random_state(rng, scale);
        if (scale == 0.0) { x.setZero(); x[kIq] = 1.0; }
        const InputVec u = random_input(rng);
        StateVec xn;
        MatA A;
        MatB B;
        rk4_step_sensitivities(x, u, 0.2, P, xn, A, B);
        CHECK((xn - rk4_step(x, u, 0.2, P)).norm() < 1e-12);
        const Eigen::MatrixXd NA = numeric_jacobian(
            [&](const Eigen::VectorXd& xx) -> Eigen::VectorXd { return rk4_step(xx, u, 0.2, P); }, x);
        const Eigen::MatrixXd NB = numeric_jacobian(
            [&](const Eigen::VectorXd& uu) -> Eigen::VectorXd { return rk4_step(x, uu, 0.2, P); }, u);
        CHECK(relative_error(A, NA) < 1e-6);
        CHECK(relative_error(B, NB) < 1e-6);
      }
    }
  }
}


TEST_CASE("body lateral velocity and its gradient") {
  std::mt19937 rng(3);
  StateVec x = StateVec::Zero();
  x[kIq] = std::cos(0.25);  // yaw 0.5 rad
  x[kIq + 3] = std::sin(0.25);
  x.segment<3>(kIv) << 0.0, 1.0, 0.0;
  // v_T = +y, heading 0.5 rad → lateral body component cos(0.5)
  CHECK(body_lateral_velocity(x) == doctest::Approx(std::cos(0.5)));
  for (int trial = 0; trial < 10; ++trial) {
    const StateVec xr = random_state(rng, 1.0);
    StateVec grad;
    body_lateral_velocity(xr, &grad);
    const Eigen::MatrixXd N = numeric_jacobian(
        [&](const Eigen::VectorXd& xx) -> Eigen::VectorXd {
          return Eigen::VectorXd::Constant(1, body_lateral_velocity(xx));
        },
        xr);
    CHECK(relative_error(grad.transpose(), N) < 1e-7);
  }
}

TEST_CASE("HOCBF: corrected derivatives are the time derivatives of h along the dynamics") {
  for (const QuadrotorParams& P : model_variants()) {
    std::mt19937 rng(5);
    const double lambda = 2.0, radius = 1.0;
    for (int trial = 0; trial < 10; ++trial) {
      const StateVec x = random_state(rng, 1.0);
      const InputVec u = random_input(rng);
      const Eigen::Vector3d s = Eigen::Vector3d::Random() * 3.0;
      const CbfTerms t0 = hocbf(x, u, s, P, lambda, radius);
      // d/dt along ẋ = f(x, u): central difference of h and ḣ over a short time
      const double dt = 1e-5;
      const StateVec f = quadrotor_dynamics(x, u, P);
      const CbfTerms tp = hocbf(x + dt * f, u, s, P, lambda, radius);
      const CbfTerms tm = hocbf(x - dt * f, u, s, P, lambda, radius);
      CHECK((tp.h - tm.h) / (2 * dt) == doctest::Approx(t0.h_dot).epsilon(1e-6));
      // ḧ = d/dt ḣ: ḣ depends on p, v only, so its total derivative uses v̇(u) = f_v
      CHECK((tp.h_dot - tm.h_dot) / (2 * dt) == doctest::Approx(t0.h_ddot).epsilon(1e-5));
      // the seed's printed sign would give the opposite ḣ
      CHECK(t0.h_dot == doctest::Approx(-2.0 * (s - x.segment<3>(kIp)).dot(x.segment<3>(kIv))));
      StateVec cx;
      InputVec cu;
      hocbf(x, u, s, P, lambda, radius, &cx, &cu);
      const Eigen::MatrixXd Nx = numeric_jacobian(
          [&](const Eigen::VectorXd& xx) -> Eigen::VectorXd {
            return Eigen::VectorXd::Constant(1, hocbf(xx, u, s, P, lambda, radius).c);
          },
          x);
      const Eigen::MatrixXd Nu = numeric_jacobian(
          [&](const Eigen::VectorXd& uu) -> Eigen::VectorXd {
            return Eigen::VectorXd::Constant(1, hocbf(x, uu, s, P, lambda, radius).c);
          },
          u);
      CHECK(relative_error(cx.transpose(), Nx) < 1e-6);
      CHECK(relative_error(cu.transpose(), Nu) < 1e-6);
    }
  }
}


TEST_CASE("collision-cone CBF: h is the miss-distance test, derivatives along the dynamics, Jacobians by FD") {
  for (const QuadrotorParams& P : model_variants()) {
    const double lambda = 3.0, radius = 1.0;
    // Flying at 15 m/s along +x: a point 10 m ahead and 1.5 m aside is missed (h > 0), 0.5 m aside is hit (h < 0),
    // behind is moving away (h > 0).
    StateVec x = StateVec::Zero();
    x.segment<4>(kIq) << 1, 0, 0, 0;
    x.segment<3>(kIv) << 15, 0, 0;
    const InputVec hover_u = InputVec::Constant(P.hover_input());
    CHECK(cone_cbf(x, hover_u, Eigen::Vector3d(10, 1.5, 0), P, lambda, radius).h > 0.0);
    CHECK(cone_cbf(x, hover_u, Eigen::Vector3d(10, 0.5, 0), P, lambda, radius).h < 0.0);
    CHECK(cone_cbf(x, hover_u, Eigen::Vector3d(-3, 0.0, 0), P, lambda, radius).h > 0.0);
    // A point moving with the drone (w = v) is at rest relative to it: h = ε ρ > 0.
    const Eigen::Vector3d w_same(15, 0, 0);
    CHECK(cone_cbf(x, hover_u, Eigen::Vector3d(10, 0, 0), P, lambda, radius, nullptr, nullptr, w_same).h ==
          doctest::Approx(kConeSpeedEps_mps * std::sqrt(99.0 + kConeRhoEps_m * kConeRhoEps_m)));

    std::mt19937 rng(5);
    for (int trial = 0; trial < 20; ++trial) {
      const StateVec xr = random_state(rng, 1.0);
      const InputVec u = random_input(rng);
      Eigen::Vector3d s = xr.segment<3>(kIp) + Eigen::Vector3d::Random() * 4.0;
      if ((s - xr.segment<3>(kIp)).norm() < radius + 0.2) s += Eigen::Vector3d(2.0, 0, 0);  // outside the radius
      const Eigen::Vector3d w = Eigen::Vector3d::Random() * 4.0;
      const CbfTerms t0 = cone_cbf(xr, u, s, P, lambda, radius, nullptr, nullptr, w);
      const double dt = 1e-6;
      const StateVec f = quadrotor_dynamics(xr, u, P);
      const CbfTerms tp = cone_cbf(xr + dt * f, u, s + dt * w, P, lambda, radius, nullptr, nullptr, w);
      const CbfTerms tm = cone_cbf(xr - dt * f, u, s - dt * w, P, lambda, radius, nullptr, nullptr, w);
      CHECK((tp.h - tm.h) / (2 * dt) == doctest::Approx(t0.h_dot).epsilon(1e-5));
      CHECK(t0.c == doctest::Approx(t0.h_dot + lambda * t0.h));
      StateVec cx;
      InputVec cu;
      cone_cbf(xr, u, s, P, lambda, radius, &cx, &cu, w);
      const Eigen::MatrixXd Nx = numeric_jacobian(
          [&](const Eigen::VectorXd& xx) -> Eigen::VectorXd {
            return Eigen::VectorXd::Constant(1, cone_cbf(xx, u, s, P, lambda, radius, nullptr, nullptr, w).c);
          },
          xr);
      const Eigen::MatrixXd Nu = numeric_jacobian(
          [&](const Eigen::VectorXd& uu) -> Eigen::VectorXd {
            return Eigen::VectorXd::Constant(1, cone_cbf(xr, uu, s, P, lambda, radius, nullptr, nullptr, w).c);
          },
          u);
      CHECK(relative_error(cx.transpose(), Nx) < 1e-6);
      CHECK(relative_error(cu.transpose(), Nu) < 1e-6);
      // cbf_terms dispatches on the form
      CHECK(cbf_terms(CbfForm::Cone, xr, u, s, P, lambda, radius, nullptr, nullptr, w).c == t0.c);
      CHECK(cbf_terms(CbfForm::Hocbf, xr, u, s, P, lambda, radius, nullptr, nullptr, w).c ==
            hocbf(xr, u, s, P, lambda, radius, nullptr, nullptr, w).c);
    }
  }
}


TEST_CASE("HOCBF of a moving point: derivatives along the dynamics with s(t) = s + w t, Jacobians by FD") {
  for (const QuadrotorParams& P : model_variants()) {
    std::mt19937 rng(11);
    const double lambda = 2.0, radius = 1.0;
    for (int trial = 0; trial < 10; ++trial) {
      const StateVec x = random_state(rng, 1.0);
      const InputVec u = random_input(rng);
      const Eigen::Vector3d s = Eigen::Vector3d::Random() * 3.0;
      const Eigen::Vector3d w = Eigen::Vector3d::Random() * 4.0;
      const CbfTerms t0 = hocbf(x, u, s, P, lambda, radius, nullptr, nullptr, w);
      const double dt = 1e-5;
      const StateVec f = quadrotor_dynamics(x, u, P);
      const CbfTerms tp = hocbf(x + dt * f, u, s + dt * w, P, lambda, radius, nullptr, nullptr, w);
      const CbfTerms tm = hocbf(x - dt * f, u, s - dt * w, P, lambda, radius, nullptr, nullptr, w);
      CHECK((tp.h - tm.h) / (2 * dt) == doctest::Approx(t0.h_dot).epsilon(1e-6));
      CHECK((tp.h_dot - tm.h_dot) / (2 * dt) == doctest::Approx(t0.h_ddot).epsilon(1e-5));
      // w = 0 is the static point
      CHECK(hocbf(x, u, s, P, lambda, radius, nullptr, nullptr, Eigen::Vector3d::Zero()).c ==
            doctest::Approx(hocbf(x, u, s, P, lambda, radius).c));
      StateVec cx;
      InputVec cu;
      hocbf(x, u, s, P, lambda, radius, &cx, &cu, w);
      const Eigen::MatrixXd Nx = numeric_jacobian(
          [&](const Eigen::VectorXd& xx) -> Eigen::VectorXd {
            return Eigen::VectorXd::Constant(1, hocbf(xx, u, s, P, lambda, radius, nullptr, nullptr, w).c);
          },
          x);
      const Eigen::MatrixXd Nu = numeric_jacobian(
          [&](const Eigen::VectorXd& uu) -> Eigen::VectorXd {
            return Eigen::VectorXd::Constant(1, hocbf(x, uu, s, P, lambda, radius, nullptr, nullptr, w).c);
          },
          u);
      CHECK(relative_error(cx.transpose(), Nx) < 1e-6);
      CHECK(relative_error(cu.transpose(), Nu) < 1e-6);
    }
  }
}

TEST_CASE("rotor drag: the model's acceleration is the plant's −R D Rᵀ (v + c), and zero drag is the seed's model") {
  std::mt19937 rng(17);
  QuadrotorParams seed, P;
  P.drag_xy = 0.3;
  P.drag_z = 0.1;
  P.air_velocity = Eigen::Vector3d(3.0, 1.0, -0.5);
  CHECK(P.has_drag());
  CHECK_FALSE(seed.has_drag());
  for (int trial = 0; trial < 10; ++trial) {
    const StateVec x = random_state(rng, 1.0);
    const InputVec u = random_input(rng);
    const Eigen::Vector4d q = x.segment<4>(kIq);
    const Eigen::Matrix3d R = Eigen::Quaterniond(q[0], q[1], q[2], q[3]).toRotationMatrix();
    const Eigen::Vector3d D(P.drag_xy, P.drag_xy, P.drag_z);
    const Eigen::Vector3d expected = -R * D.asDiagonal() * R.transpose() * (x.segment<3>(kIv) + P.air_velocity);
    const Eigen::Vector3d got = acceleration(x, u, P) - acceleration(x, u, seed);
    CHECK((got - expected).norm() < 1e-12 * (1.0 + expected.norm()));
    // f's velocity rows are the acceleration
    CHECK((quadrotor_dynamics(x, u, P).segment<3>(kIv) - acceleration(x, u, P)).norm() < 1e-12);
  }
  // At rest in still air (v = −c: the drone holds still over the ground) drag vanishes.
  StateVec x = StateVec::Zero();
  x[kIq] = 1.0;
  x.segment<3>(kIv) = -P.air_velocity;
  const InputVec u = InputVec::Constant(P.hover_input());
  CHECK(acceleration(x, u, P).norm() < 1e-12);
  // Bad drag coefficients are named.
  QuadrotorParams bad;
  bad.drag_xy = -0.1;
  CHECK_THROWS_WITH_AS(bad.validate(), doctest::Contains("drag_xy"), std::invalid_argument);
  bad.drag_xy = 0.0;
  bad.air_velocity[1] = std::nan("");
  CHECK_THROWS_WITH_AS(bad.validate(), doctest::Contains("air_velocity"), std::invalid_argument);
}
