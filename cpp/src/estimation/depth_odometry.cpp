#include "nova/estimation/depth_odometry.hpp"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <stdexcept>
#include <string>

namespace nova {
namespace estimation {

using perception::ImageView;
using perception::PixelRect;

namespace {

void require(bool ok, const char* field, const std::string& what) {
  if (!ok) throw std::invalid_argument(std::string("DepthOdometrySettings.") + field + " " + what);
}

bool inside(const PixelRect& r, int x, int y) { return !r.empty() && x >= r.x0 && x < r.x1 && y >= r.y0 && y < r.y1; }

}  // namespace

void DepthOdometrySettings::validate() const {
  require(stride_px >= 1 && stride_px <= 64, "stride_px", "must be in [1, 64], got " + std::to_string(stride_px));
  require(normal_step_px >= 1 && normal_step_px <= 16, "normal_step_px",
          "must be in [1, 16], got " + std::to_string(normal_step_px));
  require(max_points >= 16, "max_points", "must be >= 16, got " + std::to_string(max_points));
  require(std::isfinite(min_depth_m) && min_depth_m > 0.0, "min_depth_m", "must be finite and > 0");
  require(std::isfinite(max_depth_m) && max_depth_m > min_depth_m, "max_depth_m", "must be finite and > min_depth_m");
  require(std::isfinite(max_depth_jump) && max_depth_jump > 0.0, "max_depth_jump", "must be finite and > 0");
  require(std::isfinite(min_incidence) && min_incidence >= 0.0 && min_incidence < 1.0, "min_incidence",
          "must be in [0, 1)");
  require(std::isfinite(noise_floor_m) && noise_floor_m > 0.0, "noise_floor_m", "must be finite and > 0");
  require(std::isfinite(noise_coeff) && noise_coeff >= 0.0, "noise_coeff", "must be finite and >= 0");
  require(std::isfinite(huber_k) && huber_k > 0.0, "huber_k", "must be finite and > 0");
  require(std::isfinite(gate_sigma) && gate_sigma > 0.0, "gate_sigma", "must be finite and > 0");
  require(std::isfinite(initial_gate_m) && initial_gate_m >= 0.0, "initial_gate_m", "must be finite and >= 0");
  require(max_iterations >= 1 && max_iterations <= 100, "max_iterations", "must be in [1, 100]");
  require(std::isfinite(convergence_m) && convergence_m >= 0.0, "convergence_m", "must be finite and >= 0");
  require(min_inliers >= 3, "min_inliers", "must be >= 3");
  require(std::isfinite(prior_std_m) && prior_std_m > 0.0, "prior_std_m", "must be finite and > 0");
  require(std::isfinite(min_information) && min_information >= 0.0, "min_information", "must be finite and >= 0");
}

const char* to_string(DepthOdometryStatus s) {
  switch (s) {
    case DepthOdometryStatus::kOk: return "ok";
    case DepthOdometryStatus::kDegenerate: return "degenerate";
    case DepthOdometryStatus::kTooFewPoints: return "too_few_points";
    case DepthOdometryStatus::kInvalidInput: return "invalid_input";
  }
  return "unknown";
}

DepthOdometry::DepthOdometry(const geometry::PinholeIntrinsics& K, const geometry::CameraExtrinsics& E,
                             const DepthOdometrySettings& settings)
    : K_(K), E_(E), settings_(settings) {
  K_.validate();
  settings_.validate();
  stride_ = settings_.stride_px;
  while ((static_cast<double>((K_.width + stride_ - 1) / stride_) * ((K_.height + stride_ - 1) / stride_)) >
         settings_.max_points) {
    ++stride_;
  }
  samples_.resize(static_cast<size_t>((K_.width + stride_ - 1) / stride_) * ((K_.height + stride_ - 1) / stride_));
}

int DepthOdometry::accumulate(const ImageView& depth1, const PixelRect& exclude1, const Vec3& t, double gate_m,
                              Mat3& H, Vec3& g, double& sq) const {
  const DepthOdometrySettings& s = settings_;
  const perception::FloatDepthRange range(s.min_depth_m, s.max_depth_m);
  H.setZero();
  g.setZero();
  sq = 0.0;
  int n = 0;
  const double ifx = 1.0 / K_.fx, ify = 1.0 / K_.fy;
  for (int i = 0; i < n_samples_; ++i) {
    const Sample& smp = samples_[static_cast<size_t>(i)];
    const Vec3 P1 = smp.p.cast<double>() + t;
    if (!(P1.z() >= s.min_depth_m)) continue;
    const double u = K_.fx * P1.x() / P1.z() + K_.cx;
    const double v = K_.fy * P1.y() / P1.z() + K_.cy;
    if (!(u > -0.5 && v > -0.5 && u < K_.width - 0.5 && v < K_.height - 0.5)) continue;
    const int x = static_cast<int>(u + 0.5), y = static_cast<int>(v + 0.5);
    if (inside(exclude1, x, y)) continue;
    const float z1f = depth1.row(y)[x];
    if (!range(z1f)) continue;
    const double z1 = z1f;
    const Vec3 Q1((x - K_.cx) * z1 * ifx, (y - K_.cy) * z1 * ify, z1);
    const Vec3 nrm = smp.n.cast<double>();
    const double r = nrm.dot(P1 - Q1);
    const double s1 = s.noise_floor_m + s.noise_coeff * z1 * z1;
    const double var = static_cast<double>(smp.var0) + s1 * s1;
    const double sigma = std::sqrt(var);
    const double ar = std::abs(r);
    if (ar > std::max(s.gate_sigma * sigma, gate_m)) continue;
    const double a = ar / sigma;
    const double w = (a <= s.huber_k ? 1.0 : s.huber_k / a) / var;
    H.noalias() += (w * nrm) * nrm.transpose();
    g.noalias() += (w * r) * nrm;
    sq += r * r;
    ++n;
  }
  return n;
}

const DepthOdometryResult& DepthOdometry::estimate(const ImageView& depth0, const Quat& q_TB0_in,
                                                   const ImageView& depth1, const Quat& q_TB1_in,
                                                   const Vec3& delta_p_T_guess, const PixelRect& exclude0,
                                                   const PixelRect& exclude1) {
  const auto t_start = std::chrono::steady_clock::now();
  const DepthOdometrySettings& s = settings_;
  DepthOdometryResult& res = result_;
  res = DepthOdometryResult();
  auto finish = [&]() -> const DepthOdometryResult& {
    res.time_us = std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t_start).count();
    return res;
  };
  const bool sizes_ok = depth0.data != nullptr && depth1.data != nullptr && depth0.height == K_.height &&
                        depth0.width == K_.width && depth1.height == K_.height && depth1.width == K_.width;
  const bool finite = q_TB0_in.coeffs().allFinite() && q_TB1_in.coeffs().allFinite() && delta_p_T_guess.allFinite() &&
                      q_TB0_in.norm() > 1e-9 && q_TB1_in.norm() > 1e-9;
  if (!sizes_ok || !finite) return finish();

