#include "nova/estimation/sigma_points.hpp"

#include <cmath>
#include <stdexcept>
#include <string>

#include "nova/estimation/ukf_state.hpp"

namespace nova {
namespace estimation {

template <int N>
MerweWeights<N>::MerweWeights(double alpha, double beta, double kappa) {
  if (!(alpha > 0.0) || !std::isfinite(alpha) || !std::isfinite(beta) || !std::isfinite(kappa)) {
    throw std::invalid_argument("sigma-point parameters must be finite with alpha > 0, got alpha=" +
                                std::to_string(alpha) + ", beta=" + std::to_string(beta) +
                                ", kappa=" + std::to_string(kappa));
  }
  const double n = N;
  const double lambda = alpha * alpha * (n + kappa) - n;
  if (!(n + lambda > 0.0)) {
    throw std::invalid_argument("sigma-point parameters give n + lambda = " + std::to_string(n + lambda) +
                                " <= 0; need alpha^2 (n + kappa) > 0");
  }
  gamma = std::sqrt(n + lambda);
  wm.setConstant(0.5 / (n + lambda));
  wc = wm;
  wm[0] = lambda / (n + lambda);
  wc[0] = wm[0] + 1.0 - alpha * alpha + beta;
}

template struct MerweWeights<UkfState::kDim>;
template struct MerweWeights<6>;
template struct MerweWeights<3>;

namespace {
double chi2_cdf_3dof(double x) {
  if (x <= 0.0) return 0.0;
  return std::erf(std::sqrt(0.5 * x)) - std::sqrt(2.0 * x / M_PI) * std::exp(-0.5 * x);
}
}  // namespace

double chi2_quantile_3dof(double p) {
  if (!(p > 0.0 && p < 1.0)) throw std::invalid_argument("chi2 probability must lie in (0, 1), got " + std::to_string(p));
  double lo = 0.0, hi = 1.0;
  while (chi2_cdf_3dof(hi) < p) hi *= 2.0;
  for (int i = 0; i < 200 && hi - lo > 1e-12; ++i) {
    const double mid = 0.5 * (lo + hi);
    (chi2_cdf_3dof(mid) < p ? lo : hi) = mid;
  }
  return 0.5 * (lo + hi);
}

namespace {
/// P(χ²_k ≤ x) for integer k >= 1, closed form: even k `1 − e^{−x/2} Σ_{i<k/2} (x/2)^i / i!`, odd k
/// `erf(√(x/2)) − e^{−x/2} Σ_{i<(k−1)/2} (x/2)^{i+½} / Γ(i + 3/2)`.
double chi2_cdf(double x, int k) {
  if (x <= 0.0) return 0.0;
  const double h = 0.5 * x;
  double sum = 0.0;
  if (k % 2 == 0) {
    double term = 1.0;
    for (int i = 0; i < k / 2; ++i) {
      sum += term;
      term *= h / (i + 1);
    }
    return 1.0 - std::exp(-h) * sum;
  }
  double term = std::sqrt(h) / std::tgamma(1.5);
  for (int i = 0; i < (k - 1) / 2; ++i) {
    sum += term;
    term *= h / (i + 1.5);
  }
  return std::erf(std::sqrt(h)) - std::exp(-h) * sum;
}
}  // namespace

double chi2_quantile(double p, int dof) {
  if (dof < 1 || dof > 200) throw std::invalid_argument("chi2 degrees of freedom must lie in [1, 200], got " + std::to_string(dof));
  if (!(p > 0.0 && p < 1.0)) throw std::invalid_argument("chi2 probability must lie in (0, 1), got " + std::to_string(p));
  double lo = 0.0, hi = dof + 10.0;
  while (chi2_cdf(hi, dof) < p) hi *= 2.0;
  for (int i = 0; i < 200 && hi - lo > 1e-12 * std::max(1.0, hi); ++i) {
    const double mid = 0.5 * (lo + hi);
    (chi2_cdf(mid, dof) < p ? lo : hi) = mid;
  }
  return 0.5 * (lo + hi);
}

}  // namespace estimation
}  // namespace nova
