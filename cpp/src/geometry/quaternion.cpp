#include "nova/geometry/quaternion.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

namespace nova {
namespace geometry {

Vec4 to_wxyz(const Quat& q) { return Vec4(q.w(), q.x(), q.y(), q.z()); }

Quat from_wxyz(const Eigen::Ref<const Vec4>& wxyz) {
  if (!wxyz.allFinite()) {
    throw std::invalid_argument("quaternion [w, x, y, z] has a non-finite component");
  }
  const double n = wxyz.norm();
  if (n < 1e-12) {
    throw std::invalid_argument("quaternion [w, x, y, z] has zero norm; expected a unit quaternion");
  }
  return Quat(wxyz[0] / n, wxyz[1] / n, wxyz[2] / n, wxyz[3] / n);
}

Mat3 skew(const Vec3& a) {
  Mat3 s;
  s << 0.0, -a.z(), a.y(), a.z(), 0.0, -a.x(), -a.y(), a.x(), 0.0;
  return s;
}

Quat exp(const Vec3& rotvec) {
  if (!rotvec.allFinite()) throw std::invalid_argument("rotation vector has a non-finite component");
  const double theta2 = rotvec.squaredNorm();
  double w = 0.0;
  double k = 0.0;  // sin(θ/2)/θ
  if (theta2 < 1e-12) {
    // Taylor expansion keeps exp exact to double precision near zero.
    w = 1.0 - theta2 / 8.0;
    k = 0.5 - theta2 / 48.0;
  } else {
    const double theta = rotvec.stableNorm();  // no overflow for huge inputs
    w = std::cos(0.5 * theta);
    k = std::sin(0.5 * theta) / theta;
  }
  Quat q(w, k * rotvec.x(), k * rotvec.y(), k * rotvec.z());
  q.normalize();
  return q;
}

Vec3 log(const Quat& q_in) {
  const Quat q = canonical(q_in);
  const Vec3 v = q.vec();
  const double s = v.norm();
  if (s < 1e-12) {
    return 2.0 * v / q.w();  // θ ≈ 2 s / w
  }
  const double theta = 2.0 * std::atan2(s, q.w());
  return (theta / s) * v;
}

Quat canonical(const Quat& q) {
  if (q.w() < 0.0) {
    return Quat(-q.w(), -q.x(), -q.y(), -q.z());
  }
  return q;
}

double yaw(const Quat& q) {
  return std::atan2(2.0 * (q.w() * q.z() + q.x() * q.y()), 1.0 - 2.0 * (q.y() * q.y() + q.z() * q.z()));
}

double pitch(const Quat& q) {
  const double s = 2.0 * (q.w() * q.y() - q.z() * q.x());
  return std::asin(std::max(-1.0, std::min(1.0, s)));
}

double roll(const Quat& q) {
  return std::atan2(2.0 * (q.w() * q.x() + q.y() * q.z()), 1.0 - 2.0 * (q.x() * q.x() + q.y() * q.y()));
}

Quat yaw_quat(double yaw_rad) { return Quat(std::cos(0.5 * yaw_rad), 0.0, 0.0, std::sin(0.5 * yaw_rad)); }

Quat yaw_only(const Quat& q) { return yaw_quat(yaw(q)); }

}  // namespace geometry
}  // namespace nova
