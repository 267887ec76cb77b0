#include <doctest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <random>
#include <stdexcept>

#include "nova/control/nmpc.hpp"

using namespace nova::control;

namespace {

StateVec hover_state(double x, double y, double z) {
  StateVec s = StateVec::Zero();
  s.segment<3>(kIp) << x, y, z;
  s[kIq] = 1.0;
  return s;
}

/// The model as plant: RK4 over one control period, quaternion renormalised.
StateVec plant(const StateVec& x, const InputVec& u, double dt, const QuadrotorParams& P) {
  StateVec xn = rk4_step(x, u, dt, P);
  xn.segment<4>(kIq).normalize();
  return xn;
}

}  // namespace

TEST_CASE("hover is an equilibrium with the hover input as u-bar") {
  NmpcSettings s;
  s.u_ref = InputReference::Hover;
  Nmpc mpc(s);
  const StateVec x = hover_state(6.0, 0.0, 2.0);
  TrajX ref(1, kNx);
  ref.row(0) = x.transpose();
  PointsT none(0, 3);
  const NmpcResult& r = mpc.solve(x, ref, none);
  REQUIRE(r.ok);
  CHECK((r.u0.array() - s.model.hover_input()).abs().maxCoeff() < 1e-6);
  CHECK(r.body_rates.norm() < 1e-6);
  CHECK(r.thrust_N == doctest::Approx(s.model.mass * s.model.gravity));
  CHECK((r.X.rowwise() - x.transpose()).cwiseAbs().maxCoeff() < 1e-6);
}

TEST_CASE("the seed's u-bar = 0 leaves a steady hover error below the issue's 0.1 m threshold") {
  for (InputReference ur : {InputReference::Zero, InputReference::Hover}) {
    NmpcSettings s;
    s.u_ref = ur;
    Nmpc mpc(s);
    StateVec x = hover_state(6.0, 0.0, 2.0);
    TrajX ref(1, kNx);
    ref.row(0) = x.transpose();
    PointsT none(0, 3);
    for (int i = 0; i < 500; ++i) {  // 10 s at 50 Hz
      const NmpcResult& r = mpc.solve(x, ref, none);
      REQUIRE(r.ok);
      x = plant(x, r.u0, 0.02, s.model);
    }
    const double err = (x.segment<3>(kIp) - ref.row(0).segment<3>(kIp).transpose()).norm();
    std::printf("steady hover error with u_ref=%s: %.4f m\n", ur == InputReference::Zero ? "zero" : "hover", err);
    // The measurement behind the default ū = 0 (docs/control.md): the offset exists but is far below 0.1 m.
    if (ur == InputReference::Zero) CHECK(err > 1e-5);
    if (ur == InputReference::Zero) CHECK(err < 0.1);
    else CHECK(err < 1e-6);
  }
}

TEST_CASE("closed loop with obstacle points stays finite and reports timings") {
  NmpcSettings s;
  Nmpc mpc(s);
  StateVec x = hover_state(10.0, 3.0, 1.0);
  ReferenceSettings rs;
  ReferenceGenerator gen(rs);
  PointsT obs(10, 3);
  for (int i = 0; i < 10; ++i) obs.row(i) << 7.0, -1.0 + 0.2 * i, 1.0;
  double total = 0;
  int n = 0;
  for (int i = 0; i < 200; ++i) {
    const RefMatrix& ref = gen.generate(x.segment<3>(kIp), x.segment<4>(kIq), std::nan(""), 0.02 * i);
    const NmpcResult& r = mpc.solve(x, ref, obs);
    REQUIRE(std::isfinite(r.u0.sum()));
    x = plant(x, r.u0, 0.02, s.model);
    if (i >= 20) { total += r.solve_time_us; ++n; }
  }
  std::printf("mean RTI step (K = 10) %.1f us\n", total / n);
}