  const Quat q_TB0 = q_TB0_in.normalized(), q_TB1 = q_TB1_in.normalized();
  const Mat3 R_TB0 = q_TB0.toRotationMatrix(), R_TB1 = q_TB1.toRotationMatrix();
  const Mat3 R_BC = E_.q_BC.normalized().toRotationMatrix();
  const Mat3 R_TC0 = R_TB0 * R_BC, R_TC1 = R_TB1 * R_BC;
  const Mat3 R_10 = R_TC1.transpose() * R_TC0;
  const Eigen::Matrix3f R_10f = R_10.cast<float>();
  /// c_1 − c_0 = Δp + (R_TB1 − R_TB0) t_BC (lever arm of the camera).
  const Vec3 lever = (R_TB1 - R_TB0) * E_.t_BC;

  // Frame-0 samples: back-projection, normal from the neighbours, rotated into C1's axes.
  const perception::FloatDepthRange range(s.min_depth_m, s.max_depth_m);
  const int W = K_.width, Hh = K_.height, st = s.normal_step_px;
  const double ifx = 1.0 / K_.fx, ify = 1.0 / K_.fy;
  auto bp = [&](int x, int y, double z) { return Vec3((x - K_.cx) * z * ifx, (y - K_.cy) * z * ify, z); };
  int ns = 0;
  const int off = stride_ / 2;
  for (int y = off; y < Hh; y += stride_) {
    const float* row = depth0.row(y);
    for (int x = off; x < W; x += stride_) {
      const float zf = row[x];
      if (!range(zf) || inside(exclude0, x, y)) continue;
      const double z = zf;
      const double jump = s.max_depth_jump * z;
      auto ok = [&](int xx, int yy, double& zn) {
        if (xx < 0 || yy < 0 || xx >= W || yy >= Hh) return false;
        const float v = depth0.row(yy)[xx];
        if (!range(v)) return false;
        zn = v;
        return std::abs(zn - z) <= jump;
      };
      double zxp = 0, zxm = 0, zyp = 0, zym = 0;
      const bool xp = ok(x + st, y, zxp), xm = ok(x - st, y, zxm), yp = ok(x, y + st, zyp), ym = ok(x, y - st, zym);
      if (!(xp || xm) || !(yp || ym)) continue;
      const Vec3 P = bp(x, y, z);
      const Vec3 dx = xp && xm ? Vec3(bp(x + st, y, zxp) - bp(x - st, y, zxm))
                               : (xp ? Vec3(bp(x + st, y, zxp) - P) : Vec3(P - bp(x - st, y, zxm)));
      const Vec3 dy = yp && ym ? Vec3(bp(x, y + st, zyp) - bp(x, y - st, zym))
                               : (yp ? Vec3(bp(x, y + st, zyp) - P) : Vec3(P - bp(x, y - st, zym)));
      Vec3 n = dx.cross(dy);
      const double nn = n.norm();
      if (!(nn > 0.0)) continue;
      n /= nn;
      double c = n.dot(P) / P.norm();
      if (c > 0.0) {
        n = -n;
        c = -c;
      }
      if (-c < s.min_incidence) continue;
      const double s0 = s.noise_floor_m + s.noise_coeff * z * z;
      Sample& smp = samples_[static_cast<size_t>(ns++)];
      smp.p = R_10f * P.cast<float>();
      smp.n = R_10f * n.cast<float>();
      smp.var0 = static_cast<float>(s0 * s0);
    }
  }
  n_samples_ = ns;
  res.n_samples = ns;

