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

/// Eigenvalues of Lambda are only known to about eps * lambda_max: an exactly rank-deficient Lambda (a lone plane)
/// gives +-1e-16 lambda_max. Below this fraction of lambda_max a direction is unobserved, whatever min_information.
constexpr double kUnobservedRel = 1e-12;
/// Two normals of one plane (from float depths) have |cos| within ~1e-10 of 1 (measured on rendered planes), edges
/// 1e-8 and more: a normal_consistency closer to 1 than this would keep or drop a plane sample by rounding.
constexpr double kParallelCosSlack = 1e-9;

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
  require(std::isfinite(normal_consistency) && normal_consistency >= 0.0 && normal_consistency <= 1.0,
          "normal_consistency", "must be in [0, 1]");
  require(std::isfinite(probe_m) && probe_m >= 0.0 && probe_m <= 10.0, "probe_m", "must be in [0, 10] m");
  require(std::isfinite(max_guess_retained) && max_guess_retained >= 0.0 && max_guess_retained <= 1.0,
          "max_guess_retained", "must be in [0, 1]");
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
  cw_ = K_.width / stride_;
  ch_ = K_.height / stride_;
  step_ = 1;
  while (static_cast<double>((cw_ + step_ - 1) / step_) * ((ch_ + step_ - 1) / step_) > settings_.max_points) ++step_;
  if (cw_ < 3 || ch_ < 3) throw std::invalid_argument("DepthOdometry: the image is too small for stride_px");
  coarse0_.assign(static_cast<size_t>(cw_) * ch_, 0.0f);
  coarse1_.assign(static_cast<size_t>(cw_) * ch_, 0.0f);
  samples_.resize(static_cast<size_t>(cw_) * ch_);
  row_value_.assign(static_cast<size_t>(cw_) * stride_, 0.0f);
  row_count_.assign(static_cast<size_t>(cw_) * stride_, 0.0f);
}

void DepthOdometry::downsample(const ImageView& depth, std::vector<float>& out) {
  const perception::FloatDepthRange range(settings_.min_depth_m, settings_.max_depth_m);
  const int b = stride_, n = cw_ * stride_;
  const int need = (3 * b * b + 3) / 4;  // at least 3/4 of the block valid
  float* rv = row_value_.data();
  float* rc = row_count_.data();
  for (int cy = 0; cy < ch_; ++cy) {
    std::fill(row_value_.begin(), row_value_.end(), 0.0f);
    std::fill(row_count_.begin(), row_count_.end(), 0.0f);
    for (int yy = 0; yy < b; ++yy) {
      const float* row = depth.row(cy * b + yy);
      for (int x = 0; x < n; ++x) {
        // Branch-free so that it vectorises: GCC if-converts the two selects written this way (a shared
        // `bool ok` or the value's select first leaves a branch in the loop; check with -fopt-info-vec).
        const float d = row[x];
        const float c = range(d) ? 1.0f : 0.0f;
        const float v = range(d) ? d : 0.0f;
        rv[x] += v;
        rc[x] += c;
      }
    }
    float* o = out.data() + static_cast<size_t>(cy) * cw_;
    for (int cx = 0; cx < cw_; ++cx) {
      float sm = 0.0f, c = 0.0f;
      for (int xx = 0; xx < b; ++xx) {
        sm += rv[cx * b + xx];
        c += rc[cx * b + xx];
      }
      o[cx] = c >= static_cast<float>(need) ? sm / c : 0.0f;
    }
  }
}

