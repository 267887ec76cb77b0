#pragma once
/// Analytic ray casting and exact clearance against a table of vertical cylinders and yaw-rotated boxes — the
/// simulator's true geometry (python/nova/sim/world/primitives.py is the numpy reference implementation).
/// World frame W: ENU, z up, ground plane z = 0. Camera frame C: optical (+x right, +y down, +z forward).

#include <Eigen/Core>
#include <cstdint>
#include <vector>

#include "nova/geometry/camera.hpp"

namespace nova {
namespace sim {

enum class PrimitiveKind : std::int8_t { kCylinder = 0, kBox = 1 };

/// One primitive. Cylinder: axis vertical through centre_W, radius half.x(), half-height half.z() (yaw unused).
/// Box: half extents in its own frame, rotated by yaw (rad) about z.
struct Primitive {
  PrimitiveKind kind = PrimitiveKind::kBox;
  Eigen::Vector3d centre_W = Eigen::Vector3d::Zero();
  Eigen::Vector3d half = Eigen::Vector3d::Ones();
  double yaw = 0.0;
};

/// Row-major [u0, u1, v0, v1] pixel rectangles (one row per candidate primitive).
using PixelRects = Eigen::Matrix<double, Eigen::Dynamic, 4, Eigen::RowMajor>;

struct SceneSettings {
  double cell_m = 8.0;    ///< clearance grid cell (m)
  double margin_m = 8.0;  ///< a cell lists every primitive whose footprint circle comes within margin_m of it
};

/// A pixel grid to cast: rays through pixels (xs[i], ys[j]) (px), ray index j·nx + i. Each candidate primitive k
/// (scene index idx[k]) is tested only on the rays whose pixel lies in rects.row(k) (u0 ≤ x ≤ u1, v0 ≤ y ≤ v1);
/// with a non-empty `mask` (nx·ny, 0/1) only on masked rays.
struct CastProblem {
  Eigen::Vector3d p_WC = Eigen::Vector3d::Zero();
  Eigen::Matrix3d R_WC = Eigen::Matrix3d::Identity();
  geometry::PinholeIntrinsics K;
  Eigen::VectorXd xs, ys;
  Eigen::VectorXi idx;
  PixelRects rects;
  std::vector<std::uint8_t> mask;
  bool ground = true;  ///< the plane z = 0 is a surface (hit id −1)
  double t_min = 0.05; ///< m of z-depth: nearer hits are ignored
};

/// Nearest hit per ray: z-depth along the optical axis (m, +inf: nothing) and scene index (−1: ground/nothing).
/// A primitive hit at exactly the current best depth replaces it (the later candidate wins, as in numpy).
struct CastResult {
  Eigen::VectorXd depth;
  Eigen::VectorXi hit;
  Eigen::Matrix<double, 3, Eigen::Dynamic> col_W, row_W;  ///< workspace: R_WC·(x̂, 0, 0) per column, R_WC·(0, ŷ, 0) per row
};

/// The primitive table, its uniform clearance grid, and the casting kernels. Immutable after construction.
class Scene {
 public:
  /// Throws std::invalid_argument for non-finite values, non-positive extents or non-positive settings.
  explicit Scene(std::vector<Primitive> primitives, SceneSettings settings = {});

  int size() const { return static_cast<int>(prims_.size()); }
  const Primitive& primitive(int i) const { return prims_[static_cast<std::size_t>(i)]; }
  const SceneSettings& settings() const { return settings_; }

  /// Ray parameter t > t_min of the first hit of o + t·d with primitive i (+inf if none).
  double ray_hit(int i, const Eigen::Vector3d& o, const Eigen::Vector3d& d, double t_min) const;

  /// Signed distance (m) from p_W to primitive i's surface (negative inside).
  double distance(int i, const Eigen::Vector3d& p_W) const;

  /// Exact distance (m) to the nearest surface (+inf for an empty scene): the grid cell's list, falling back to
  /// every primitive when the cell is empty or its best is farther than margin_m.
  double clearance(const Eigen::Vector3d& p_W) const;

  /// Primitives that may be visible: footprint circle within `radius_m` (horizontal distance to it, m, written
  /// to dist) and bounding-corner rectangle on the image (a box straddling the near plane z_near is clipped by it;
  /// one wholly behind is invisible), clipped to [−2, max(W, H) + 2]. Writes ascending scene indices, their
  /// [u0, u1, v0, v1] rows and distances; returns how many (outputs resized only when too small).
  int visible(const Eigen::Vector3d& p_WC, const Eigen::Matrix3d& R_WC, const geometry::PinholeIntrinsics& K,
              double radius_m, double z_near, Eigen::VectorXi& idx, PixelRects& rects, Eigen::VectorXd& dist) const;

  /// Casts the problem's rays into `out` (resized to nx·ny only when the size changes). Throws
  /// std::invalid_argument for a candidate index outside the scene or a mask of the wrong size.
  void cast(const CastProblem& problem, CastResult& out) const;

 private:
  std::vector<Primitive> prims_;
  std::vector<double> cos_yaw_, sin_yaw_;
  SceneSettings settings_;
  // Clearance grid: cells [gx0, gx0 + gnx) × [gy0, gy0 + gny), CSR lists.
  long gx0_ = 0, gy0_ = 0, gnx_ = 0, gny_ = 0;
  std::vector<int> cell_start_, cell_items_;
};

}  // namespace sim
}  // namespace nova