  // Gauss–Newton on t (C1) with the prior t ~ N(t_guess, prior² I).
  const Vec3 t_guess = -R_TC1.transpose() * (delta_p_T_guess + lever);
  const double lp = 1.0 / (s.prior_std_m * s.prior_std_m);
  Vec3 t = t_guess;
  Mat3 H;
  Vec3 g;
  double sq = 0.0;
  double gate = s.initial_gate_m;
  int n_in = 0;
  for (int it = 0; it < s.max_iterations; ++it) {
    n_in = accumulate(depth1, exclude1, t, gate, H, g, sq);
    res.iterations = it + 1;
    gate *= 0.5;
    if (n_in < s.min_inliers) break;
    const Mat3 A = H + lp * Mat3::Identity();
    const Vec3 b = g + lp * (t - t_guess);
    const Vec3 step = -A.ldlt().solve(b);
    if (!step.allFinite()) break;
    t += step;
    if (step.norm() < s.convergence_m && it >= 2) break;
  }
  n_in = accumulate(depth1, exclude1, t, gate, H, g, sq);
  res.n_inliers = n_in;
  if (n_in < s.min_inliers || !t.allFinite()) {
    res.status = DepthOdometryStatus::kTooFewPoints;
    res.delta_p_T = delta_p_T_guess;
    res.delta_c_T = delta_p_T_guess + lever;
    res.covariance_T = (s.prior_std_m * s.prior_std_m) * Mat3::Identity();
    return finish();
  }
  res.rms_residual_m = std::sqrt(sq / n_in);
  res.delta_c_T = -R_TC1 * t;
  res.delta_p_T = res.delta_c_T - lever;
  Mat3 info = R_TC1 * H * R_TC1.transpose();
  info = 0.5 * (info + info.transpose());
  res.information_T = info;
  Mat3 cov = R_TC1 * (H + lp * Mat3::Identity()).inverse() * R_TC1.transpose();
  res.covariance_T = 0.5 * (cov + cov.transpose());
  Eigen::SelfAdjointEigenSolver<Mat3> es;
  es.computeDirect(info, Eigen::EigenvaluesOnly);
  res.information_eigenvalues = es.eigenvalues();
  res.status = res.information_eigenvalues(0) >= s.min_information ? DepthOdometryStatus::kOk
                                                                     : DepthOdometryStatus::kDegenerate;
  return finish();
}

}  // namespace estimation
}  // namespace nova