int DepthOdometry::accumulate(const PixelRect& exclude1, const Vec3& t, double gate_m, Mat3& H, Vec3& g,
                              double& sq) const {
  const DepthOdometrySettings& s = settings_;
  H.setZero();
  g.setZero();
  sq = 0.0;
  int n = 0;
  const double b = stride_, half = 0.5 * (stride_ - 1);
  for (int i = 0; i < n_samples_; ++i) {
    const Sample& smp = samples_[static_cast<size_t>(i)];
    const Vec3 P1 = smp.p.cast<double>() + t;
    if (!(P1.z() >= s.min_depth_m)) continue;
    const double u = K_.fx * P1.x() / P1.z() + K_.cx;
    const double v = K_.fy * P1.y() / P1.z() + K_.cy;
    if (inside(exclude1, static_cast<int>(std::floor(u + 0.5)), static_cast<int>(std::floor(v + 0.5)))) continue;
    // Coarse-grid coordinates: block (cx, cy) is centred on pixel (cx b + half, cy b + half).
    const double gu = (u - half) / b, gv = (v - half) / b;
    if (!(gu >= 0.0 && gv >= 0.0 && gu < cw_ - 1 && gv < ch_ - 1)) continue;
    const int x = static_cast<int>(gu), y = static_cast<int>(gv);
    const float* r0 = coarse1_.data() + static_cast<size_t>(y) * cw_;
    const float* r1 = r0 + cw_;
    const float a00 = r0[x], a01 = r0[x + 1], a10 = r1[x], a11 = r1[x + 1];
    if (!(a00 > 0.0f && a01 > 0.0f && a10 > 0.0f && a11 > 0.0f)) continue;
    const float lo = std::min(std::min(a00, a01), std::min(a10, a11));
    const float hi = std::max(std::max(a00, a01), std::max(a10, a11));
    if (hi - lo > s.max_depth_jump * lo) continue;
    const double fx = gu - x, fy = gv - y;
    const double z1 = (1.0 - fy) * ((1.0 - fx) * a00 + fx * a01) + fy * ((1.0 - fx) * a10 + fx * a11);
    // Q1 on the same ray as P1 (bilinear depth at the continuous pixel): P1 − Q1 = (P1_z − z1) P1 / P1_z, so no
    // tangential offset leaks into the residual through an imperfect normal.
    const Vec3 nrm = smp.n.cast<double>();
    const double c = nrm.dot(P1) / P1.z();
    const double r = c * (P1.z() - z1);
    const double s1 = s.noise_floor_m + s.noise_coeff * z1 * z1;
    const double var = c * c * (static_cast<double>(smp.var0) + s1 * s1 * block_var_);  // depth noise through c
    const double r2 = r * r;
    if (r2 > s.gate_sigma * s.gate_sigma * var && r2 > gate_m * gate_m) continue;
    const double a2 = r2 / var;
    const double w = (a2 <= s.huber_k * s.huber_k ? 1.0 : s.huber_k / std::sqrt(a2)) / var;
    H.noalias() += (w * nrm) * nrm.transpose();
    g.noalias() += (w * r) * nrm;
    sq += r2;
    ++n;
  }
  return n;
}

const DepthOdometryResult& DepthOdometry::estimate(const ImageView& depth0, const Quat& q_TB0_in,
                                                   const ImageView& depth1, const Quat& q_TB1_in,
                                                   const Vec3& delta_p_T_guess, const PixelRect& exclude0,
                                                   const PixelRect& exclude1) {
  return run(&depth0, q_TB0_in, depth1, q_TB1_in, delta_p_T_guess, exclude0, exclude1);
}

const DepthOdometryResult& DepthOdometry::estimate_next(const ImageView& depth1, const Quat& q_TB0,
                                                        const Quat& q_TB1, const Vec3& delta_p_T_guess,
                                                        const PixelRect& exclude0, const PixelRect& exclude1) {
  return run(nullptr, q_TB0, depth1, q_TB1, delta_p_T_guess, exclude0, exclude1);
}

bool DepthOdometry::set_last(const ImageView& depth) {
  if (depth.data == nullptr || depth.height != K_.height || depth.width != K_.width) return false;
  downsample(depth, coarse0_);
  has_last_ = true;
  return true;
}

