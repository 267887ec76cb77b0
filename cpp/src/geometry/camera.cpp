#include "nova/geometry/camera.hpp"

#include <cmath>
#include <stdexcept>
#include <string>

namespace nova {
namespace geometry {

void PinholeIntrinsics::validate() const {
  if (!(std::isfinite(fx) && std::isfinite(fy) && std::isfinite(cx) && std::isfinite(cy))) {
    throw std::invalid_argument("camera intrinsics must be finite");
  }
  if (!(fx > 0.0 && fy > 0.0)) {
    throw std::invalid_argument("camera focal lengths must be > 0 px (got fx=" + std::to_string(fx) +
                                ", fy=" + std::to_string(fy) + ")");
  }
  if (width <= 0 || height <= 0) {
    throw std::invalid_argument("camera image size must be positive (got " + std::to_string(width) + "x" +
                                std::to_string(height) + ")");
  }
}

Vec3 back_project(const PinholeIntrinsics& K, double x, double y, double z) {
  return Vec3((x - K.cx) * z / K.fx, (y - K.cy) * z / K.fy, z);
}

Eigen::Vector2d project(const PinholeIntrinsics& K, const Vec3& p_C) {
  return Eigen::Vector2d(K.fx * p_C.x() / p_C.z() + K.cx, K.fy * p_C.y() / p_C.z() + K.cy);
}

Vec3 unit_ray(const PinholeIntrinsics& K, double x, double y) {
  return Vec3((x - K.cx) / K.fx, (y - K.cy) / K.fy, 1.0).normalized();
}

}  // namespace geometry
}  // namespace nova
