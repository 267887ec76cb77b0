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

double chi2_quantile(double p, int dof) {
  if (dof == 3) return chi2_quantile_3dof(p);
  if (dof < 1) throw std::invalid_argument("chi2 degrees of freedom must be >= 1, got " + std::to_string(dof));
  if (!(p > 0.0 && p < 1.0)) throw std::invalid_argument("chi2 probability must lie in (0, 1), got " + std::to_string(p));
  // Standard normal quantile by bisection on erfc, then Wilson–Hilferty.
  double lo = -10.0, hi = 10.0;
  for (int i = 0; i < 200; ++i) {
    const double mid = 0.5 * (lo + hi);
    (0.5 * std::erfc(-mid / std::sqrt(2.0)) < p ? lo : hi) = mid;
  }
  const double z = 0.5 * (lo + hi);
  const double k = dof;
  const double c = 2.0 / (9.0 * k);
  const double t = 1.0 - c + z * std::sqrt(c);
  return k * t * t * t;
}

}  // namespace estimation
}  // namespace nova