TEST_CASE("a QP at its iteration cap is a failure with the hover fallback, never a success") {
  NmpcSettings s;
  s.qp.max_iterations = 1;
  Nmpc mpc(s);
  StateVec x = hover_state(12.0, 2.0, 1.0);
  x.segment<3>(kIv) << -3.0, 1.0, 0.5;
  TrajX ref(1, kNx);
  ref.row(0) = hover_state(6.0, 0.0, 0.0).transpose();
  PointsT obs(2, 3);
  obs << 11.0, 2.0, 1.0, 10.0, 2.5, 1.2;
  const NmpcResult& r = mpc.solve(x, ref, obs);
  CHECK(r.status == NmpcStatus::QpMaxIterations);
  CHECK_FALSE(r.ok);
  CHECK(r.u0.isApproxToConstant(s.model.hover_input()));
  CHECK(r.body_rates.norm() == 0.0);
  CHECK(r.thrust_N == doctest::Approx(s.model.mass * s.model.gravity));
  CHECK(r.X.allFinite());
}

TEST_CASE("non-finite input gives the fallback with status non_finite") {
  NmpcSettings s;
  Nmpc mpc(s);
  StateVec x = hover_state(6.0, 0.0, 0.0);
  x[4] = std::nan("");
  TrajX ref(1, kNx);
  ref.row(0) = hover_state(6.0, 0.0, 0.0).transpose();
  const NmpcResult& r = mpc.solve(x, ref, PointsT(0, 3));
  CHECK(r.status == NmpcStatus::NonFinite);
  CHECK_FALSE(r.ok);
  CHECK(r.u0.allFinite());
  CHECK(r.X.allFinite());
}

TEST_CASE("multiple shooting: every returned node respects the velocity box at every RTI step") {
  NmpcSettings s;
  s.v_max = 4.0;
  Nmpc mpc(s);
  StateVec x = hover_state(16.0, 0.0, 0.0);
  ReferenceSettings rs;
  ReferenceGenerator gen(rs);
  double worst = 0.0;
  for (int i = 0; i < 150; ++i) {
    const RefMatrix& ref = gen.generate(x.segment<3>(kIp), x.segment<4>(kIq), std::nan(""), 0.02 * i);
    const NmpcResult& r = mpc.solve(x, ref, PointsT(0, 3));
    REQUIRE(r.ok);
    worst = std::max(worst, r.X.bottomRows(s.horizon).middleCols<3>(kIv).cwiseAbs().maxCoeff());
    x = plant(x, r.u0, 0.02, s.model);
  }
  CHECK(worst <= 4.0 + 1e-6);
  CHECK(worst > 3.9);
}

TEST_CASE("obstacle velocities must match the points") {
  Nmpc mpc(NmpcSettings{});
  const StateVec x = hover_state(6.0, 0.0, 0.0);
  PointsT obs(2, 3), vel(1, 3);
  obs << 3, 0, 0, 4, 0, 0;
  vel << -1, 0, 0;
  CHECK_THROWS_AS(mpc.solve(x, x.transpose(), obs, vel), std::invalid_argument);
  PointsT vel2(2, 3);
  vel2 << -1, 0, 0, -1, 0, 0;
  CHECK(mpc.solve(x, x.transpose(), obs, vel2).ok);
}

TEST_CASE("the floor keeps a descent toward a goal below it above the floor, and is off by default") {
  NmpcSettings s;
  // Hovering 6 m behind the target at z = 3 m, the goal 4 m lower than the floor at 0.5 m.
  const auto fly = [&](double floor, double* z_low) {
    Nmpc mpc(s);
    if (floor > -1e9) mpc.set_floor(floor);
    StateVec x = hover_state(-6.0, 0.0, 3.0);
    StateVec goal = hover_state(-6.0, 0.0, -3.5);
    *z_low = x[kIp + 2];
    for (int i = 0; i < 200; ++i) {
      const NmpcResult& r = mpc.solve(x, goal.transpose(), PointsT(0, 3));
      REQUIRE(r.ok);
      x = plant(x, r.u0, 0.02, s.model);
      *z_low = std::min(*z_low, x[kIp + 2]);
    }
    return x[kIp + 2];
  };
  double low_off = 0.0, low_on = 0.0;
  const double z_off = fly(-1e10, &low_off);
  const double z_on = fly(0.5, &low_on);
  CHECK(z_off < -3.0);     // without a floor it reaches the goal
  CHECK(low_on > 0.4);     // with it, never more than 0.1 m below the floor
  CHECK(z_on == doctest::Approx(0.5).epsilon(0.1));  // and it rests on the floor, not above it
  Nmpc mpc(s);
  CHECK(std::isinf(mpc.floor()));
  CHECK_THROWS_AS(mpc.set_floor(std::nan("")), std::invalid_argument);
  CHECK_THROWS_AS(mpc.set_floor(std::numeric_limits<double>::infinity()), std::invalid_argument);
}

