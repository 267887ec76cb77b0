#pragma once
/// High-risk collision points (seed: "High-Risk Collision Points Selection").
///
/// Per pixel the time to collision `T(i, j) = D(i, j) / (v_C · R(i, j))` with `R` the unit ray through the pixel
/// and `v_C` the robot velocity in C; pixels with `v_C · R ≤ 0` move away and are no threat. The image is cut
/// into a grid (17 × 17 cells by default); each cell contributes its minimum-TTC pixel; cells whose pixel lies
/// outside the robot's projected corridor `|x − c_x| ≤ Q_x f_x / (2D)`, `|y − c_y| ≤ Q_y f_y / (2D)` (seed S_filt)
/// are dropped; the K smallest TTCs are back-projected to C, then to B and T.
///
/// Corridor centre: the principal point (seed, default) or the focus of expansion `(c_x + f_x v_x / v_z,
/// c_y + f_y v_y / v_z)` when `v_z > 0`. Below `min_speed_mps` every TTC is effectively infinite, so cells are
/// ranked by depth instead (nearest first) and the optical-axis corridor is used; `ttc_s` is then +inf.
///
/// Plan corridor (`CorridorCentre::Plan`, NOVA's, not the seed's): a cell is in the corridor when its point lies
/// within `SelectionScope::path_radius_m` of the NMPC's planned path through the static world (the plan's
/// positions p_k moved by −w t_k into the frame's time), wherever it is in the image; without a path the optical
/// axis is used. A scope also leaves out, pixel by pixel and *before* the cell minima and the top-K, what is not
/// an obstacle: the target (within `exclude_radius_m` of T's origin) and the ground (at or below `min_z_T`).

#include <cmath>
#include <limits>
#include <vector>

#include "nova/geometry/camera.hpp"
#include "nova/geometry/frames.hpp"
#include "nova/perception/image.hpp"

namespace nova {
namespace perception {

enum class CorridorCentre { OpticalAxis, Velocity, Plan };
enum class RankingMode { Ttc, Depth };

const char* to_string(CorridorCentre c);
const char* to_string(RankingMode m);

struct CollisionSettings {
  int grid_cols = 17;             ///< cells across the image
  int grid_rows = 17;             ///< cells down the image
  int cell_px = 0;                ///< > 0: square cells of this size P (px) instead of the grid counts
  int k = 10;                     ///< points kept (smallest TTC first)
  double robot_qx_m = 0.4;        ///< robot width Q_x (m)
  double robot_qy_m = 0.2;        ///< robot height Q_y (m)
  CorridorCentre corridor = CorridorCentre::OpticalAxis;
  double min_speed_mps = 0.3;     ///< |v_C| below this: rank by depth
  double min_depth_m = 0.3;       ///< depths outside [min, max] are ignored (m)
  double max_depth_m = 20.0;

  void validate() const;
};

/// What the selector may know beside the image (all in T, at the frame's time). The defaults exclude nothing.
struct SelectionScope {
  std::vector<Vec3> path_T;     ///< the planned path through the static world (m, T); empty: no plan
  double path_radius_m = 0.0;   ///< plan corridor: a cell's point within this of the path is kept (m)
  double exclude_radius_m = 0.0;///< pixels whose point lies within this of T's origin are the target (m; 0: none)
  double min_z_T = -std::numeric_limits<double>::infinity();  ///< pixels at or below this height are ground (m)
  /// The ground's height grows, pixel by pixel, by this × D² |r_z| (m⁻¹): D the pixel's depth (m), r_z the vertical
  /// component of its ray in T per metre of depth. With k σ_disp / (f_x B) it is k std of the stereo depth's
  /// error moved along the ray (σ_D = D² σ_disp / (f_x B)): the top-K pick a cell's nearest pixel, on the ground
  /// the one whose depth erred most toward the camera, i.e. upward. 0 (default): a level ground threshold.
  double min_z_per_depth2 = 0.0;
  /// The target's box (grown), x0 <= x < x1 and y0 <= y < y1: its pixels within 2 exclude_radius_m of T's origin
  /// are the target too (a mannequin's head lies beyond the sphere; a pole in front of the target is no part of
  /// it). Empty (x1 <= x0) by default.
  int exclude_x0 = 0, exclude_y0 = 0, exclude_x1 = 0, exclude_y1 = 0;

