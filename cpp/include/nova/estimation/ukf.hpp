#pragma once
/// Target-centric error-state Unscented Kalman Filter (seed: "Object-Centric State Estimation").
///
/// Estimates the robot relative to the target in the target frame T (origin at the target, gravity aligned, z up,
/// non-rotating): `p_T`, `v_T`, the attitude `q_TB` (body FLU → T), the bias-corrected body rate `ω_B` and the
/// accelerometer / gyroscope biases. State layout and tangent order: see ukf_state.hpp.
///
/// Process, one IMU sample (specific force `f_B`, rate `w_B`) held over `dt` (zero-order hold):
///   `ω_B' = w_B − b_g`, `a_T = q_TB ⊙ (f_B − b_a) + g_T` with `g_T = (0, 0, −g)`,
///   `p_T' = p_T + v_T dt + ½ a_T dt²`, `v_T' = v_T + a_T dt`, `q_TB' = q_TB ⊗ exp(ω_B' dt)`, biases constant.
/// The target's unknown acceleration and the IMU noise enter as additive process noise; every process noise value
/// is a continuous-time white-noise density (std per √s): `Q_vv = σ_a² dt`, `Q_pv = σ_a² dt²/2`, `Q_pp = σ_a² dt³/3`,
/// `Q_θθ = Q_ωω = σ_g² dt`, `Q_ba = σ_ba² dt`, `Q_bg = σ_bg² dt`.
///
/// Measurements (asynchronous, possibly delayed): the target-relative position `p_T` from vision, and the attitude
/// `q_TB` from the flight controller. A measurement older than the newest filter time is applied at its own
/// timestamp from the buffered history and the later IMU samples and measurements are replayed.
///
/// Sigma points go through the quaternion (`x̂ ⊞ δ_i`); the attitude mean is `q_ref ⊗ exp(Σ Wm_i log(q_ref⁻¹ q_i))`
/// around the propagated central point, never an average of raw quaternions.

#include <Eigen/Core>
#include <cstdint>
#include <vector>

#include "nova/estimation/sigma_points.hpp"
#include "nova/estimation/ukf_state.hpp"

namespace nova {
namespace estimation {

enum class VisionNoiseModel : int {
  kConstant = 0,  ///< the seed: diagonal std `vision_noise` on the T axes
  kRange = 1,     ///< stereo: std `c·r²` along the line of sight, `σ_bearing·r` across it (r = range, m)
};

/// Outcome of one call. Anything but kApplied / kReinitialized leaves the estimate untouched.
enum class UkfStatus : int {
  kApplied = 0,
  kReinitialized = 1,         ///< stale filter, far measurement: position/velocity re-initialised from it
  kGated = 2,                 ///< innovation failed the χ² gate; not applied
  kDroppedTooOld = 3,         ///< older than the delay buffer; not applied
  kRejectedNonFinite = 4,     ///< NaN/inf time, sample or measurement
  kRejectedTimeBackwards = 5, ///< IMU sample not after the filter time
  kRejectedFuture = 6,        ///< measurement more than `max_lead_s` ahead of the filter time
  kRejectedInvalid = 7,       ///< value outside the physical limits below, or covariance not SPD
  kNotInitialized = 8,        ///< initialize() has not been called
  kRejectedTimeJump = 9,      ///< IMU gap longer than `max_imu_gap_s`: re-initialise the filter
};

/// Physical limits: inputs beyond them are sensor garbage and rejected (kRejectedInvalid) before they can
/// overflow the covariance.
struct UkfLimits {
  static constexpr double kMaxAccel = 1e3;        ///< m/s² (about 100 g)
  static constexpr double kMaxGyro = 1e2;         ///< rad/s
  static constexpr double kMaxPosition = 1e4;     ///< m, measured p_T and range
  static constexpr double kMaxVelocity = 1e3;     ///< m/s, initial v_T
  static constexpr double kMaxVariance = 1e8;     ///< any diagonal entry of a given covariance
  static constexpr double kMaxTime = 1e10;        ///< s, |t| at initialisation (keeps µs resolution in a double)
};

/// Short reason string of a status, e.g. "gated: chi-square innovation test failed".
const char* to_string(UkfStatus status);

struct UkfSettings {
  // Process noise densities (std per √s), seed values.
  Vec3 accel_noise = Vec3(0.1, 0.1, 1.0);      ///< m/s², includes the target's unknown acceleration
  Vec3 gyro_noise = Vec3(0.2, 0.2, 0.2);       ///< rad/s
  Vec3 accel_bias_noise = Vec3(0.1, 0.1, 0.1); ///< m/s² random walk
  Vec3 gyro_bias_noise = Vec3(0.1, 0.1, 0.1);  ///< rad/s random walk

