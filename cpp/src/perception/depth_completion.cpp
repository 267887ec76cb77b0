#include "nova/perception/depth_completion.hpp"

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <limits>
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
    case FitStatus::RankDeficient:
      return "rank_deficient";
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
  if (!(std::isfinite(min_relative_spread) && min_relative_spread >= 0.0 && min_relative_spread < 1.0)) {
    throw std::invalid_argument("min_relative_spread must be in [0, 1), got " + std::to_string(min_relative_spread));
  }
  if (!(std::isfinite(flat_tolerance) && flat_tolerance >= 0.0 && flat_tolerance < 1.0)) {
    throw std::invalid_argument("flat_tolerance must be in [0, 1), got " + std::to_string(flat_tolerance));
  }
  if (!(std::isfinite(min_depth_m) && min_depth_m >= 0.0 && min_depth_m < max_depth_m)) {
    throw std::invalid_argument("need 0 <= min_depth_m < max_depth_m, got min=" + std::to_string(min_depth_m) +
                                ", max=" + std::to_string(max_depth_m));
  }
  if (min_valid_px < 3) throw std::invalid_argument("min_valid_px must be >= 3, got " + std::to_string(min_valid_px));
  if (robust_max_px < 3) throw std::invalid_argument("robust_max_px must be >= 3, got " + std::to_string(robust_max_px));
  if (robust_iterations < 0 || robust_iterations > 100) {
    throw std::invalid_argument("robust_iterations must be in [0, 100], got " + std::to_string(robust_iterations));
  }
  if (fit_stride < 1 || fit_stride > 16) {
    throw std::invalid_argument("fit_stride must be in [1, 16], got " + std::to_string(fit_stride));
  }
  if (!(smoothing_alpha > 0.0 && smoothing_alpha <= 1.0)) {
    throw std::invalid_argument("smoothing_alpha must be in (0, 1], got " + std::to_string(smoothing_alpha));
  }
  speckle.validate();
}

namespace detail {

/// Weighted moments of u = Δ_rel − shift and y = Δ_abs: s_k = Σ w u^k, t_k = Σ w y u^k (double precision).
struct Moments {
  double s0 = 0, s1 = 0, s2 = 0, s3 = 0, s4 = 0, t0 = 0, t1 = 0, t2 = 0, yy = 0;
  void add(double u, double y, double w) {
    const double wu = w * u, wu2 = wu * u, wy = w * y;
    s0 += w;
    s1 += wu;
    s2 += wu2;
    s3 += wu2 * u;
    s4 += wu2 * u * u;
    t0 += wy;
    t1 += wy * u;
    t2 += wy * u * u;
    yy += wy * y;
  }
  /// Σ w (y − p(u))² in closed form from the moments.
  double sum_sq_residual(const DisparityPolynomial& p) const {
    const double a = p.a, b = p.b, c = p.c;
    const double fit2 = a * a * s4 + 2 * a * b * s3 + (b * b + 2 * a * c) * s2 + 2 * b * c * s1 + c * c * s0;
    const double cross = a * t2 + b * t1 + c * t0;
    return std::max(0.0, yy - 2.0 * cross + fit2);
  }
};

}  // namespace detail

