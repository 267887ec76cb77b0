#include <doctest.h>

#include <limits>
#include <random>

#include "nova/control/qp.hpp"

using namespace nova::control;

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

/// Largest violation of the KKT conditions of the L1-soft QP (stationarity, primal feasibility of hard parts,
/// dual sign / bound, complementarity), each relative to the data scale.
double kkt_residual(const QpProblem& qp, const QpResult& r) {
  const int n = static_cast<int>(qp.g.size()), m = qp.m;
  const Eigen::VectorXd& z = r.z;
  Eigen::VectorXd st = qp.H * z + qp.g - r.y_box - qp.C.topRows(m).transpose() * r.y_row.head(m);
  double res = st.cwiseAbs().maxCoeff() / std::max(1.0, qp.g.cwiseAbs().maxCoeff());
  const double tol = 1e-7;
  for (int i = 0; i < n; ++i) {
    res = std::max(res, std::max(qp.lb[i] - z[i], z[i] - qp.ub[i]));
    if (r.y_box[i] > tol) res = std::max(res, std::abs(z[i] - qp.lb[i]));
    if (r.y_box[i] < -tol) res = std::max(res, std::abs(z[i] - qp.ub[i]));
  }
  const Eigen::VectorXd Cz = qp.C.topRows(m) * z;
  for (int i = 0; i < m; ++i) {
    const double y = r.y_row[i];
    const bool soft = std::isfinite(qp.rho[i]);
    const double below = qp.cl[i] - Cz[i], above = Cz[i] - qp.cu[i];
    if (!soft) res = std::max(res, std::max(below, above));
    if (soft) res = std::max(res, std::abs(y) - qp.rho[i]);
    if (y > tol) res = std::max(res, -below);          // lower side active or violated
    if (y < -tol) res = std::max(res, -above);
    if (soft && below > 1e-6) res = std::max(res, std::abs(y - qp.rho[i]));
    if (soft && above > 1e-6) res = std::max(res, std::abs(y + qp.rho[i]));
    if (below < -1e-6 && above < -1e-6) res = std::max(res, std::abs(y));
  }
  return res;
}

QpProblem random_problem(DenseQpSolver& s, std::mt19937& rng, int m, double soft_fraction) {
  const int n = s.n();
  std::normal_distribution<double> N(0.0, 1.0);
  std::uniform_real_distribution<double> U(0.0, 1.0);
  QpProblem qp = s.make_problem();
  Eigen::MatrixXd M(n, n);
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) M(i, j) = N(rng);
  qp.H = M * M.transpose() / n + 0.1 * Eigen::MatrixXd::Identity(n, n);
  for (int i = 0; i < n; ++i) qp.g[i] = 5.0 * N(rng);
  Eigen::VectorXd zf(n);  // a point inside every hard constraint
  for (int i = 0; i < n; ++i) zf[i] = 0.3 * N(rng);
  for (int i = 0; i < n; ++i) {
    if (U(rng) < 0.7) qp.lb[i] = zf[i] - U(rng);
    if (U(rng) < 0.7) qp.ub[i] = zf[i] + U(rng);
  }
  qp.m = m;
  for (int i = 0; i < m; ++i) {
    for (int j = 0; j < n; ++j) qp.C(i, j) = U(rng) < 0.5 ? N(rng) : 0.0;
    const double cz = qp.C.row(i).dot(zf);
    const double kind = U(rng);
    if (kind < 0.5) qp.cl[i] = cz - U(rng);
    else if (kind < 0.8) qp.cu[i] = cz + U(rng);
    else { qp.cl[i] = cz - U(rng); qp.cu[i] = cz + U(rng); }
    if (U(rng) < soft_fraction) {
      qp.rho[i] = 0.5 + 20.0 * U(rng);
      if (U(rng) < 0.5 && !std::isfinite(qp.cu[i])) qp.cl[i] += 3.0;  // may conflict with the rest
    }
  }
  return qp;
}

}  // namespace

TEST_CASE("unconstrained and box-only problems") {
  DenseQpSolver s(3, 0);
  QpProblem qp = s.make_problem();
  qp.H.diagonal() << 2, 4, 8;
  qp.g << -2, 4, 0;
  const QpResult& r = s.solve(qp);
  CHECK(r.status == QpStatus::Solved);
  CHECK(r.z[0] == doctest::Approx(1.0));
  CHECK(r.z[1] == doctest::Approx(-1.0));
  qp.ub[0] = 0.5;
  qp.lb[1] = -0.25;
  const QpResult& r2 = s.solve(qp);
  CHECK(r2.status == QpStatus::Solved);
  CHECK(r2.z[0] == doctest::Approx(0.5));
  CHECK(r2.z[1] == doctest::Approx(-0.25));
  CHECK(r2.y_box[0] < 0);
  CHECK(r2.y_box[1] > 0);
  CHECK(kkt_residual(qp, r2) < 1e-9);
}

