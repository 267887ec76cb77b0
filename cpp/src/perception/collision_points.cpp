#include "nova/perception/collision_points.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

namespace nova {
namespace perception {

const char* to_string(CorridorCentre c) {
  switch (c) {
    case CorridorCentre::Velocity: return "velocity";
    case CorridorCentre::Plan: return "plan";
    default: return "optical_axis";
  }
}
const char* to_string(RankingMode m) { return m == RankingMode::Depth ? "depth" : "ttc"; }

void CollisionSettings::validate() const {
  if (cell_px < 0) throw std::invalid_argument("cell_px must be >= 0, got " + std::to_string(cell_px));
  if (cell_px == 0 && (grid_cols < 1 || grid_rows < 1)) {
    throw std::invalid_argument("grid_cols and grid_rows must be >= 1, got " + std::to_string(grid_cols) + "x" +
                                std::to_string(grid_rows));
  }
  if (k < 0) throw std::invalid_argument("k must be >= 0, got " + std::to_string(k));
  if (!(std::isfinite(robot_qx_m) && robot_qx_m > 0.0 && std::isfinite(robot_qy_m) && robot_qy_m > 0.0)) {
    throw std::invalid_argument("robot_qx_m and robot_qy_m must be finite and > 0 m");
  }
  if (!(std::isfinite(min_speed_mps) && min_speed_mps >= 0.0)) {
    throw std::invalid_argument("min_speed_mps must be finite and >= 0, got " + std::to_string(min_speed_mps));
  }
  if (!(std::isfinite(min_depth_m) && std::isfinite(max_depth_m) && min_depth_m >= 0.0 &&
        min_depth_m < max_depth_m)) {
    throw std::invalid_argument("need 0 <= min_depth_m < max_depth_m (finite), got min=" +
                                std::to_string(min_depth_m) + ", max=" + std::to_string(max_depth_m));
  }
}

void SelectionScope::validate() const {
  if (!(std::isfinite(path_radius_m) && path_radius_m >= 0.0)) {
    throw std::invalid_argument("path_radius_m must be finite and >= 0, got " + std::to_string(path_radius_m));
  }
  if (!(std::isfinite(exclude_radius_m) && exclude_radius_m >= 0.0)) {
    throw std::invalid_argument("exclude_radius_m must be finite and >= 0, got " + std::to_string(exclude_radius_m));
  }
  if (std::isnan(min_z_T) || min_z_T == std::numeric_limits<double>::infinity()) {
    throw std::invalid_argument("min_z_T must be finite or -inf (no ground), got " + std::to_string(min_z_T));
  }
  if (!(std::isfinite(min_z_per_depth2) && min_z_per_depth2 >= 0.0)) {
    throw std::invalid_argument("min_z_per_depth2 must be finite and >= 0, got " + std::to_string(min_z_per_depth2));
  }
  for (const Vec3& p : path_T) {
    if (!p.allFinite()) throw std::invalid_argument("path_T must be finite");
  }
}

namespace {

/// Squared distance from p to the polyline through path (a single point when it has one).
double squared_distance_to_path(const std::vector<Vec3>& path, const Vec3& p) {
  double best = (p - path.front()).squaredNorm();
  for (size_t i = 1; i < path.size(); ++i) {
    const Vec3 a = path[i - 1], ab = path[i] - a;
    const double L2 = ab.squaredNorm();
    const double s = L2 > 0.0 ? std::clamp((p - a).dot(ab) / L2, 0.0, 1.0) : 0.0;
    best = std::min(best, (p - (a + s * ab)).squaredNorm());
  }
  return best;
}

}  // namespace

CollisionPointSelector::CollisionPointSelector(const geometry::PinholeIntrinsics& K,
                                               const geometry::CameraExtrinsics& E,
                                               const CollisionSettings& settings)
    : K_(K), E_(E), settings_(settings) {
  K_.validate();
  settings_.validate();
  const int W = K_.width, H = K_.height;
  if (settings_.cell_px > 0) {
    cols_ = (W + settings_.cell_px - 1) / settings_.cell_px;
    rows_ = (H + settings_.cell_px - 1) / settings_.cell_px;
  } else {
    cols_ = settings_.grid_cols;
    rows_ = settings_.grid_rows;
  }
  if (cols_ > W || rows_ > H) {
    throw std::invalid_argument("a " + std::to_string(cols_) + "x" + std::to_string(rows_) +
                                " grid has empty cells on a " + std::to_string(W) + "x" + std::to_string(H) +
                                " image");
  }
  col_edges_.resize(cols_ + 1);
  row_edges_.resize(rows_ + 1);
  for (int c = 0; c <= cols_; ++c)
    col_edges_[c] = settings_.cell_px > 0 ? std::min(W, c * settings_.cell_px)
                                          : static_cast<int>(static_cast<long long>(c) * W / cols_);
  for (int r = 0; r <= rows_; ++r)
    row_edges_[r] = settings_.cell_px > 0 ? std::min(H, r * settings_.cell_px)
                                          : static_cast<int>(static_cast<long long>(r) * H / rows_);
  xn_.resize(W);
  xn2_.resize(W);
  for (int x = 0; x < W; ++x) {
    xn_[x] = (x - K_.cx) / K_.fx;
    xn2_[x] = xn_[x] * xn_[x];
  }
  cells_.resize(static_cast<size_t>(cols_) * rows_);
  order_.resize(cells_.size());
  result_.points.reserve(settings_.k);
}

void CollisionPointSelector::set_corridor(const Vec3& v_C, bool by_depth) {
  ObstaclePoints& out = result_;
  out.mode = by_depth ? RankingMode::Depth : RankingMode::Ttc;
  out.corridor_used = CorridorCentre::OpticalAxis;
  out.corridor_cx = K_.cx;
  out.corridor_cy = K_.cy;
  if (settings_.corridor == CorridorCentre::Plan && has_path_) {
    out.corridor_used = CorridorCentre::Plan;
  } else if (settings_.corridor == CorridorCentre::Velocity && !by_depth && v_C.z() > 0.0) {
    out.corridor_used = CorridorCentre::Velocity;
    out.corridor_cx = K_.cx + K_.fx * v_C.x() / v_C.z();
    out.corridor_cy = K_.cy + K_.fy * v_C.y() / v_C.z();
  }
}

void CollisionPointSelector::cell_minima(const ImageView& depth, const Vec3& v_C, bool by_depth, const Quat& q_TB,
                                         const Vec3& p_T, const SelectionScope* scope) {
  constexpr double inf = std::numeric_limits<double>::infinity();
  for (Cell& c : cells_) c = Cell{inf, -1, -1};
  result_.n_excluded_px = 0;
  // A pixel's point in T is c_T + D (R_TC r̃): R_TC r̃ = col0 x_n + (col1 y_n + col2), the bracket once per row.
  const bool excluding = scope != nullptr && scope->excludes();
  const Eigen::Matrix3d R_TC = (q_TB * E_.q_BC).toRotationMatrix();
  const Vec3 c_T = p_T + q_TB * E_.t_BC;
  const double ex2 = excluding ? scope->exclude_radius_m * scope->exclude_radius_m : 0.0;
  const double z_min = excluding ? scope->min_z_T : -inf;
  const double z_growth = excluding ? scope->min_z_per_depth2 : 0.0;
  const bool box = excluding && scope->has_exclude_box();
  const int bx0 = box ? scope->exclude_x0 : 0, bx1 = box ? scope->exclude_x1 : 0;
  const int by0 = box ? scope->exclude_y0 : 0, by1 = box ? scope->exclude_y1 : 0;
  int excluded = 0;
  const double lo = settings_.min_depth_m, hi = settings_.max_depth_m;
  const double vx = v_C.x(), vy = v_C.y(), vz = v_C.z();
  const double* xn = xn_.data();
  const double* xn2 = xn2_.data();

  // Single pass, cell by cell within each row: key = TTC² = D² |r̃|² / (v · r̃)² with r̃ = (x_n, y_n, 1), which
  // orders pixels like T = D / (v_C · R) without a square root per pixel.
  for (int gr = 0; gr < rows_; ++gr) {
    Cell* cell_row = cells_.data() + static_cast<size_t>(gr) * cols_;
    for (int y = row_edges_[gr]; y < row_edges_[gr + 1]; ++y) {
      const float* drow = depth.row(y);
      const double yn = (y - K_.cy) / K_.fy;
      const double n2y = yn * yn + 1.0;
      const double g0 = vy * yn + vz;
      const Vec3 b_row = R_TC.col(1) * yn + R_TC.col(2);
      for (int gc = 0; gc < cols_; ++gc) {
        Cell& best = cell_row[gc];
        double bk = best.key;
        int bx = best.x;
        const int x1 = col_edges_[gc + 1];
        for (int x = col_edges_[gc]; x < x1; ++x) {
          const float d = drow[x];
          if (!depth_in_range(d, lo, hi)) continue;
          double key;
          if (by_depth) {
            key = d;
          } else {
            const double g = vx * xn[x] + g0;
            if (!(g > 0.0)) continue;
            const double dd = d;
            key = (dd * dd * (xn2[x] + n2y)) / (g * g);
          }
          if (key < bk && excluding) {
            const Vec3 ray = R_TC.col(0) * xn[x] + b_row;
            const double dd = d;
            const Vec3 P = c_T + dd * ray;
            const double r2 = P.squaredNorm();
            const bool in_box = x >= bx0 && x < bx1 && y >= by0 && y < by1;
            const double ground = z_growth > 0.0 ? z_min + z_growth * dd * dd * std::abs(ray.z()) : z_min;
            if (P.z() <= ground || r2 < ex2 || (in_box && r2 < 4.0 * ex2)) {
              ++excluded;
              continue;
            }
          }
          if (key < bk) {
            bk = key;
            bx = x;
          }
        }
        if (bk < best.key) best = Cell{bk, bx, y};
      }
    }
  }
  result_.n_excluded_px = excluded;
}

int CollisionPointSelector::corridor_cells(const ImageView& depth, const Quat& q_TB, const Vec3& p_T,
                                           const SelectionScope* scope) {
  ObstaclePoints& out = result_;
  int n_cells = 0, n_in = 0;
  const double half_qx = 0.5 * settings_.robot_qx_m * K_.fx, half_qy = 0.5 * settings_.robot_qy_m * K_.fy;
  const bool plan = out.corridor_used == CorridorCentre::Plan;
  const double r2 = plan ? scope->path_radius_m * scope->path_radius_m : 0.0;
  for (int i = 0; i < static_cast<int>(cells_.size()); ++i) {
    const Cell& c = cells_[i];
    if (c.x < 0) continue;
    ++n_cells;
    const double d = depth.row(c.y)[c.x];
    bool in;
    if (plan) {
      const Vec3 s_T = geometry::body_point_to_target(
          q_TB, p_T, geometry::camera_to_body(E_, geometry::back_project(K_, c.x, c.y, d)));
      in = squared_distance_to_path(scope->path_T, s_T) <= r2;
    } else {
      in = std::fabs(c.x - out.corridor_cx) <= half_qx / d && std::fabs(c.y - out.corridor_cy) <= half_qy / d;
    }
    if (in) order_[n_in++] = i;
  }
  out.n_cells = n_cells;
  out.n_in_corridor = n_in;
  return n_in;
}

void CollisionPointSelector::keep_nearest(const ImageView& depth, const Quat& q_TB, const Vec3& p_T, bool by_depth,
                                          int n_in) {
  constexpr double inf = std::numeric_limits<double>::infinity();
  const int kept = std::min(n_in, settings_.k);
  std::partial_sort(order_.begin(), order_.begin() + kept, order_.begin() + n_in, [this](int a, int b) {
    return cells_[a].key < cells_[b].key || (cells_[a].key == cells_[b].key && a < b);
  });
  for (int i = 0; i < kept; ++i) {
    const Cell& c = cells_[order_[i]];
    ObstaclePoint p;
    p.x = c.x;
    p.y = c.y;
    p.depth_m = depth.row(c.y)[c.x];
    p.ttc_s = by_depth ? inf : std::sqrt(c.key);
    p.p_C = geometry::back_project(K_, c.x, c.y, p.depth_m);
    p.p_B = geometry::camera_to_body(E_, p.p_C);
    p.p_T = geometry::body_point_to_target(q_TB, p_T, p.p_B);
    result_.points.push_back(p);
  }
}

const ObstaclePoints& CollisionPointSelector::select(const ImageView& depth, const Vec3& v_C, const Quat& q_TB,
                                                     const Vec3& p_T) {
  return run(depth, v_C, q_TB, p_T, nullptr);
}

const ObstaclePoints& CollisionPointSelector::select(const ImageView& depth, const Vec3& v_C, const Quat& q_TB,
                                                     const Vec3& p_T, const SelectionScope& scope) {
  scope.validate();
  return run(depth, v_C, q_TB, p_T, &scope);
}

const ObstaclePoints& CollisionPointSelector::run(const ImageView& depth, const Vec3& v_C, const Quat& q_TB,
                                                  const Vec3& p_T, const SelectionScope* scope) {
  if (depth.width != K_.width || depth.height != K_.height) {
    throw std::invalid_argument("depth map is " + std::to_string(depth.width) + "x" + std::to_string(depth.height) +
                                " but the camera intrinsics describe " + std::to_string(K_.width) + "x" +
                                std::to_string(K_.height));
  }
  if (!v_C.allFinite() || !p_T.allFinite()) throw std::invalid_argument("v_C and p_T must be finite");
  result_.points.clear();
  const bool by_depth = v_C.norm() < settings_.min_speed_mps;
  has_path_ = scope != nullptr && !scope->path_T.empty();
  set_corridor(v_C, by_depth);
  cell_minima(depth, v_C, by_depth, q_TB, p_T, scope);
  const int n_in = corridor_cells(depth, q_TB, p_T, scope);
  keep_nearest(depth, q_TB, p_T, by_depth, n_in);
  return result_;
}

}  // namespace perception
}  // namespace nova