TEST_CASE("the orbit weight can be changed between solves and is checked") {
  NmpcSettings s;
  Nmpc mpc(s);
  CHECK(mpc.orbit_weight() == doctest::Approx(s.Q_orbit));
  mpc.set_orbit_weight(3.5);
  CHECK(mpc.orbit_weight() == doctest::Approx(3.5));
  CHECK_THROWS_AS(mpc.set_orbit_weight(-1.0), std::invalid_argument);
  CHECK_THROWS_AS(mpc.set_orbit_weight(std::numeric_limits<double>::quiet_NaN()), std::invalid_argument);
  CHECK(mpc.orbit_weight() == doctest::Approx(3.5));
}

TEST_CASE("set_mass: the model's mass is replaced, the hover command follows it, bad masses throw") {
  NmpcSettings s;
  Nmpc mpc(s);
  CHECK(mpc.mass() == doctest::Approx(s.model.mass));
  const double m = 1.4 * s.model.mass;
  mpc.set_mass(m);
  CHECK(mpc.mass() == doctest::Approx(m));
  StateVec x0 = StateVec::Zero();
  x0(6) = 1.0;
  TrajX ref(1, kNx);
  ref.row(0) = x0.transpose();
  double thrust = 0.0;
  for (int i = 0; i < 40; ++i) thrust = mpc.solve(x0, ref, PointsT(0, 3)).thrust_N;
  CHECK(thrust == doctest::Approx(m * 9.81).epsilon(0.01));  // the hover of the new mass, in the model's newtons
  CHECK_THROWS_AS(mpc.set_mass(0.0), std::invalid_argument);
  CHECK_THROWS_AS(mpc.set_mass(std::numeric_limits<double>::infinity()), std::invalid_argument);
  CHECK(mpc.mass() == doctest::Approx(m));
  s.u_ref = InputReference::Hover;
  Nmpc hover_ref(s);
  hover_ref.set_mass(m);
  CHECK(hover_ref.u_ref()(0) == doctest::Approx(std::sqrt(m * 9.81 / (4.0 * s.model.k_tau))));
}

TEST_CASE("at an exact hover equilibrium the full step is taken: no line search on a rounding-level merit change") {
  for (bool ms : {false, true})
    for (int iters : {1, 2, 4}) {
      NmpcSettings s;
      s.u_ref = InputReference::Hover;  // x̂ = x_ref at hover with ū = hover: the QP step and the decrease are ≈ 0
      s.multiple_shooting = ms;
      s.max_iterations = iters;
      s.step_tol = 0.0;
      Nmpc mpc(s);
      const StateVec x = hover_state(6.0, 0.0, 2.0);
      TrajX ref(1, kNx);
      ref.row(0) = x.transpose();
      PointsT none(0, 3);
      for (int call = 0; call < 3; ++call) {
        const NmpcResult& r = mpc.solve(x, ref, none);
        CAPTURE(ms);
        CAPTURE(iters);
        CAPTURE(call);
        REQUIRE(r.ok);
        CHECK(r.step_length == 1.0);
      }
    }
}