  // Measurement noise.
  VisionNoiseModel vision_noise_model = VisionNoiseModel::kConstant;
  Vec3 vision_noise = Vec3(0.01, 0.01, 0.001);  ///< m, constant model (seed), std on the T axes
  double vision_depth_noise_coeff = 0.001;      ///< 1/m, range model: std along the line of sight = c·r²
  double vision_bearing_noise = 0.002;          ///< rad, range model: std across the line of sight = σ_b·r
  double vision_noise_floor = 0.01;             ///< m, range model: added in quadrature on every axis
  double attitude_noise = 1e-4;                 ///< std per quaternion component (seed); δθ std = 2× this

  // Robustness.
  double gate_probability = 0.999;  ///< χ²₃ gate on the innovation (both measurements are 3-dimensional)
  double stale_after_s = 1.0;       ///< no applied vision update for this long: stale
  double delay_buffer_s = 0.5;      ///< history kept for delayed measurements
  int buffer_capacity = 0;          ///< events kept (IMU samples + measurements); 0: 400 per second of buffer
  double max_lead_s = 0.05;         ///< a measurement may be this far ahead of the last IMU sample
  double max_step_s = 0.01;         ///< a longer IMU gap is integrated in substeps (at most 64)
  double max_imu_gap_s = 5.0;       ///< a longer IMU gap is rejected (kRejectedTimeJump)
  double gravity = 9.81;            ///< m/s², along −z of T

  // Sigma points (Van der Merwe scaled), tangent dimension 18.
  double alpha = 1.0;
  double beta = 2.0;
  double kappa = 0.0;

  // Default initial standard deviations (initialize() without a covariance).
  double init_position_std = 1.0;     ///< m
  double init_velocity_std = 2.0;     ///< m/s; also used for v_T on re-initialisation
  double init_attitude_std = 0.05;    ///< rad
  double init_omega_std = 0.1;        ///< rad/s
  double init_accel_bias_std = 0.2;   ///< m/s²
  double init_gyro_bias_std = 0.05;   ///< rad/s

  /// Throws std::invalid_argument naming the first bad field.
  void validate() const;
};

struct UkfCounters {
  std::uint64_t predictions = 0;
  std::uint64_t position_updates = 0;  ///< applied vision updates (incl. delayed ones)
  std::uint64_t attitude_updates = 0;
  std::uint64_t delayed_updates = 0;   ///< applied with re-propagation
  std::uint64_t reinitializations = 0;
  std::uint64_t gated = 0;
  std::uint64_t dropped_too_old = 0;
  std::uint64_t rejected_nonfinite = 0;
  std::uint64_t rejected_time = 0;     ///< time backwards or measurement from the future
  std::uint64_t rejected_other = 0;    ///< invalid covariance, not initialised
  std::uint64_t covariance_repairs = 0;  ///< Cholesky failed and the covariance was regularised

  std::uint64_t rejected() const { return rejected_nonfinite + rejected_time + rejected_other; }
};

class Ukf {
 public:
  static constexpr int kDim = UkfState::kDim;
  static constexpr int kSigma = 2 * kDim + 1;
  using Covariance = UkfState::Covariance;
  using Tangent = UkfState::Tangent;

  /// Validates the settings and preallocates the history buffer; nothing allocates afterwards.
  explicit Ukf(const UkfSettings& settings);

  /// Start at time `t` (s) with `x0` and the settings' default covariance. Throws std::invalid_argument on a
  /// non-finite time or state. Clears the history (counters are kept).
  void initialize(double t, const UkfState& x0);
  /// Same with an explicit covariance (tangent order); throws unless it is finite, symmetric and positive definite.
  void initialize(double t, const UkfState& x0, const Covariance& P0);

