#pragma once
/// Pinhole camera model. Pixel coordinates (x right, y down) in px; camera frame C is the optical frame:
/// +x right, +y down, +z along the optical axis.

#include <Eigen/Core>

#include "nova/geometry/quaternion.hpp"

namespace nova {
namespace geometry {

/// Pinhole intrinsics in pixels and the image size the camera produces.
struct PinholeIntrinsics {
  double fx = 325.2;
  double fy = 430.9;
  double cx = 323.1;
  double cy = 246.9;
  int width = 640;
  int height = 480;

  /// Throws std::invalid_argument unless fx, fy > 0, the image is non-empty and all values are finite.
  void validate() const;
};

/// Back-projection of pixel (x, y) at depth z (m, along the optical axis):
/// `p_C = ((x − cx) z / fx, (y − cy) z / fy, z)` (seed eq. for p_C).
Vec3 back_project(const PinholeIntrinsics& K, double x, double y, double z);

/// Projection of `p_C` (z > 0) to pixel coordinates.
Eigen::Vector2d project(const PinholeIntrinsics& K, const Vec3& p_C);

/// Unit ray in C through pixel (x, y).
Vec3 unit_ray(const PinholeIntrinsics& K, double x, double y);

}  // namespace geometry
}  // namespace nova