namespace {

using detail::Moments;

/// D_com = clamp(f·B / (Δ_com + ε), lo, hi) per pixel, 0 where Δ_com ≤ 0 or not finite; returns the valid count.
/// Branch-free so that it vectorises.
std::ptrdiff_t apply_polynomial(const float* __restrict R, float* __restrict out, std::ptrdiff_t n,
                                const DisparityPolynomial& p, double fB, double eps, double lo, double hi) {
  const double a = p.a, b = p.b, c = p.c;
  const float fBf = static_cast<float>(fB), epsf = static_cast<float>(eps);
  const float lof = static_cast<float>(lo), hif = static_cast<float>(hi);
  constexpr double kMax = std::numeric_limits<double>::max();
  for (std::ptrdiff_t i = 0; i < n; ++i) {
    const double r = R[i];
    const double disp = (a * r + b) * r + c;
    const bool ok = (disp > 0.0) & (disp <= kMax);  // NaN and ±inf fail
    float dcom = fBf / (static_cast<float>(disp) + epsf);  // float: the output is float32 anyway
    dcom = std::max(dcom, lof);
    dcom = std::min(dcom, hif);
    out[i] = ok ? dcom : 0.0f;
  }
  // Counting in the loop above would stop it vectorising (an int32 sum beside double lanes). With lo > 0 a
  // completed pixel is ≥ lo > 0 and a rejected one is 0, so counting non-zero outputs is exact; lo = 0 recounts.
  std::int32_t completed = 0;  // n ≤ 2^31 (the binding rejects larger maps)
  if (lof > 0.0f) {
    for (std::ptrdiff_t i = 0; i < n; ++i) completed += out[i] != 0.0f ? 1 : 0;
  } else {
    for (std::ptrdiff_t i = 0; i < n; ++i) {
      const double r = R[i];
      const double disp = (a * r + b) * r + c;
      completed += (disp > 0.0 && disp <= kMax) ? 1 : 0;
    }
  }
  return completed;
}

/// Fit pixel i: valid stereo, not a speckle, finite Δ_rel.
inline bool fit_pixel(const SpeckleFilter& sf, const float* R, std::ptrdiff_t i) {
  return sf.kept(i) && std::isfinite(R[i]);
}

/// Δ_abs = f·B / (D + ε) in float (it is stored and fitted as float in both the core and the reference).
inline float abs_disparity(float D, float fBf, float epsf) { return fBf / (D + epsf); }

/// One masked pass over the image: the unweighted normal equations of the fit pixels about `shift`, their count
/// and Δ_rel range. kLanes independent partial sums and branch-free masking let the compiler vectorise without
/// reassociating.
Moments accumulate_image(const SpeckleFilter& sf, const float* R, const float* D, std::ptrdiff_t n, double shift,
                         double fB, double eps, std::ptrdiff_t& count, float& rmin, float& rmax) {
  constexpr int kLanes = 4;
  const float fBf = static_cast<float>(fB), epsf = static_cast<float>(eps);
  constexpr float inf = std::numeric_limits<float>::infinity();
  float lo[kLanes], hi[kLanes];
  double s0[kLanes] = {}, s1[kLanes] = {}, s2[kLanes] = {}, s3[kLanes] = {}, s4[kLanes] = {};
  double t0[kLanes] = {}, t1[kLanes] = {}, t2[kLanes] = {}, yy[kLanes] = {};
  for (int j = 0; j < kLanes; ++j) {
    lo[j] = inf;
    hi[j] = -inf;
  }
  std::ptrdiff_t i = 0;
  for (; i + kLanes <= n; i += kLanes) {
    // A block without fit pixels would add +0 to every sum (never −0: the sums start at +0), so skipping it
    // keeps the bits; invalid stereo comes in long runs (sky, beyond range, the fast mode's 8-px blocks). The
    // short-circuit test costs one look-up on a valid pixel.
    if (!fit_pixel(sf, R, i) && !fit_pixel(sf, R, i + 1) && !fit_pixel(sf, R, i + 2) && !fit_pixel(sf, R, i + 3)) {
      continue;
    }
    double w[kLanes], u[kLanes], y[kLanes];
    for (int j = 0; j < kLanes; ++j) {
      const bool ok = fit_pixel(sf, R, i + j);
      const float r = ok ? R[i + j] : 0.0f;
      w[j] = ok ? 1.0 : 0.0;
      u[j] = ok ? static_cast<double>(r) - shift : 0.0;
      y[j] = ok ? static_cast<double>(abs_disparity(D[i + j], fBf, epsf)) : 0.0;
      lo[j] = ok ? std::min(lo[j], r) : lo[j];
      hi[j] = ok ? std::max(hi[j], r) : hi[j];
    }
    for (int j = 0; j < kLanes; ++j) {
      const double u2 = u[j] * u[j];
      s0[j] += w[j];
      s1[j] += u[j];
      s2[j] += u2;
      s3[j] += u2 * u[j];
      s4[j] += u2 * u2;
      t0[j] += y[j];
      t1[j] += y[j] * u[j];
      t2[j] += y[j] * u2;
      yy[j] += y[j] * y[j];
    }
  }
  Moments mo;
  for (int j = 0; j < kLanes; ++j) {
    mo.s0 += s0[j];
    mo.s1 += s1[j];
    mo.s2 += s2[j];
    mo.s3 += s3[j];
    mo.s4 += s4[j];
    mo.t0 += t0[j];
    mo.t1 += t1[j];
    mo.t2 += t2[j];
    mo.yy += yy[j];
  }
  rmin = *std::min_element(lo, lo + kLanes);
  rmax = *std::max_element(hi, hi + kLanes);
  for (; i < n; ++i) {
    if (!fit_pixel(sf, R, i)) continue;
    rmin = std::min(rmin, R[i]);
    rmax = std::max(rmax, R[i]);
    mo.add(static_cast<double>(R[i]) - shift, abs_disparity(D[i], fBf, epsf), 1.0);
  }
  count = static_cast<std::ptrdiff_t>(mo.s0);
  return mo;
}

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

/// Relative spread of the observed Δ_rel range, (max − min) / max(|min|, |max|); 0 for an all-zero range.
/// Exact inputs (float values) and one correctly rounded division: the same bits in the numpy reference.
double relative_spread(double r_min, double r_max) {
  const double mag = std::max(std::fabs(r_min), std::fabs(r_max));
  return mag > 0.0 ? (r_max - r_min) / mag : 0.0;
}

/// Not decreasing beyond the tolerance over [u_min, u_max]: the derivative 2a·u + b is linear, so its minimum is
/// at an end; that slope times the range may fall to −flat_tolerance × mean Δ_abs (see the setting).
bool increasing(const DisparityPolynomial& p, double u_min, double u_max, double max_drop) {
  const double slope = std::min(2.0 * p.a * u_min + p.b, 2.0 * p.a * u_max + p.b);
  return slope * (u_max - u_min) >= -max_drop;
}

/// Coefficients in u = r − s back to r.
DisparityPolynomial unshift(const DisparityPolynomial& p, double s) {
  return DisparityPolynomial{p.a, p.b - 2.0 * p.a * s, (p.a * s - p.b) * s + p.c};
}

}  // namespace