  void validate() const;
  bool has_exclude_box() const { return exclude_x1 > exclude_x0 && exclude_y1 > exclude_y0; }
  bool excludes() const { return exclude_radius_m > 0.0 || std::isfinite(min_z_T) || has_exclude_box(); }
};

struct ObstaclePoint {
  int x = 0, y = 0;       ///< pixel (column, row)
  double depth_m = 0.0;   ///< D at the pixel (m, along the optical axis)
  double ttc_s = 0.0;     ///< time to collision (s); +inf when ranked by depth
  Vec3 p_C, p_B, p_T;     ///< the point in the camera, body and target frames (m)
};

struct ObstaclePoints {
  std::vector<ObstaclePoint> points;  ///< at most K, smallest TTC (or depth) first
  RankingMode mode = RankingMode::Ttc;
  CorridorCentre corridor_used = CorridorCentre::OpticalAxis;
  double corridor_cx = 0.0, corridor_cy = 0.0;  ///< corridor centre (px)
  int n_cells = 0;        ///< cells with at least one threatening pixel
  int n_in_corridor = 0;  ///< of those, inside the corridor
  int n_excluded_px = 0;  ///< pixels left out by the scope (target, ground)
};

/// Grid, rays and result buffers are prepared once for the camera; `select` does not allocate.
class CollisionPointSelector {
 public:
  CollisionPointSelector(const geometry::PinholeIntrinsics& K, const geometry::CameraExtrinsics& E,
                         const CollisionSettings& settings = CollisionSettings());

  /// `depth` must be K.height × K.width. `q_TB` is the attitude, `p_T` the robot position in T.
  const ObstaclePoints& select(const ImageView& depth, const Vec3& v_C, const Quat& q_TB, const Vec3& p_T);
  /// The same with what is known beside the image: the plan corridor's path, the target and the ground.
  const ObstaclePoints& select(const ImageView& depth, const Vec3& v_C, const Quat& q_TB, const Vec3& p_T,
                               const SelectionScope& scope);

  const CollisionSettings& settings() const { return settings_; }
  int grid_cols() const { return cols_; }
  int grid_rows() const { return rows_; }

 private:
  struct Cell {
    double key;  ///< ranking key: TTC² (TTC mode) or depth (depth mode); +inf when empty
    int x, y;
  };
  /// The ranking mode and the corridor's centre (optical axis, or the focus of expansion) into result_.
  void set_corridor(const Vec3& v_C, bool by_depth);
  /// Each cell's minimum-key pixel (TTC² or depth) over the valid, approaching pixels that the scope does not
  /// exclude (none when `scope` is null), into cells_.
  void cell_minima(const ImageView& depth, const Vec3& v_C, bool by_depth, const Quat& q_TB, const Vec3& p_T,
                   const SelectionScope* scope);
  /// The cells whose pixel lies inside the corridor, into order_; returns their count (result_'s counts set).
  int corridor_cells(const ImageView& depth, const Quat& q_TB, const Vec3& p_T, const SelectionScope* scope);
  const ObstaclePoints& run(const ImageView& depth, const Vec3& v_C, const Quat& q_TB, const Vec3& p_T,
                            const SelectionScope* scope);
  /// The K smallest keys of the n_in corridor cells, back-projected to C, B and T, into result_.points.
  void keep_nearest(const ImageView& depth, const Quat& q_TB, const Vec3& p_T, bool by_depth, int n_in);

  geometry::PinholeIntrinsics K_;
  geometry::CameraExtrinsics E_;
  CollisionSettings settings_;
  int cols_ = 0, rows_ = 0;
  std::vector<int> col_edges_, row_edges_;  ///< cell c spans [edges[c], edges[c + 1])
  std::vector<double> xn_, xn2_;           ///< (x − c_x) / f_x and its square per column
  std::vector<Cell> cells_;
  std::vector<int> order_;
  ObstaclePoints result_;
  bool has_path_ = false;  ///< this call's scope carries a plan path
};

}  // namespace perception
}  // namespace nova
