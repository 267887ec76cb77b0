#pragma once
/// Frame chain of the object-centric stack.
///
/// * C: camera optical frame (x right, y down, z forward).
/// * B: body frame, FLU (x forward, y left, z up), origin at the IMU.
/// * T: target frame, origin at the target, gravity aligned (z up), yaw given by the IMU attitude estimate, so
///   `q_TB` is the drone's attitude. The stack estimates the robot's position relative to the target, `p_T`.

#include "nova/geometry/quaternion.hpp"

namespace nova {
namespace geometry {

/// Camera → body extrinsics: `p_B = q_BC ⊙ p_C + t_BC`.
struct CameraExtrinsics {
  /// Seed value `[-0.5, 0.5, -0.5, 0.5]` (w, x, y, z): optical axis → body forward.
  Quat q_BC = Quat(-0.5, 0.5, -0.5, 0.5);
  /// Camera origin in B (m), seed value.
  Vec3 t_BC = Vec3(0.061, 0.047, -0.065);
};

/// `p_B = q_BC ⊙ p_C + t_BC`: a point seen by the camera, in the body frame.
Vec3 camera_to_body(const CameraExtrinsics& ext, const Vec3& p_C);

/// `p_C = q_BC⁻¹ ⊙ (p_B − t_BC)`.
Vec3 body_to_camera(const CameraExtrinsics& ext, const Vec3& p_B);

/// Robot position in T from the target's position in B: `p_T = −(q_TB ⊙ p_B)`.
Vec3 robot_in_target(const Quat& q_TB, const Vec3& target_B);

/// A point seen in B (e.g. an obstacle), expressed in T given the robot position `p_T`: `s_T = p_T + q_TB ⊙ s_B`.
Vec3 body_point_to_target(const Quat& q_TB, const Vec3& p_T, const Vec3& s_B);

}  // namespace geometry
}  // namespace nova