DepthCompletion::DepthCompletion(const DepthCompletionSettings& settings)
    : settings_((settings.validate(), settings)),
      speckle_(settings.speckle),
      speckle_sub_(SpeckleSettings{settings.speckle.max_px / (settings.fit_stride * settings.fit_stride),
                                   settings.speckle.max_diff_m}) {}

void DepthCompletion::reset() {
  has_theta_ = false;
  theta_ = DisparityPolynomial{};
}

ImageView DepthCompletion::fit_image(const ImageView& src, std::vector<float>& buf) const {
  const int fs = settings_.fit_stride;
  if (fs == 1) return src;
  const int hs = (src.height + fs - 1) / fs, ws = (src.width + fs - 1) / fs;
  const std::size_t ns = static_cast<std::size_t>(hs) * static_cast<std::size_t>(ws);
  if (buf.size() != ns) buf.resize(ns);  // first frame (or a new size) only
  for (int y = 0; y < hs; ++y) {
    const float* row = src.row(y * fs);
    float* dst = buf.data() + static_cast<std::ptrdiff_t>(y) * ws;
    for (int x = 0; x < ws; ++x) dst[x] = row[x * fs];
  }
  return ImageView{buf.data(), hs, ws};
}

bool DepthCompletion::huber_refit(const SpeckleFilter& speckle, const ImageView& fit_d, const ImageView& fit_r,
                                  std::ptrdiff_t m, double shift, DisparityPolynomial& fit_u, Moments& mom) {
  const DepthCompletionSettings& S = settings_;
  // IRLS on a deterministic subsample: the fit pixels among every stride-th image pixel (row-major), about
  // robust_max_px of them.
  const double delta = S.huber_delta_px;
  const std::ptrdiff_t n = fit_d.size(), stride = (m + S.robust_max_px - 1) / S.robust_max_px;
  const float fBf = static_cast<float>(S.fx * S.baseline_m), epsf = static_cast<float>(S.epsilon);
  const float* D = fit_d.data;
  const float* R = fit_r.data;
  // The subsample's (u, y), gathered once in row-major order: every iteration adds the same terms in the same
  // order as a pass over the image would.
  irls_u_.clear();
  irls_y_.clear();
  if (S.robust_iterations > 0) {
    const std::size_t cap = static_cast<std::size_t>(n / stride + 1);
    irls_u_.reserve(cap);  // allocates on the first frame (and if the image grows) only
    irls_y_.reserve(cap);
    for (std::ptrdiff_t i = 0; i < n; i += stride) {
      if (!fit_pixel(speckle, R, i)) continue;
      irls_u_.push_back(static_cast<double>(R[i]) - shift);
      irls_y_.push_back(abs_disparity(D[i], fBf, epsf));
    }
  }
  const std::size_t k_sub = irls_u_.size();
  const double* us = irls_u_.data();
  const double* ys = irls_y_.data();
  bool ok = true;
  for (int it = 0; it < S.robust_iterations && ok; ++it) {
    Moments w;
    for (std::size_t k = 0; k < k_sub; ++k) {
      const double u = us[k], y = ys[k];
      const double res = std::fabs(y - fit_u(u));
      w.add(u, y, res <= delta ? 1.0 : delta / res);
    }
    mom = w;
    ok = solve_quadratic(mom, S.singular_rcond, fit_u);
  }
  return ok;
}