TEST_CASE("rotor drag in the model: holding a point of a moving T in drag, the drag-aware NMPC has no steady offset") {
  // The plant has NOVA's simulated rotor drag and T's origin moves at 6 m/s through still air; the drone holds a
  // point of T (v_T = 0), so it flies through the air at c and must lean against drag. The seed's model (no drag)
  // leaves a steady offset; the model with the plant's drag and c does not.
  QuadrotorParams truth;
  truth.drag_xy = 0.3;
  truth.drag_z = 0.1;
  truth.air_velocity = Eigen::Vector3d(6.0, -1.0, 0.0);
  double err[2] = {0.0, 0.0};
  for (int modelled = 0; modelled < 2; ++modelled) {
    NmpcSettings s;
    s.u_ref = InputReference::Hover;
    if (modelled) {
      s.model.drag_xy = truth.drag_xy;
      s.model.drag_z = truth.drag_z;
    }
    Nmpc mpc(s);
    if (modelled) mpc.set_air_velocity(truth.air_velocity);
    StateVec x = hover_state(6.0, 0.0, 2.0);
    TrajX ref(1, kNx);
    ref.row(0) = x.transpose();
    for (int i = 0; i < 500; ++i) {  // 10 s at 50 Hz
      const NmpcResult& r = mpc.solve(x, ref, PointsT(0, 3));
      REQUIRE(r.ok);
      x = plant(x, r.u0, 0.02, truth);
    }
    err[modelled] = (x.segment<3>(kIp) - ref.row(0).segment<3>(kIp).transpose()).norm();
    CHECK(x.allFinite());
  }
  std::printf("steady offset holding a point in 6 m/s of air: seed model %.3f m, drag model %.4f m\n", err[0], err[1]);
  CHECK(err[0] > 0.1);
  CHECK(err[1] < 0.01);
  Nmpc mpc{NmpcSettings{}};
  CHECK_THROWS_AS(mpc.set_air_velocity(Eigen::Vector3d(0.0, std::nan(""), 0.0)), std::invalid_argument);
  CHECK_THROWS_AS(mpc.set_air_velocity(Eigen::Vector3d::Zero(), Eigen::Vector3d(0.0, 0.0, HUGE_VAL)),
                  std::invalid_argument);
  mpc.set_air_velocity(Eigen::Vector3d(1.0, 2.0, 3.0));
  CHECK(mpc.air_velocity() == Eigen::Vector3d(1.0, 2.0, 3.0));
  CHECK(mpc.air_velocity_rate() == Eigen::Vector3d::Zero());
}

TEST_CASE("the air velocity's rate: each interval of the plan sees c + rate·t at its midpoint") {
  // Single shooting: the returned nodes are the model's RK4 rollout of U, so each step can be redone by hand.
  NmpcSettings s;
  s.multiple_shooting = false;
  s.model.drag_xy = 0.3;
  s.model.drag_z = 0.1;
  const Eigen::Vector3d c(8.0, 0.0, 0.0), rate(-3.0, 1.0, 0.0);
  Nmpc mpc(s);
  mpc.set_air_velocity(c, rate);
  const StateVec x = hover_state(-8.0, 0.0, 2.0);
  TrajX ref(1, kNx);
  ref.row(0) = x.transpose();
  const NmpcResult& r = mpc.solve(x, ref, PointsT(0, 3));
  REQUIRE(r.ok);
  double moved = 0.0;
  for (int k = 0; k < s.horizon; ++k) {
    QuadrotorParams P = s.model;
    P.air_velocity = c + ((k + 0.5) * s.dt) * rate;
    const StateVec xn = rk4_step(r.X.row(k).transpose(), r.U.row(k).transpose(), s.dt, P);
    CHECK((xn - r.X.row(k + 1).transpose()).norm() < 1e-9);
    P.air_velocity = c;  // the rate is what makes the difference
    moved = std::max(moved, (rk4_step(r.X.row(k).transpose(), r.U.row(k).transpose(), s.dt, P) - xn).norm());
  }
  CHECK(moved > 1e-3);
}
