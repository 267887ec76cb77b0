#include "nova/estimation/ukf_state.hpp"

#include <cmath>

namespace nova {
namespace estimation {

UkfState UkfState::plus(const Tangent& d) const {
  UkfState out;
  out.p_T = p_T + d.segment<3>(kP);
  out.v_T = v_T + d.segment<3>(kV);
  out.q_TB = (q_TB * geometry::exp(d.segment<3>(kTheta))).normalized();
  out.omega_B = omega_B + d.segment<3>(kOmega);
  out.accel_bias = accel_bias + d.segment<3>(kAccelBias);
  out.gyro_bias = gyro_bias + d.segment<3>(kGyroBias);
  return out;
}

UkfState::Tangent UkfState::minus(const UkfState& ref) const {
  Tangent d;
  d.segment<3>(kP) = p_T - ref.p_T;
  d.segment<3>(kV) = v_T - ref.v_T;
  d.segment<3>(kTheta) = geometry::log(ref.q_TB.conjugate() * q_TB);
  d.segment<3>(kOmega) = omega_B - ref.omega_B;
  d.segment<3>(kAccelBias) = accel_bias - ref.accel_bias;
  d.segment<3>(kGyroBias) = gyro_bias - ref.gyro_bias;
  return d;
}

bool UkfState::valid() const {
  return p_T.allFinite() && v_T.allFinite() && q_TB.coeffs().allFinite() && omega_B.allFinite() &&
         accel_bias.allFinite() && gyro_bias.allFinite() && std::abs(q_TB.squaredNorm() - 1.0) < 1e-6;
}

}  // namespace estimation
}  // namespace nova