int DepthOdometry::collect_samples(const Mat3& R_10, const PixelRect& exclude0) {
  // Frame-0 samples are the valid blocks, with normals from the blocks at ± normal_step_px blocks (averaging b²
  // pixels divides the stereo noise by b: normals stay usable at range).
  const DepthOdometrySettings& s = settings_;
  const Eigen::Matrix3f R_10f = R_10.cast<float>();
  block_var_ = 1.0 / (static_cast<double>(stride_) * stride_);
  const int st = s.normal_step_px;
  const double b = stride_, half = 0.5 * (stride_ - 1);
  const double ifx = 1.0 / K_.fx, ify = 1.0 / K_.fy;
  auto bp = [&](int cx, int cy, double z) {
    return Vec3((cx * b + half - K_.cx) * z * ifx, (cy * b + half - K_.cy) * z * ify, z);
  };
  auto at = [&](int cx, int cy) { return coarse0_[static_cast<size_t>(cy) * cw_ + cx]; };
  int ns = 0;
  const int off = step_ / 2;
  for (int cy = off; cy < ch_; cy += step_) {
    for (int cx = off; cx < cw_; cx += step_) {
      const double z = at(cx, cy);
      if (!(z > 0.0)) continue;
      const int px = static_cast<int>(cx * b + half + 0.5), py = static_cast<int>(cy * b + half + 0.5);
      if (inside(exclude0, px, py)) continue;
      const double jump = s.max_depth_jump * z;
      auto ok = [&](int xx, int yy, double& zn) {
        if (xx < 0 || yy < 0 || xx >= cw_ || yy >= ch_) return false;
        zn = at(xx, yy);
        return zn > 0.0 && std::abs(zn - z) <= jump * (std::abs(xx - cx) + std::abs(yy - cy));
      };
      const Vec3 P = bp(cx, cy, z);
      // Tangent along x (then y): central difference at ± st blocks, else one-sided, else the same at ± 1 block
      // (thin structures: a post a few blocks wide).
      auto tangent = [&](int ex, int ey, Vec3& d, int k0) {
        for (int k = k0; k >= 1; k = (k == 1 ? 0 : 1)) {
          double zp = 0, zm = 0;
          const bool pp = ok(cx + k * ex, cy + k * ey, zp), mm = ok(cx - k * ex, cy - k * ey, zm);
          if (pp && mm) {
            d = bp(cx + k * ex, cy + k * ey, zp) - bp(cx - k * ex, cy - k * ey, zm);
            return true;
          }
          if (pp || mm) {
            d = pp ? Vec3(bp(cx + k * ex, cy + k * ey, zp) - P) : Vec3(P - bp(cx - k * ex, cy - k * ey, zm));
            return true;
          }
        }
        return false;
      };
      Vec3 dx, dy;
      if (!tangent(1, 0, dx, st) || !tangent(0, 1, dy, st)) continue;
      Vec3 n = dx.cross(dy);
      const double nn = n.norm();
      if (!(nn > 0.0)) continue;
      n /= nn;
      if (st > 1 && s.normal_consistency > 0.0) {
        // The same normal at ± 1 block: on a surface both scales agree; across an edge, on a thin trunk or in
        // far noise they do not, and a poor normal attenuates the estimate toward the guess.
        Vec3 dx1, dy1;
        if (tangent(1, 0, dx1, 1) && tangent(0, 1, dy1, 1)) {
          const Vec3 n1 = dx1.cross(dy1);
          const double n1n = n1.norm();
          const double min_cos = std::min(s.normal_consistency, 1.0 - kParallelCosSlack);
          if (!(n1n > 0.0) || std::abs(n.dot(n1)) < min_cos * n1n) continue;
        }
      }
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
      smp.var0 = static_cast<float>(s0 * s0 * block_var_);
    }
  }
  return ns;
}

Vec3 DepthOdometry::gauss_newton(const PixelRect& exclude1, const Vec3& t_guess, double lp, Mat3& H, Vec3& g,
                                 double& sq, int& iterations, double& gate) const {
  const DepthOdometrySettings& s = settings_;
  Vec3 t = t_guess;
  gate = s.initial_gate_m;
  for (int it = 0; it < s.max_iterations; ++it) {
    const int n_in = accumulate(exclude1, t, gate, H, g, sq);
    iterations = it + 1;
    gate *= 0.5;
    if (n_in < s.min_inliers) break;
    const Mat3 A = H + lp * Mat3::Identity();
    const Vec3 rhs = g + lp * (t - t_guess);
    const Vec3 step = -A.ldlt().solve(rhs);
    if (!step.allFinite()) break;
    t += step;
    if (step.norm() < s.convergence_m && it >= 2) break;
  }
  return t;
}

void DepthOdometry::report_estimate(const Mat3& R_TC1, const Vec3& lever, const Vec3& t, const Mat3& H, double lp,
                                    double sq, int n_in) {
  const DepthOdometrySettings& s = settings_;
  DepthOdometryResult& res = result_;
  res.rms_residual_m = std::sqrt(sq / n_in);
  res.delta_c_T = -R_TC1 * t;
  res.delta_p_T = res.delta_c_T - lever;
  Mat3 info = R_TC1 * H * R_TC1.transpose();
  info = 0.5 * (info + info.transpose());
  res.information_T = info;
  Mat3 cov = R_TC1 * (H + lp * Mat3::Identity()).inverse() * R_TC1.transpose();
  res.covariance_T = 0.5 * (cov + cov.transpose());
  Eigen::SelfAdjointEigenSolver<Mat3> es;
  es.compute(info, Eigen::EigenvaluesOnly);  // a rank-deficient Λ gives small eigenvalues of either sign
  res.information_eigenvalues = es.eigenvalues();
  const Vec3& lam = res.information_eigenvalues;
  res.status = lam(0) >= s.min_information && lam(0) > kUnobservedRel * lam(2) ? DepthOdometryStatus::kOk
                                                                                : DepthOdometryStatus::kDegenerate;
}

