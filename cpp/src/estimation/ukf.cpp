#include "nova/estimation/ukf.hpp"

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

namespace nova {
namespace estimation {

namespace {

constexpr int kMaxSubsteps = 64;
/// Times closer than this (s) are the same instant: no zero-length propagation, no rounding-order surprises.
constexpr double kTimeEps = 1e-9;
/// ω_B noise is applied over at least this long (s), so that a short partial step never leaves ω_B = w − b_g
/// perfectly correlated with b_g (a singular covariance).
constexpr double kMinOmegaNoiseInterval = 1e-3;

bool finite3(const Vec3& v) { return v.allFinite(); }

/// exp of a rotation vector: 4th-order series below 1e-2 rad (error < 1e-14), geometry::exp above.
inline Quat exp_fast(const Vec3& r) {
  const double t2 = r.squaredNorm();
  if (t2 > 1e-4) return geometry::exp(r);
  const double w = 1.0 - t2 / 8.0 + t2 * t2 / 384.0;
  const double k = 0.5 - t2 / 48.0 + t2 * t2 / 3840.0;
  return Quat(w, k * r.x(), k * r.y(), k * r.z());
}

void require(bool ok, const std::string& what) {
  if (!ok) throw std::invalid_argument("UkfSettings." + what);
}

void require_positive(const Vec3& v, const char* name) {
  require(v.allFinite() && (v.array() > 0.0).all(), std::string(name) + " must be finite and > 0 on every axis");
}

void require_positive(double v, const char* name) {
  require(std::isfinite(v) && v > 0.0, std::string(name) + " must be finite and > 0, got " + std::to_string(v));
}

}  // namespace

const char* to_string(UkfStatus status) {
  switch (status) {
    case UkfStatus::kApplied: return "applied";
    case UkfStatus::kReinitialized: return "reinitialized: stale filter, far measurement";
    case UkfStatus::kGated: return "gated: chi-square innovation test failed";
    case UkfStatus::kDroppedTooOld: return "dropped: older than the delay buffer";
    case UkfStatus::kRejectedNonFinite: return "rejected: non-finite time or value";
    case UkfStatus::kRejectedTimeBackwards: return "rejected: time not after the filter time";
    case UkfStatus::kRejectedFuture: return "rejected: measurement ahead of the filter time by more than max_lead_s";
    case UkfStatus::kRejectedInvalid:
      return "rejected: value outside the physical limits, zero quaternion or covariance not symmetric positive "
             "definite";
    case UkfStatus::kRejectedTimeJump: return "rejected: IMU gap longer than max_imu_gap_s; re-initialize";
    case UkfStatus::kNotInitialized: return "rejected: filter not initialized";
  }
  return "unknown";
}

void UkfSettings::validate() const {
  require_positive(accel_noise, "accel_noise");
  require_positive(gyro_noise, "gyro_noise");
  require_positive(accel_bias_noise, "accel_bias_noise");
  require_positive(gyro_bias_noise, "gyro_bias_noise");
  require_positive(vision_noise, "vision_noise");
  require(std::isfinite(vision_depth_noise_coeff) && vision_depth_noise_coeff >= 0.0,
          "vision_depth_noise_coeff must be finite and >= 0");
  require(std::isfinite(vision_bearing_noise) && vision_bearing_noise >= 0.0,
          "vision_bearing_noise must be finite and >= 0");
  require_positive(vision_noise_floor, "vision_noise_floor");
  require_positive(attitude_noise, "attitude_noise");
  require(gate_probability > 0.0 && gate_probability < 1.0, "gate_probability must lie in (0, 1)");
  require_positive(stale_after_s, "stale_after_s");
  require(std::isfinite(delay_buffer_s) && delay_buffer_s >= 0.0 && delay_buffer_s <= 10.0,
          "delay_buffer_s must lie in [0, 10] s");
  require(buffer_capacity >= 0 && buffer_capacity <= 100000, "buffer_capacity must lie in [0, 100000]");
  require(std::isfinite(max_lead_s) && max_lead_s >= 0.0, "max_lead_s must be finite and >= 0");
  require_positive(max_step_s, "max_step_s");
  require(std::isfinite(max_imu_gap_s) && max_imu_gap_s > 0.0 && max_imu_gap_s <= 60.0,
          "max_imu_gap_s must lie in (0, 60] s");
  require_positive(gravity, "gravity");
  require_positive(init_position_std, "init_position_std");
  require_positive(init_velocity_std, "init_velocity_std");
  require_positive(init_attitude_std, "init_attitude_std");
  require_positive(init_omega_std, "init_omega_std");
  require_positive(init_accel_bias_std, "init_accel_bias_std");
  require_positive(init_gyro_bias_std, "init_gyro_bias_std");
  require(vision_noise_model == VisionNoiseModel::kConstant || vision_noise_model == VisionNoiseModel::kRange,
          "vision_noise_model must be constant or range");
}

Ukf::Ukf(const UkfSettings& settings)
    : settings_((settings.validate(), settings)),
      weights_(settings.alpha, settings.beta, settings.kappa),
      gate_(chi2_quantile_3dof(settings.gate_probability)),
      last_nis_(std::numeric_limits<double>::quiet_NaN()) {
  capacity_ = settings_.buffer_capacity > 0
                  ? settings_.buffer_capacity
                  : std::max(16, static_cast<int>(std::ceil(settings_.delay_buffer_s * 400.0)) + 16);
  buffer_.resize(static_cast<std::size_t>(capacity_));
  Q_rate_.setZero();
  for (int i = 0; i < 3; ++i) {
    Q_rate_(UkfState::kV + i, UkfState::kV + i) = settings_.accel_noise[i] * settings_.accel_noise[i];
    Q_rate_(UkfState::kTheta + i, UkfState::kTheta + i) = settings_.gyro_noise[i] * settings_.gyro_noise[i];
    Q_rate_(UkfState::kOmega + i, UkfState::kOmega + i) = settings_.gyro_noise[i] * settings_.gyro_noise[i];
    Q_rate_(UkfState::kAccelBias + i, UkfState::kAccelBias + i) =
        settings_.accel_bias_noise[i] * settings_.accel_bias_noise[i];
    Q_rate_(UkfState::kGyroBias + i, UkfState::kGyroBias + i) =
        settings_.gyro_bias_noise[i] * settings_.gyro_bias_noise[i];
  }
}

void Ukf::initialize(double t, const UkfState& x0) {
  Covariance P = Covariance::Zero();
  const auto set = [&P](int k, double s) { P.block<3, 3>(k, k) = s * s * Mat3::Identity(); };
  set(UkfState::kP, settings_.init_position_std);
  set(UkfState::kV, settings_.init_velocity_std);
  set(UkfState::kTheta, settings_.init_attitude_std);
  set(UkfState::kOmega, settings_.init_omega_std);
  set(UkfState::kAccelBias, settings_.init_accel_bias_std);
  set(UkfState::kGyroBias, settings_.init_gyro_bias_std);
  initialize(t, x0, P);
}

void Ukf::initialize(double t, const UkfState& x0_in, const Covariance& P0) {
  if (!std::isfinite(t) || std::abs(t) > UkfLimits::kMaxTime) {
    throw std::invalid_argument("initialize: time t must be finite with |t| <= 1e10 s, got " + std::to_string(t));
  }
  UkfState x0 = x0_in;
  if (!x0.q_TB.coeffs().allFinite() || x0.q_TB.norm() < 1e-6) {
    throw std::invalid_argument("initialize: q_TB must be a finite, non-zero quaternion");
  }
  x0.q_TB.normalize();
  if (!x0.valid()) throw std::invalid_argument("initialize: the state holds a non-finite value");
  if (x0.p_T.cwiseAbs().maxCoeff() > UkfLimits::kMaxPosition || x0.v_T.cwiseAbs().maxCoeff() > UkfLimits::kMaxVelocity ||
      x0.omega_B.cwiseAbs().maxCoeff() > UkfLimits::kMaxGyro || x0.gyro_bias.cwiseAbs().maxCoeff() > UkfLimits::kMaxGyro ||
      x0.accel_bias.cwiseAbs().maxCoeff() > UkfLimits::kMaxAccel) {
    throw std::invalid_argument("initialize: state outside the physical limits (|p_T| <= 1e4 m, |v_T| <= 1e3 m/s, "
                                "|omega_B|, |gyro_bias| <= 1e2 rad/s, |accel_bias| <= 1e3 m/s^2)");
  }
  if (P0.diagonal().maxCoeff() > UkfLimits::kMaxVariance) {
    throw std::invalid_argument("initialize: covariance diagonal exceeds 1e8");
  }
  if (!P0.allFinite()) throw std::invalid_argument("initialize: covariance holds a non-finite value");
  if ((P0 - P0.transpose()).cwiseAbs().maxCoeff() > 1e-9 * std::max(1.0, P0.cwiseAbs().maxCoeff())) {
    throw std::invalid_argument("initialize: covariance must be symmetric");
  }
  Eigen::LLT<Covariance> llt(P0);
  if (llt.info() != Eigen::Success) throw std::invalid_argument("initialize: covariance must be positive definite");
  cur_ = Snapshot{};
  cur_.x = x0;
  cur_.P = 0.5 * (P0 + P0.transpose());
  cur_.t = t;
  cur_.last_vision_t = t;
  initialized_ = true;
  head_ = 0;
  size_ = 0;
  scratch_.kind = EventKind::kInit;
  scratch_.t = t;
  scratch_.post = cur_;
  push_event(scratch_);
}

bool Ukf::stale() const { return initialized_ && cur_.t - cur_.last_vision_t > settings_.stale_after_s; }

void Ukf::push_event(const Event& ev) {
  if (size_ == capacity_) {
    head_ = (head_ + 1) % capacity_;
    --size_;
  }
  at(size_) = ev;
  ++size_;
}

void Ukf::cholesky(Snapshot& s) {
  Eigen::LLT<Covariance> llt(s.P);
  if (llt.info() != Eigen::Success) {
    // Regularise: symmetrise and add a growing diagonal load until the factorisation succeeds.
    ++counters_.covariance_repairs;
    s.P = 0.5 * (s.P + s.P.transpose());
    double eps = 1e-12 * std::max(1.0, s.P.diagonal().cwiseAbs().maxCoeff());
    for (int k = 0; k < 40; ++k, eps *= 10.0) {
      s.P.diagonal().array() += eps;
      llt.compute(s.P);
      if (llt.info() == Eigen::Success) break;
    }
  }
  L_ = llt.matrixL();
}

void Ukf::predict_step(Snapshot& s, double dt, const Vec3& accel_B, const Vec3& gyro_B) {
  cholesky(s);
  const double gamma = weights_.gamma;
  delta_.col(0).setZero();
  for (int i = 0; i < kDim; ++i) {
    delta_.col(1 + i) = gamma * L_.col(i);
    delta_.col(1 + kDim + i) = -gamma * L_.col(i);
  }
  const Vec3 g_T(0.0, 0.0, -settings_.gravity);
  for (int j = 0; j < kSigma; ++j) {
    const auto d = delta_.col(j);
    const Vec3 dtheta = d.segment<3>(UkfState::kTheta);
    const Quat q = dtheta.squaredNorm() > 0.0 ? (s.x.q_TB * exp_fast(dtheta)).normalized() : s.x.q_TB;
    const Vec3 p = s.x.p_T + d.segment<3>(UkfState::kP);
    const Vec3 v = s.x.v_T + d.segment<3>(UkfState::kV);
    const Vec3 ba = s.x.accel_bias + d.segment<3>(UkfState::kAccelBias);
    const Vec3 bg = s.x.gyro_bias + d.segment<3>(UkfState::kGyroBias);
    UkfState& Y = sigma_x_[j];
    Y.omega_B = gyro_B - bg;
    const Vec3 a_T = q * (accel_B - ba) + g_T;
    Y.p_T = p + v * dt + 0.5 * dt * dt * a_T;
    Y.v_T = v + a_T * dt;
    Y.q_TB = (q * exp_fast(Y.omega_B * dt)).normalized();
    Y.accel_bias = ba;
    Y.gyro_bias = bg;
  }
  // Mean: Euclidean parts by weights, attitude through the tangent at the propagated central point
  // (`q̄ = q_0 ⊗ exp(Σ Wm_j log(q_0⁻¹ q_j))`); deviations `log(q_0⁻¹ q_j) − ē` to first order in ē.
  const auto& wm = weights_.wm;
  UkfState mean;
  mean.p_T.setZero();
  mean.v_T.setZero();
  mean.omega_B.setZero();
  mean.accel_bias.setZero();
  mean.gyro_bias.setZero();
  Vec3 e_mean = Vec3::Zero();
  const Quat q_ref_inv = sigma_x_[0].q_TB.conjugate();
  for (int j = 0; j < kSigma; ++j) {
    const UkfState& Y = sigma_x_[j];
    mean.p_T += wm[j] * Y.p_T;
    mean.v_T += wm[j] * Y.v_T;
    mean.omega_B += wm[j] * Y.omega_B;
    mean.accel_bias += wm[j] * Y.accel_bias;
    mean.gyro_bias += wm[j] * Y.gyro_bias;
    const Vec3 e = geometry::log(q_ref_inv * Y.q_TB);
    delta_.col(j).segment<3>(UkfState::kTheta) = e;
    e_mean += wm[j] * e;
  }
  mean.q_TB = (sigma_x_[0].q_TB * geometry::exp(e_mean)).normalized();
  for (int j = 0; j < kSigma; ++j) {
    const UkfState& Y = sigma_x_[j];
    auto d = delta_.col(j);
    d.segment<3>(UkfState::kP) = Y.p_T - mean.p_T;
    d.segment<3>(UkfState::kV) = Y.v_T - mean.v_T;
    d.segment<3>(UkfState::kTheta) -= e_mean;
    d.segment<3>(UkfState::kOmega) = Y.omega_B - mean.omega_B;
    d.segment<3>(UkfState::kAccelBias) = Y.accel_bias - mean.accel_bias;
    d.segment<3>(UkfState::kGyroBias) = Y.gyro_bias - mean.gyro_bias;
  }
  s.P.noalias() = delta_ * weights_.wc.asDiagonal() * delta_.transpose();
  s.P += dt * Q_rate_;
  s.P.block<3, 3>(UkfState::kOmega, UkfState::kOmega) +=
      (std::max(dt, kMinOmegaNoiseInterval) - dt) * Q_rate_.block<3, 3>(UkfState::kOmega, UkfState::kOmega);
  const double dt2 = dt * dt;
  for (int i = 0; i < 3; ++i) {
    const double q = Q_rate_(UkfState::kV + i, UkfState::kV + i);
    s.P(UkfState::kP + i, UkfState::kP + i) += q * dt2 * dt / 3.0;
    s.P(UkfState::kP + i, UkfState::kV + i) += q * dt2 / 2.0;
    s.P(UkfState::kV + i, UkfState::kP + i) += q * dt2 / 2.0;
  }
  s.P = 0.5 * (s.P + s.P.transpose()).eval();
  s.x = mean;
  s.t += dt;
}

void Ukf::propagate(Snapshot& s, double t, const Vec3& accel_B, const Vec3& gyro_B) {
  const double total = t - s.t;
  if (!(total > kTimeEps)) return;
  const int n = std::min(kMaxSubsteps, std::max(1, static_cast<int>(std::ceil(total / settings_.max_step_s))));
  const double dt = total / n;
  for (int k = 0; k < n; ++k) predict_step(s, dt, accel_B, gyro_B);
  s.t = t;  // exact, without accumulated rounding
}

UkfStatus Ukf::predict(double t, const Vec3& accel_B, const Vec3& gyro_B) {
  if (!initialized_) {
    ++counters_.rejected_other;
    return UkfStatus::kNotInitialized;
  }
  if (!std::isfinite(t) || !finite3(accel_B) || !finite3(gyro_B)) {
    ++counters_.rejected_nonfinite;
    return UkfStatus::kRejectedNonFinite;
  }
  if (!(t > cur_.t + kTimeEps)) {
    ++counters_.rejected_time;
    return UkfStatus::kRejectedTimeBackwards;
  }
  if (t - cur_.t > settings_.max_imu_gap_s) {
    ++counters_.rejected_time;
    return UkfStatus::kRejectedTimeJump;
  }
  if (accel_B.cwiseAbs().maxCoeff() > UkfLimits::kMaxAccel || gyro_B.cwiseAbs().maxCoeff() > UkfLimits::kMaxGyro) {
    ++counters_.rejected_other;
    return UkfStatus::kRejectedInvalid;
  }
  propagate(cur_, t, accel_B, gyro_B);
  cur_.last_accel = accel_B;
  cur_.last_gyro = gyro_B;
  ++counters_.predictions;
  scratch_.kind = EventKind::kImu;
  scratch_.t = t;
  scratch_.a = accel_B;
  scratch_.g = gyro_B;
  scratch_.post = cur_;
  push_event(scratch_);
  return UkfStatus::kApplied;
}

Mat3 Ukf::position_noise(const Vec3& p_T_meas, double range, VisionNoiseModel model) const {
  if (model == VisionNoiseModel::kConstant) return settings_.vision_noise.array().square().matrix().asDiagonal();
  const double floor2 = settings_.vision_noise_floor * settings_.vision_noise_floor;
  const double r = std::abs(range);
  const double s_los = settings_.vision_depth_noise_coeff * r * r;
  const double s_perp = settings_.vision_bearing_noise * r;
  const double n = p_T_meas.norm();
  if (n < 1e-6) return (s_los * s_los + floor2) * Mat3::Identity();
  const Vec3 u = p_T_meas / n;
  const Mat3 uu = u * u.transpose();
  return s_los * s_los * uu + s_perp * s_perp * (Mat3::Identity() - uu) + floor2 * Mat3::Identity();
}

UkfStatus Ukf::update_position(double t_meas, const Vec3& p_T_meas) {
  if (!p_T_meas.allFinite()) {
    ++counters_.rejected_nonfinite;
    return UkfStatus::kRejectedNonFinite;
  }
  if (p_T_meas.cwiseAbs().maxCoeff() > UkfLimits::kMaxPosition) {
    ++counters_.rejected_other;
    return UkfStatus::kRejectedInvalid;
  }
  return update_position(t_meas, p_T_meas,
                         position_noise(p_T_meas, p_T_meas.norm(), settings_.vision_noise_model));
}

UkfStatus Ukf::update_position_range(double t_meas, const Vec3& p_T_meas, double range) {
  if (!p_T_meas.allFinite() || !std::isfinite(range)) {
    ++counters_.rejected_nonfinite;
    return UkfStatus::kRejectedNonFinite;
  }
  if (std::abs(range) > UkfLimits::kMaxPosition || p_T_meas.cwiseAbs().maxCoeff() > UkfLimits::kMaxPosition) {
    ++counters_.rejected_other;
    return UkfStatus::kRejectedInvalid;
  }
  return update_position(t_meas, p_T_meas, position_noise(p_T_meas, range, VisionNoiseModel::kRange));
}

UkfStatus Ukf::update_position(double t_meas, const Vec3& p_T_meas, const Mat3& R_T) {
  if (!std::isfinite(t_meas) || !p_T_meas.allFinite() || !R_T.allFinite()) {
    ++counters_.rejected_nonfinite;
    return UkfStatus::kRejectedNonFinite;
  }
  const bool symmetric =
      (R_T - R_T.transpose()).cwiseAbs().maxCoeff() <= 1e-9 * std::max(1.0, R_T.cwiseAbs().maxCoeff());
  const bool in_range = p_T_meas.cwiseAbs().maxCoeff() <= UkfLimits::kMaxPosition &&
                        R_T.diagonal().maxCoeff() <= UkfLimits::kMaxVariance;
  Eigen::LLT<Mat3> llt(R_T);
  if (!symmetric || !in_range || llt.info() != Eigen::Success) {
    ++counters_.rejected_other;
    return UkfStatus::kRejectedInvalid;
  }
  scratch_.kind = EventKind::kPosition;
  scratch_.t = t_meas;
  scratch_.a = p_T_meas;
  scratch_.R = 0.5 * (R_T + R_T.transpose());
  return measurement(scratch_);
}

UkfStatus Ukf::update_attitude(double t_meas, const Vec4& q_wxyz) {
  if (!std::isfinite(t_meas) || !q_wxyz.allFinite()) {
    ++counters_.rejected_nonfinite;
    return UkfStatus::kRejectedNonFinite;
  }
  if (q_wxyz.norm() < 1e-6) {
    ++counters_.rejected_other;
    return UkfStatus::kRejectedInvalid;
  }
  scratch_.kind = EventKind::kAttitude;
  scratch_.t = t_meas;
  scratch_.q = Quat(q_wxyz[0], q_wxyz[1], q_wxyz[2], q_wxyz[3]).normalized();
  // δθ ≈ 2 δq_vec: the per-component quaternion std doubles on the rotation vector.
  const double s = 2.0 * settings_.attitude_noise;
  scratch_.R = s * s * Mat3::Identity();
  return measurement(scratch_);
}

UkfStatus Ukf::measurement(const Event& ev_in) {
  if (!initialized_) {
    ++counters_.rejected_other;
    return UkfStatus::kNotInitialized;
  }
  if (ev_in.t > cur_.t + settings_.max_lead_s) {
    ++counters_.rejected_time;
    return UkfStatus::kRejectedFuture;
  }
  if (ev_in.t < cur_.t - settings_.delay_buffer_s) {
    ++counters_.dropped_too_old;
    return UkfStatus::kDroppedTooOld;
  }
  const auto count = [this, &ev_in](UkfStatus st) {
    if (st == UkfStatus::kGated) ++counters_.gated;
    if (st == UkfStatus::kReinitialized) ++counters_.reinitializations;
    if (st == UkfStatus::kApplied) {
      if (ev_in.kind == EventKind::kPosition) ++counters_.position_updates;
      else ++counters_.attitude_updates;
    }
  };
  if (ev_in.t >= cur_.t - kTimeEps) {
    Snapshot& s = scratch_.post;
    s = cur_;
    const UkfStatus st = apply_measurement(s, ev_in, false);
    count(st);
    if (st != UkfStatus::kApplied && st != UkfStatus::kReinitialized) return st;
    cur_ = s;
    Event& ev = scratch_;  // ev_in is scratch_ itself: only status and post change
    ev.status = st;
    push_event(ev);
    return st;
  }
  // Delayed: the newest buffered event at or before the measurement.
  int j = size_ - 1;
  while (j >= 0 && at(j).t > ev_in.t + kTimeEps) --j;
  if (j < 0) {
    ++counters_.dropped_too_old;
    return UkfStatus::kDroppedTooOld;
  }
  Snapshot& s = scratch_.post;
  s = at(j).post;
  const UkfStatus st = apply_measurement(s, ev_in, false);
  count(st);
  if (st != UkfStatus::kApplied && st != UkfStatus::kReinitialized) return st;
  ++counters_.delayed_updates;
  scratch_.status = st;
  if (size_ == capacity_) {  // make room: forget the oldest event
    head_ = (head_ + 1) % capacity_;
    --size_;
    --j;
  }
  for (int i = size_; i > j + 1; --i) at(i) = at(i - 1);
  ++size_;
  at(j + 1) = scratch_;
  Snapshot& r = scratch_.post;  // replay every later event from the corrected state
  for (int i = j + 2; i < size_; ++i) {
    Event& e = at(i);
    if (e.kind == EventKind::kImu) {
      propagate(r, e.t, e.a, e.g);
      r.last_accel = e.a;
      r.last_gyro = e.g;
    } else if (e.kind != EventKind::kInit) {
      apply_measurement(r, e, true);
    }
    e.post = r;
  }
  cur_ = r;
  return st;
}

UkfStatus Ukf::apply_measurement(Snapshot& s, const Event& ev, bool replay) {
  propagate(s, ev.t, s.last_accel, s.last_gyro);  // measurement after the last IMU sample: hold it
  if (ev.kind == EventKind::kPosition) {
    const bool may_reinit = s.t - s.last_vision_t > settings_.stale_after_s;
    const Vec3 p0 = s.x.p_T;
    const UkfStatus st = sigma_update(
        s, ev.a, ev.R, [&p0](const Tangent& d) -> Vec3 { return p0 + d.segment<3>(UkfState::kP); }, true,
        may_reinit, replay, ev.status);
    if (st == UkfStatus::kApplied || st == UkfStatus::kReinitialized) s.last_vision_t = ev.t;
    return st;
  }
  // Attitude: measurement and sigma points in the tangent at the current estimate.
  const Vec3 z = geometry::log(s.x.q_TB.conjugate() * ev.q);
  return sigma_update(
      s, z, ev.R, [](const Tangent& d) -> Vec3 { return d.segment<3>(UkfState::kTheta); }, true, false, replay,
      ev.status);
}

template <typename H>
UkfStatus Ukf::sigma_update(Snapshot& s, const Vec3& z, const Mat3& R, H h, bool gate, bool allow_reinit,
                            bool replay, UkfStatus forced) {
  if (replay && forced == UkfStatus::kGated) return forced;
  cholesky(s);
  const double gamma = weights_.gamma;
  delta_.col(0).setZero();
  for (int i = 0; i < kDim; ++i) {
    delta_.col(1 + i) = gamma * L_.col(i);
    delta_.col(1 + kDim + i) = -gamma * L_.col(i);
  }
  const auto& wm = weights_.wm;
  const auto& wc = weights_.wc;
  Vec3 z_mean = Vec3::Zero();
  for (int j = 0; j < kSigma; ++j) {
    zs_.col(j) = h(delta_.col(j));
    z_mean += wm[j] * zs_.col(j);
  }
  zs_.colwise() -= z_mean;
  const Mat3 S = zs_ * wc.asDiagonal() * zs_.transpose() + R;
  const Eigen::Matrix<double, kDim, 3> Pxz = delta_ * wc.asDiagonal() * zs_.transpose();
  const Vec3 nu = z - z_mean;
  const Eigen::LLT<Mat3> S_llt(S);
  const double nis = nu.dot(S_llt.solve(nu));
  if (!replay) last_nis_ = nis;
  const bool reinit = replay ? forced == UkfStatus::kReinitialized : (gate && nis > gate_ && allow_reinit);
  if (reinit) {
    // Lost target re-acquired far from the prediction: restart position (and velocity uncertainty) from it.
    s.x.p_T = z;
    s.P.block<6, kDim>(UkfState::kP, 0).setZero();
    s.P.block<kDim, 6>(0, UkfState::kP).setZero();
    s.P.block<3, 3>(UkfState::kP, UkfState::kP) = R;
    s.P.block<3, 3>(UkfState::kV, UkfState::kV) =
        settings_.init_velocity_std * settings_.init_velocity_std * Mat3::Identity();
    return UkfStatus::kReinitialized;
  }
  if (!replay && gate && nis > gate_) return UkfStatus::kGated;
  const Eigen::Matrix<double, kDim, 3> K = S_llt.solve(Pxz.transpose()).transpose();
  const Tangent dx = K * nu;
  s.x = s.x.plus(dx);
  s.P.noalias() -= K * S * K.transpose();
  s.P = 0.5 * (s.P + s.P.transpose()).eval();
  return UkfStatus::kApplied;
}

}  // namespace estimation
}  // namespace nova