TEST_CASE("random hard and soft problems satisfy the KKT conditions") {
  std::mt19937 rng(42);
  for (int n : {4, 12, 40}) {
    DenseQpSolver s(n, 160);
    for (int trial = 0; trial < 20; ++trial) {
      const int m = (trial % 4) * 40;
      const QpProblem qp = random_problem(s, rng, m, trial % 2 == 0 ? 0.0 : 0.6);
      const QpResult& r = s.solve(qp);
      REQUIRE(r.status == QpStatus::Solved);
      CHECK(kkt_residual(qp, r) < 1e-6);
    }
  }
}

TEST_CASE("an L1-soft row is exact for a large weight and gives way for a small one") {
  DenseQpSolver s(1, 1);
  QpProblem qp = s.make_problem();
  qp.H(0, 0) = 1.0;
  qp.g[0] = 0.0;  // min ½z² s.t. z ≥ 2 (soft): multiplier 2
  qp.m = 1;
  qp.C(0, 0) = 1.0;
  qp.cl[0] = 2.0;
  qp.rho[0] = 10.0;
  CHECK(s.solve(qp).z[0] == doctest::Approx(2.0));
  qp.rho[0] = 0.5;  // ρ < multiplier: z = ρ (the penalty's slope balances the cost)
  const QpResult& r = s.solve(qp);
  CHECK(r.status == QpStatus::Solved);
  CHECK(r.z[0] == doctest::Approx(0.5));
  CHECK(r.y_row[0] == doctest::Approx(0.5));
  CHECK(r.objective == doctest::Approx(0.5 * 0.25 + 0.5 * 1.5));
}

TEST_CASE("contradictory soft rows stay solvable; contradictory hard rows are reported infeasible") {
  DenseQpSolver s(2, 2);
  QpProblem qp = s.make_problem();
  qp.m = 2;
  qp.C.row(0) << 1, 0;
  qp.C.row(1) << 1, 0;
  qp.cl[0] = 1.0;   // z0 ≥ 1
  qp.cu[1] = -1.0;  // z0 ≤ −1
  qp.rho.head(2).setConstant(3.0);
  const QpResult& r = s.solve(qp);
  CHECK(r.status == QpStatus::Solved);
  CHECK(std::isfinite(r.z[0]));
  CHECK(kkt_residual(qp, r) < 1e-9);
  qp.rho.head(2).setConstant(kInf);
  CHECK(s.solve(qp).status == QpStatus::Infeasible);
}

TEST_CASE("huge finite bounds (1e9, 1e20) behave as infinite ones") {
  std::mt19937 rng(9);
  DenseQpSolver s(20, 60);
  QpProblem qp = random_problem(s, rng, 60, 0.5);
  const Eigen::VectorXd z_ref = s.solve(qp).z;
  for (double big : {1e9, 1e20}) {
    QpProblem q2 = qp;
    for (int i = 0; i < 20; ++i) {
      if (!std::isfinite(q2.lb[i])) q2.lb[i] = -big;
      if (!std::isfinite(q2.ub[i])) q2.ub[i] = big;
    }
    for (int i = 0; i < 60; ++i) {
      if (!std::isfinite(q2.cl[i])) q2.cl[i] = -big;
      if (!std::isfinite(q2.cu[i])) q2.cu[i] = big;
    }
    const QpResult& r = s.solve(q2);
    CHECK(r.status == QpStatus::Solved);
    CHECK((r.z - z_ref).cwiseAbs().maxCoeff() < 1e-9);
  }
}

TEST_CASE("a QP stopped at its iteration cap does not report success") {
  std::mt19937 rng(1);
  QpSettings st;
  st.max_iterations = 2;
  DenseQpSolver s(40, 120, st);
  const QpProblem qp = random_problem(s, rng, 120, 0.3);
  const QpResult& r = s.solve(qp);
  CHECK(r.iterations == 2);
  CHECK(r.status == QpStatus::MaxIterations);
}

TEST_CASE("bad data is reported, not solved") {
  DenseQpSolver s(2, 1);
  QpProblem qp = s.make_problem();
  qp.H(0, 0) = -1.0;
  CHECK(s.solve(qp).status == QpStatus::NotConvex);
  qp = s.make_problem();
  qp.g[1] = std::numeric_limits<double>::quiet_NaN();
  CHECK(s.solve(qp).status == QpStatus::NonFinite);
  qp = s.make_problem();
  qp.lb[0] = 1.0;
  qp.ub[0] = 0.0;
  CHECK(s.solve(qp).status == QpStatus::Infeasible);
}