const DepthOdometryResult& DepthOdometry::run(const ImageView* depth0_or_last, const Quat& q_TB0_in,
                                              const ImageView& depth1, const Quat& q_TB1_in,
                                              const Vec3& delta_p_T_guess, const PixelRect& exclude0,
                                              const PixelRect& exclude1) {
  const auto t_start = std::chrono::steady_clock::now();
  const DepthOdometrySettings& s = settings_;
  DepthOdometryResult& res = result_;
  res = DepthOdometryResult();
  bool swap_on_finish = false;
  auto finish = [&]() -> const DepthOdometryResult& {
    if (swap_on_finish) {
      coarse0_.swap(coarse1_);
      has_last_ = true;
    }
    res.time_us = std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t_start).count();
    return res;
  };
  const bool have0 = depth0_or_last != nullptr ? (depth0_or_last->data != nullptr &&
                                                  depth0_or_last->height == K_.height &&
                                                  depth0_or_last->width == K_.width)
                                               : has_last_;
  const bool sizes_ok = have0 && depth1.data != nullptr && depth1.height == K_.height && depth1.width == K_.width;
  const bool finite = q_TB0_in.coeffs().allFinite() && q_TB1_in.coeffs().allFinite() && delta_p_T_guess.allFinite() &&
                      q_TB0_in.norm() > 1e-9 && q_TB1_in.norm() > 1e-9;
  if (!sizes_ok || !finite) {
    if (depth1.data != nullptr && depth1.height == K_.height && depth1.width == K_.width) {
      downsample(depth1, coarse0_);  // the next estimate_next starts from this frame
      has_last_ = true;
    }
    return finish();
  }

  const Quat q_TB0 = q_TB0_in.normalized(), q_TB1 = q_TB1_in.normalized();
  const Mat3 R_TB0 = q_TB0.toRotationMatrix(), R_TB1 = q_TB1.toRotationMatrix();
  const Mat3 R_BC = E_.q_BC.normalized().toRotationMatrix();
  const Mat3 R_TC0 = R_TB0 * R_BC, R_TC1 = R_TB1 * R_BC;
  const Mat3 R_10 = R_TC1.transpose() * R_TC0;
  /// c_1 − c_0 = Δp + (R_TB1 − R_TB0) t_BC (lever arm of the camera).
  const Vec3 lever = (R_TB1 - R_TB0) * E_.t_BC;

  // Block averages of both frames; frame-0 samples are the valid blocks, with normals from the blocks at
  // ± normal_step_px blocks (averaging b² pixels divides the stereo noise by b: normals stay usable at range).
  if (depth0_or_last != nullptr) downsample(*depth0_or_last, coarse0_);  // else coarse0_ holds the last frame 1
  downsample(depth1, coarse1_);
  swap_on_finish = true;
  n_samples_ = collect_samples(R_10, exclude0);
  res.n_samples = n_samples_;

  // Gauss–Newton on t (C1) with the prior t ~ N(t_guess, prior² I).
  const Vec3 t_guess = -R_TC1.transpose() * (delta_p_T_guess + lever);
  const double lp = 1.0 / (s.prior_std_m * s.prior_std_m);
  Mat3 H;
  Vec3 g;
  double sq = 0.0;
  double gate = 0.0;
  const Vec3 t = gauss_newton(exclude1, t_guess, lp, H, g, sq, res.iterations, gate);
  const int n_in = accumulate(exclude1, t, gate, H, g, sq);
  res.n_inliers = n_in;
  if (n_in < s.min_inliers || !t.allFinite()) {
    res.status = DepthOdometryStatus::kTooFewPoints;
    res.delta_p_T = delta_p_T_guess;
    res.delta_c_T = delta_p_T_guess + lever;
    res.covariance_T = (s.prior_std_m * s.prior_std_m) * Mat3::Identity();
    return finish();
  }
  const Mat3 H_used = s.probe_m > 0.0 ? probed_information(exclude1, t_guess, t, H, lp) : H;
  report_estimate(R_TC1, lever, t, H_used, lp, sq, n_in);
  return finish();
}

Mat3 DepthOdometry::probed_information(const PixelRect& exclude1, const Vec3& t_guess, const Vec3& t, const Mat3& H,
                                       double lp) {
  const DepthOdometrySettings& s = settings_;
  DepthOdometryResult& res = result_;
  Eigen::SelfAdjointEigenSolver<Mat3> es(0.5 * (H + H.transpose()));
  const Mat3 U = es.eigenvectors();  // columns, ascending eigenvalues
  const Vec3 lam = es.eigenvalues();
  // Both weakest directions at once: the eigen-directions of H decouple to first order.
  const Vec3 offset = s.probe_m * (U.col(0) + U.col(1));
  Mat3 H_p;
  Vec3 g_p;
  double sq_p = 0.0, gate_p = 0.0;
  int it_p = 0;
  const Vec3 t_p = gauss_newton(exclude1, t_guess + offset, lp, H_p, g_p, sq_p, it_p, gate_p);
  Mat3 out = H;
  if (!t_p.allFinite()) return out;
  for (int k = 0; k < 2; ++k) {
    const double kept = U.col(k).dot(t_p - t) / s.probe_m;
    res.guess_retained(k) = kept;
    if (kept > s.max_guess_retained) {
      out -= std::max(0.0, lam(k)) * U.col(k) * U.col(k).transpose();
      ++res.probe_removed;
    }
  }
  return out;
}

}  // namespace estimation
}  // namespace nova
