#include "nova/perception/depth_completion.hpp"

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

namespace nova {
namespace perception {

const char* to_string(FitStatus s) {
  switch (s) {
    case FitStatus::Ok:
      return "ok";
    case FitStatus::TooFewPixels:
      return "too_few_pixels";
    case FitStatus::Singular:
      return "singular";
    case FitStatus::NonMonotonic:
      return "non_monotonic";
  }
  return "unknown";
}

const char* to_string(CoefficientSource s) {
  switch (s) {
    case CoefficientSource::Fit:
      return "fit";
    case CoefficientSource::LinearFallback:
      return "linear_fallback";
    case CoefficientSource::LastGood:
      return "last_good";
    case CoefficientSource::None:
      return "none";
  }
  return "unknown";
}

const char* to_string(RobustLoss s) { return s == RobustLoss::Huber ? "huber" : "none"; }

void DepthCompletionSettings::validate() const {
  auto finite_pos = [](double v, const char* name) {
    if (!(std::isfinite(v) && v > 0.0))
      throw std::invalid_argument(std::string(name) + " must be finite and > 0, got " + std::to_string(v));
  };
  finite_pos(fx, "fx");
  finite_pos(baseline_m, "baseline_m");
  finite_pos(epsilon, "epsilon");
  finite_pos(max_depth_m, "max_depth_m");
  finite_pos(huber_delta_px, "huber_delta_px");
  finite_pos(singular_rcond, "singular_rcond");
  if (!(std::isfinite(min_depth_m) && min_depth_m >= 0.0 && min_depth_m < max_depth_m)) {
    throw std::invalid_argument("need 0 <= min_depth_m < max_depth_m, got min=" + std::to_string(min_depth_m) +
                                ", max=" + std::to_string(max_depth_m));
  }
  if (min_valid_px < 3) throw std::invalid_argument("min_valid_px must be >= 3, got " + std::to_string(min_valid_px));
  if (robust_iterations < 0 || robust_iterations > 100) {
    throw std::invalid_argument("robust_iterations must be in [0, 100], got " + std::to_string(robust_iterations));
  }
  if (!(smoothing_alpha > 0.0 && smoothing_alpha <= 1.0)) {
    throw std::invalid_argument("smoothing_alpha must be in (0, 1], got " + std::to_string(smoothing_alpha));
  }
  speckle.validate();
}

namespace {

/// Weighted moments of u = Δ_rel − shift and y = Δ_abs: s_k = Σ w u^k, t_k = Σ w y u^k (double precision).
struct Moments {
  double s0 = 0, s1 = 0, s2 = 0, s3 = 0, s4 = 0, t0 = 0, t1 = 0, t2 = 0;
  void add(double u, double y, double w) {
    const double u2 = u * u;
    s0 += w;
    s1 += w * u;
    s2 += w * u2;
    s3 += w * u2 * u;
    s4 += w * u2 * u2;
    t0 += w * y;
    t1 += w * y * u;
    t2 += w * y * u2;
  }
};

/// Quadratic least squares in u from the 3×3 normal equations, Jacobi-equilibrated; false when singular.
bool solve_quadratic(const Moments& m, double rcond, DisparityPolynomial& out) {
  Eigen::Matrix3d A;
  A << m.s4, m.s3, m.s2, m.s3, m.s2, m.s1, m.s2, m.s1, m.s0;
  const Eigen::Vector3d rhs(m.t2, m.t1, m.t0);
  const Eigen::Vector3d diag = A.diagonal();
  if (!(diag.minCoeff() > 0.0) || !A.allFinite() || !rhs.allFinite()) return false;
  const Eigen::Vector3d D = diag.cwiseSqrt().cwiseInverse();
  const Eigen::Matrix3d As = D.asDiagonal() * A * D.asDiagonal();
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(As, Eigen::ComputeEigenvectors);
  const Eigen::Vector3d lam = eig.eigenvalues();
  if (!(lam(0) > rcond * lam(2))) return false;
  const Eigen::Vector3d ys = eig.eigenvectors() * ((eig.eigenvectors().transpose() * D.cwiseProduct(rhs)).cwiseQuotient(lam));
  const Eigen::Vector3d x = D.cwiseProduct(ys);
  if (!x.allFinite()) return false;
  out = DisparityPolynomial{x(0), x(1), x(2)};
  return true;
}

/// Linear least squares in u (a = 0); false when singular.
bool solve_linear(const Moments& m, double rcond, DisparityPolynomial& out) {
  if (!(m.s2 > 0.0 && m.s0 > 0.0)) return false;
  const double d1 = 1.0 / std::sqrt(m.s2), d0 = 1.0 / std::sqrt(m.s0);
  const double off = m.s1 * d1 * d0;  // scaled matrix [[1, off], [off, 1]], eigenvalues 1 ± |off|
  const double lmin = 1.0 - std::fabs(off), lmax = 1.0 + std::fabs(off);
  if (!(lmin > rcond * lmax)) return false;
  const double r1 = m.t1 * d1, r0 = m.t0 * d0;
  const double det = 1.0 - off * off;
  const double x1 = (r1 - off * r0) / det, x0 = (r0 - off * r1) / det;
  out = DisparityPolynomial{0.0, x1 * d1, x0 * d0};
  return std::isfinite(out.b) && std::isfinite(out.c);
}

/// Increasing over [u_min, u_max]: the derivative 2a·u + b is linear, so checking both ends suffices.
bool increasing(const DisparityPolynomial& p, double u_min, double u_max) {
  return 2.0 * p.a * u_min + p.b > 0.0 && 2.0 * p.a * u_max + p.b > 0.0;
}

/// Coefficients in u = r − s back to r.
DisparityPolynomial unshift(const DisparityPolynomial& p, double s) {
  return DisparityPolynomial{p.a, p.b - 2.0 * p.a * s, (p.a * s - p.b) * s + p.c};
}

}  // namespace

DepthCompletion::DepthCompletion(const DepthCompletionSettings& settings)
    : settings_(settings), speckle_(settings.speckle) {
  settings_.validate();
}

void DepthCompletion::reset() {
  has_theta_ = false;
  theta_ = DisparityPolynomial{};
}

FitReport DepthCompletion::complete(const ImageView& stereo, const ImageView& rel, const MutableImageView& out) {
  if (stereo.width != rel.width || stereo.height != rel.height || out.width != rel.width ||
      out.height != rel.height) {
    throw std::invalid_argument("stereo depth, relative disparity and output must have the same size");
  }
  const DepthCompletionSettings& S = settings_;
  const double fB = S.fx * S.baseline_m, eps = S.epsilon;
  const std::ptrdiff_t n = stereo.size();
  if (static_cast<std::ptrdiff_t>(fit_r_.size()) != n) {
    fit_r_.resize(n);
    fit_y_.resize(n);
  }
  FitReport rep;
  rep.n_speckle = speckle_.apply(stereo, S.min_depth_m, S.max_depth_m);

  // One pass over the image: collect valid (Δ_rel, Δ_abs) compactly (for the IRLS re-weightings) and accumulate
  // the unweighted normal equations about the first valid Δ_rel (the shift keeps them well conditioned).
  const std::uint8_t* lab = speckle_.labels();
  const float* D = stereo.data;
  const float* R = rel.data;
  float* fr = fit_r_.data();
  float* fy = fit_y_.data();
  std::ptrdiff_t m = 0;
  double shift = 0.0;
  float rmin = 0.0f, rmax = 0.0f;
  Moments mom;
  for (std::ptrdiff_t i = 0; i < n; ++i) {
    const float r = R[i];
    if (lab[i] != kKept || !std::isfinite(r)) continue;
    const float y = static_cast<float>(fB / (static_cast<double>(D[i]) + eps));
    if (m == 0) {
      shift = r;
      rmin = rmax = r;
    }
    rmin = std::min(rmin, r);
    rmax = std::max(rmax, r);
    mom.add(static_cast<double>(r) - shift, y, 1.0);
    fr[m] = r;
    fy[m] = y;
    ++m;
  }
  rep.n_valid = static_cast<int>(m);
  rep.rel_min = rmin;
  rep.rel_max = rmax;

  DisparityPolynomial fit_u;  // in u = r − shift
  bool have_frame_coeffs = false;
  if (m < S.min_valid_px) {
    rep.status = FitStatus::TooFewPixels;
  } else {
    bool ok = solve_quadratic(mom, S.singular_rcond, fit_u);
    if (ok && S.robust == RobustLoss::Huber) {
      const double delta = S.huber_delta_px;
      for (int it = 0; it < S.robust_iterations && ok; ++it) {
        Moments w;
        for (std::ptrdiff_t k = 0; k < m; ++k) {
          const double u = static_cast<double>(fr[k]) - shift, y = fy[k];
          const double res = std::fabs(y - fit_u(u));
          w.add(u, y, res <= delta ? 1.0 : delta / res);
        }
        mom = w;
        ok = solve_quadratic(mom, S.singular_rcond, fit_u);
      }
    }
    if (!ok) {
      rep.status = FitStatus::Singular;
    } else {
      rep.frame_fit = unshift(fit_u, shift);
      const double umin = static_cast<double>(rmin) - shift, umax = static_cast<double>(rmax) - shift;
      if (increasing(fit_u, umin, umax)) {
        rep.status = FitStatus::Ok;
        rep.source = CoefficientSource::Fit;
        have_frame_coeffs = true;
      } else {
        rep.status = FitStatus::NonMonotonic;
        DisparityPolynomial lin;
        if (solve_linear(mom, S.singular_rcond, lin) && increasing(lin, umin, umax)) {
          fit_u = lin;
          rep.source = CoefficientSource::LinearFallback;
          have_frame_coeffs = true;
        }
      }
    }
  }

  if (have_frame_coeffs) {
    const DisparityPolynomial f = unshift(fit_u, shift);
    if (has_theta_) {
      const double a = S.smoothing_alpha;
      theta_.a = (1.0 - a) * theta_.a + a * f.a;
      theta_.b = (1.0 - a) * theta_.b + a * f.b;
      theta_.c = (1.0 - a) * theta_.c + a * f.c;
    } else {
      theta_ = f;
      has_theta_ = true;
    }
  } else {
    rep.source = has_theta_ ? CoefficientSource::LastGood : CoefficientSource::None;
  }

  float* o = out.data;
  if (!has_theta_) {
    std::fill(o, o + n, 0.0f);
    return rep;
  }
  rep.applied = theta_;

  if (m > 0) {
    double ss = 0.0;
    for (std::ptrdiff_t k = 0; k < m; ++k) {
      const double e = static_cast<double>(fy[k]) - theta_(fr[k]);
      ss += e * e;
    }
    rep.residual_px = std::sqrt(ss / static_cast<double>(m));
  }

  // D_com = f·B / (Δ_com + ε), clamped to the valid range; Δ_com ≤ 0 or a non-finite Δ_rel → invalid (0).
  const double a = theta_.a, b = theta_.b, c = theta_.c;
  const double lo = S.min_depth_m, hi = S.max_depth_m;
  std::ptrdiff_t completed = 0;
  for (std::ptrdiff_t i = 0; i < n; ++i) {
    const double r = R[i];
    const double disp = (a * r + b) * r + c;
    float v = 0.0f;
    if (disp > 0.0 && std::isfinite(disp)) {
      v = static_cast<float>(std::min(hi, std::max(lo, fB / (disp + eps))));
      ++completed;
    }
    o[i] = v;
  }
  rep.n_completed = static_cast<int>(completed);
  return rep;
}

}  // namespace perception
}  // namespace nova
