#pragma once
/// The one shared finite-difference helper of the C++ tests: every analytic Jacobian is checked through it.

#include <Eigen/Core>
#include <functional>

namespace nova {
namespace testing {

/// Central-difference Jacobian of `f` at `x`: column j is (f(x + h e_j) − f(x − h e_j)) / 2h.
inline Eigen::MatrixXd numeric_jacobian(const std::function<Eigen::VectorXd(const Eigen::VectorXd&)>& f,
                                        const Eigen::VectorXd& x, double h = 1e-6) {
  const Eigen::VectorXd f0 = f(x);
  Eigen::MatrixXd J(f0.size(), x.size());
  for (Eigen::Index j = 0; j < x.size(); ++j) {
    Eigen::VectorXd xp = x, xm = x;
    xp[j] += h;
    xm[j] -= h;
    J.col(j) = (f(xp) - f(xm)) / (2.0 * h);
  }
  return J;
}

/// Largest absolute entry of A − B, relative to max(1, |B|∞).
inline double relative_error(const Eigen::MatrixXd& A, const Eigen::MatrixXd& B) {
  const double scale = std::max(1.0, B.cwiseAbs().maxCoeff());
  return (A - B).cwiseAbs().maxCoeff() / scale;
}

}  // namespace testing
}  // namespace nova
