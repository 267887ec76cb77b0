#include "nova/geometry/frames.hpp"

namespace nova {
namespace geometry {

Vec3 camera_to_body(const CameraExtrinsics& ext, const Vec3& p_C) { return ext.q_BC * p_C + ext.t_BC; }

Vec3 body_to_camera(const CameraExtrinsics& ext, const Vec3& p_B) {
  return ext.q_BC.conjugate() * (p_B - ext.t_BC);
}

Vec3 robot_in_target(const Quat& q_TB, const Vec3& target_B) { return -(q_TB * target_B); }

Vec3 body_point_to_target(const Quat& q_TB, const Vec3& p_T, const Vec3& s_B) { return p_T + q_TB * s_B; }

}  // namespace geometry
}  // namespace nova
