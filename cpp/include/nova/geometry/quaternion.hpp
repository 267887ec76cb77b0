#pragma once
/// Quaternion and rotation conventions used everywhere in NOVA.
///
/// * Storage at every API boundary (C++ vectors, Python arrays, YAML): `[w, x, y, z]`.
/// * Hamilton product, right-handed, active rotations.
/// * `q_AB` rotates vectors expressed in frame B into frame A: `v_A = q_AB ⊙ v_B`.
/// * Rotation vectors (tangent space) are `θ·axis` in radians, `exp`/`log` map them to unit quaternions.
///
/// Internally Eigen::Quaterniond is used; beware its `coeffs()` are `[x, y, z, w]`, so convert only through
/// `to_wxyz` / `from_wxyz` below.

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace nova {

using Vec3 = Eigen::Vector3d;
using Vec4 = Eigen::Vector4d;
using Mat3 = Eigen::Matrix3d;
using Quat = Eigen::Quaterniond;

namespace geometry {

/// `[w, x, y, z]` of a quaternion.
Vec4 to_wxyz(const Quat& q);

/// Unit quaternion from `[w, x, y, z]`; normalises. Throws std::invalid_argument on a non-finite or (near) zero
/// input.
Quat from_wxyz(const Eigen::Ref<const Vec4>& wxyz);

/// Rotate `v_B` into A: `q_AB ⊙ v_B`.
inline Vec3 rotate(const Quat& q_AB, const Vec3& v_B) { return q_AB * v_B; }

/// Skew-symmetric matrix with `skew(a) * b == a × b`.
Mat3 skew(const Vec3& a);

/// Exponential map: rotation vector (rad) → unit quaternion. Exact near zero.
Quat exp(const Vec3& rotvec);

/// Logarithm: unit quaternion → rotation vector with angle in [0, π]; `q` and `−q` give the same result.
Vec3 log(const Quat& q);

/// Same rotation, scalar part made non-negative (one representative of the double cover q ≡ −q).
Quat canonical(const Quat& q);

/// Yaw (rad, about +z of the world/target frame, ZYX convention) of the rotation `q_TB`.
double yaw(const Quat& q_TB);

/// Pitch (rad, ZYX convention) of the rotation `q_TB`.
double pitch(const Quat& q_TB);

/// Roll (rad, ZYX convention) of the rotation `q_TB`.
double roll(const Quat& q_TB);

/// The yaw-only quaternion `[cos(ψ/2), 0, 0, sin(ψ/2)]`.
Quat yaw_quat(double yaw_rad);

/// The yaw part of `q` as a yaw-only quaternion (roll and pitch removed).
Quat yaw_only(const Quat& q);

}  // namespace geometry
}  // namespace nova
