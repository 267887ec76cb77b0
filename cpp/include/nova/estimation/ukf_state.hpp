#pragma once
/// State of the target-centric UKF and its manifold operations.
///
/// Nominal storage (22 numbers): `p_T` (3, m), `v_T` (3, m/s), `q_TB` (unit quaternion, rotates body vectors into
/// T), `omega_B` (3, rad/s, bias-corrected body rate), `accel_bias` (3, m/s², body), `gyro_bias` (3, rad/s, body).
///
/// Tangent (error-state) order, 18 numbers: `[δp_T, δv_T, δθ, δω_B, δb_a, δb_g]`, where the attitude error is the
/// body-frame (right) rotation vector: `q_TB = q̂_TB ⊗ exp(δθ)`. Covariances use this order.

#include <Eigen/Core>

#include "nova/geometry/quaternion.hpp"

namespace nova {
namespace estimation {

struct UkfState {
  static constexpr int kDim = 18;  ///< tangent dimension
  static constexpr int kP = 0;
  static constexpr int kV = 3;
  static constexpr int kTheta = 6;
  static constexpr int kOmega = 9;
  static constexpr int kAccelBias = 12;
  static constexpr int kGyroBias = 15;

  using Tangent = Eigen::Matrix<double, kDim, 1>;
  using Covariance = Eigen::Matrix<double, kDim, kDim>;

  Vec3 p_T = Vec3::Zero();
  Vec3 v_T = Vec3::Zero();
  Quat q_TB = Quat::Identity();
  Vec3 omega_B = Vec3::Zero();
  Vec3 accel_bias = Vec3::Zero();
  Vec3 gyro_bias = Vec3::Zero();

  /// `x ⊞ δ`: Euclidean parts add, attitude `q_TB ⊗ exp(δθ)`.
  UkfState plus(const Tangent& delta) const;

  /// `this ⊟ ref`, the tangent δ with `ref ⊞ δ == this` (attitude `log(q_ref⁻¹ ⊗ q)`, angle in [0, π]).
  Tangent minus(const UkfState& ref) const;

  /// Every component finite and `q_TB` of unit norm (within 1e-6).
  bool valid() const;
};

}  // namespace estimation
}  // namespace nova