  /// Integrate from the filter time to `t` with one IMU sample: specific force `accel_B` (m/s², FLU) and rate
  /// `gyro_B` (rad/s). Requires t > time().
  UkfStatus predict(double t, const Vec3& accel_B, const Vec3& gyro_B);

  /// Vision: robot position relative to the target, in T, measured at `t_meas`, noise from the settings' model.
  UkfStatus update_position(double t_meas, const Vec3& p_T_meas);
  /// Vision with the range model evaluated at `range` (m) instead of |p_T_meas|, whatever the configured model.
  UkfStatus update_position_range(double t_meas, const Vec3& p_T_meas, double range);
  /// Vision with an explicit measurement covariance (m², T axes).
  UkfStatus update_position(double t_meas, const Vec3& p_T_meas, const Mat3& R_T);

  /// Flight-controller attitude `q_TB` given as [w, x, y, z] (normalised here), measured at `t_meas`.
  UkfStatus update_attitude(double t_meas, const Vec4& q_TB_wxyz);

  /// Vision covariance (m², T axes) of the configured model for a measurement `p_T_meas` at `range` (m).
  Mat3 position_noise(const Vec3& p_T_meas, double range, VisionNoiseModel model) const;

  const UkfState& state() const { return cur_.x; }
  const Covariance& covariance() const { return cur_.P; }
  double time() const { return cur_.t; }
  bool initialized() const { return initialized_; }
  /// No vision update applied for longer than `stale_after_s`.
  bool stale() const;
  /// Time of the last applied (or re-initialising) vision update.
  double last_vision_time() const { return cur_.last_vision_t; }
  /// Normalised innovation squared of the last gated test (NaN before any).
  double last_nis() const { return last_nis_; }
  /// χ²₃ threshold of the gate.
  double gate_threshold() const { return gate_; }
  const UkfCounters& counters() const { return counters_; }
  const UkfSettings& settings() const { return settings_; }
  /// Events currently held for delayed measurements.
  int buffered_events() const { return size_; }

 private:
  struct Snapshot {
    UkfState x;
    Covariance P = Covariance::Identity();
    double t = 0.0;
    Vec3 last_accel = Vec3::Zero();
    Vec3 last_gyro = Vec3::Zero();
    double last_vision_t = 0.0;
  };
  enum class EventKind : int { kInit, kImu, kPosition, kAttitude };
  struct Event {
    EventKind kind = EventKind::kInit;
    double t = 0.0;
    Vec3 a = Vec3::Zero();  ///< IMU: specific force; position: measurement
    Vec3 g = Vec3::Zero();  ///< IMU: rate
    Quat q = Quat::Identity();
    Mat3 R = Mat3::Identity();
    UkfStatus status = UkfStatus::kApplied;  ///< measurement: decision taken on arrival, replayed as is
    Snapshot post;
  };

  UkfStatus measurement(const Event& ev);
  UkfStatus apply_measurement(Snapshot& s, const Event& ev, bool replay);
  void propagate(Snapshot& s, double t, const Vec3& accel_B, const Vec3& gyro_B);
  void predict_step(Snapshot& s, double dt, const Vec3& accel_B, const Vec3& gyro_B);
  template <typename H>
  UkfStatus sigma_update(Snapshot& s, const Vec3& z, const Mat3& R, H h, bool gate, bool allow_reinit,
                         bool replay, UkfStatus forced);
  void cholesky(Snapshot& s);
  void push_event(const Event& ev);
  Event& at(int i) { return buffer_[(head_ + i) % capacity_]; }

  UkfSettings settings_;
  MerweWeights<kDim> weights_;
  Covariance Q_rate_;  ///< process noise densities (the dt-independent parts)
  double gate_ = 0.0;
  bool initialized_ = false;
  Snapshot cur_;
  UkfCounters counters_;
  double last_nis_;

  // History ring buffer (preallocated).
  std::vector<Event> buffer_;
  int capacity_ = 0;
  int head_ = 0;
  int size_ = 0;

  // Workspace.
  Covariance L_;
  Eigen::Matrix<double, kDim, kSigma> delta_;
  Eigen::Matrix<double, 3, kSigma> zs_;
  Event scratch_;
  Quat sigma_q_[kSigma];
  UkfState sigma_x_[kSigma];
};

}  // namespace estimation
}  // namespace nova