bool DepthCompletion::fit_frame(const FitInputs& in, Moments mom, FitReport& rep, DisparityPolynomial& fit_u) {
  const DepthCompletionSettings& S = settings_;
  if (in.m < in.min_valid) {
    rep.status = FitStatus::TooFewPixels;
    return false;
  }
  if (!(relative_spread(in.rmin, in.rmax) >= S.min_relative_spread)) {
    rep.status = FitStatus::RankDeficient;
    return false;
  }
  const double umin = static_cast<double>(in.rmin) - in.shift, umax = static_cast<double>(in.rmax) - in.shift;
  // How far the fitted disparity may fall across the observed range and still count as increasing (px).
  const double max_drop = S.flat_tolerance * mom.t0 / mom.s0;
  bool ok = solve_quadratic(mom, S.singular_rcond, fit_u);
  if (ok && S.robust == RobustLoss::Huber) ok = huber_refit(*in.speckle, in.fit_d, in.fit_r, in.m, in.shift, fit_u, mom);
  if (ok) rep.frame_fit = unshift(fit_u, in.shift);
  if (ok && increasing(fit_u, umin, umax, max_drop)) {
    rep.status = FitStatus::Ok;
    rep.source = CoefficientSource::Fit;
    return true;
  }
  // A singular quadratic (Δ_rel on two levels) or a decreasing one: the linear fit with the same weights.
  rep.status = ok ? FitStatus::NonMonotonic : FitStatus::Singular;
  DisparityPolynomial lin;
  if (solve_linear(mom, S.singular_rcond, lin) && increasing(lin, umin, umax, max_drop)) {
    fit_u = lin;
    rep.source = CoefficientSource::LinearFallback;
    return true;
  }
  return false;
}

void DepthCompletion::smooth(const DisparityPolynomial& f) {
  if (!has_theta_) {
    theta_ = f;
    has_theta_ = true;
    return;
  }
  const double a = settings_.smoothing_alpha;
  theta_.a = (1.0 - a) * theta_.a + a * f.a;
  theta_.b = (1.0 - a) * theta_.b + a * f.b;
  theta_.c = (1.0 - a) * theta_.c + a * f.c;
}

FitReport DepthCompletion::complete(const ImageView& stereo, const ImageView& rel, const MutableImageView& out) {
  if (stereo.width != rel.width || stereo.height != rel.height || out.width != rel.width ||
      out.height != rel.height) {
    throw std::invalid_argument("stereo depth, relative disparity and output must have the same size");
  }
  const DepthCompletionSettings& S = settings_;
  const double fB = S.fx * S.baseline_m, eps = S.epsilon;
  FitReport rep;
  // The fit's working image: the frame itself, or every fit_stride-th pixel of every fit_stride-th row.
  const int fs = S.fit_stride;
  FitInputs in;
  in.fit_d = fit_image(stereo, sub_d_);
  in.fit_r = fit_image(rel, sub_r_);
  in.speckle = fs > 1 ? &speckle_sub_ : &speckle_;
  in.min_valid = fs > 1 ? std::max(3, (S.min_valid_px + fs * fs - 1) / (fs * fs)) : S.min_valid_px;
  rep.n_speckle = in.speckle->apply(in.fit_d, S.min_depth_m, S.max_depth_m);

  // One masked pass over the image accumulates the normal equations (in double) about the first fit pixel's
  // Δ_rel: the shift keeps them well conditioned when Δ_rel is far from 0.
  const std::ptrdiff_t n = in.fit_d.size();
  const float* R = in.fit_r.data;
  std::ptrdiff_t first = 0;
  while (first < n && !fit_pixel(*in.speckle, R, first)) ++first;
  in.shift = first < n ? R[first] : 0.0;
  const Moments plain =
      accumulate_image(*in.speckle, R, in.fit_d.data, n, in.shift, fB, eps, in.m, in.rmin, in.rmax);
  rep.n_valid = static_cast<int>(in.m);
  rep.rel_min = in.m > 0 ? in.rmin : 0.0;
  rep.rel_max = in.m > 0 ? in.rmax : 0.0;

  DisparityPolynomial fit_u;  // in u = r − shift
  if (fit_frame(in, plain, rep, fit_u)) {
    smooth(unshift(fit_u, in.shift));
  } else {
    rep.source = has_theta_ ? CoefficientSource::LastGood : CoefficientSource::None;
  }

  float* o = out.data;
  if (!has_theta_) {
    std::fill(o, o + out.size(), 0.0f);
    return rep;
  }
  rep.applied = theta_;
  if (in.m > 0) {
    const double s = in.shift;
    const DisparityPolynomial t_u{theta_.a, 2.0 * theta_.a * s + theta_.b, (theta_.a * s + theta_.b) * s + theta_.c};
    rep.residual_px = std::sqrt(plain.sum_sq_residual(t_u) / static_cast<double>(in.m));
  }
  // D_com = f·B / (Δ_com + ε), clamped to the valid range; Δ_com ≤ 0 or a non-finite Δ_rel → invalid (0).
  const std::ptrdiff_t completed =
      apply_polynomial(rel.data, o, out.size(), theta_, fB, eps, S.min_depth_m, S.max_depth_m);
  rep.n_completed = static_cast<int>(completed);
  return rep;
}

}  // namespace perception
}  // namespace nova
