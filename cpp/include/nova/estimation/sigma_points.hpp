#pragma once
/// Scaled sigma points (Van der Merwe) and the χ² quantile used for innovation gating.

#include <Eigen/Core>

namespace nova {
namespace estimation {

/// Weights of the 2n + 1 scaled sigma points `x̂, x̂ ± γ L_i` with `L Lᵀ = P`:
/// `λ = α²(n + κ) − n`, `γ = √(n + λ)`, `Wm_0 = λ/(n + λ)`, `Wc_0 = Wm_0 + 1 − α² + β`, `W_i = 1/(2(n + λ))`.
/// Same parameterisation as filterpy's `MerweScaledSigmaPoints`.
template <int N>
struct MerweWeights {
  static constexpr int kPoints = 2 * N + 1;
  double gamma = 0.0;
  Eigen::Matrix<double, kPoints, 1> wm;
  Eigen::Matrix<double, kPoints, 1> wc;

  /// Throws std::invalid_argument unless α > 0 and n + λ > 0.
  MerweWeights(double alpha, double beta, double kappa);
};

/// Quantile of the χ² distribution with 3 degrees of freedom: the x with P(χ²₃ ≤ x) = p, p in (0, 1).
/// Closed-form CDF `erf(√(x/2)) − √(2x/π) e^{−x/2}` inverted by bisection (|error| < 1e-10).
double chi2_quantile_3dof(double p);

/// Quantile of χ² with `dof` (1..200) degrees of freedom: closed-form CDF inverted by bisection.
double chi2_quantile(double p, int dof);

}  // namespace estimation
}  // namespace nova
