#include "nova/sim/raycast.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

namespace nova {
namespace sim {

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

bool finite3(const Eigen::Vector3d& v) { return std::isfinite(v.x()) && std::isfinite(v.y()) && std::isfinite(v.z()); }

double radius_xy(const Primitive& p) {
  return p.kind == PrimitiveKind::kCylinder ? p.half.x() : std::hypot(p.half.x(), p.half.y());
}

/// First index i with xs[i] ≥ lo, and one past the last with xs[i] ≤ hi (xs ascending): numpy's searchsorted
/// left / right.
void span(const Eigen::VectorXd& xs, double lo, double hi, long& i0, long& i1) {
  const double* b = xs.data();
  const double* e = b + xs.size();
  i0 = std::lower_bound(b, e, lo) - b;
  i1 = std::upper_bound(b, e, hi) - b;
}

}  // namespace

Scene::Scene(std::vector<Primitive> primitives, SceneSettings settings)
    : prims_(std::move(primitives)), settings_(settings) {
  if (!(settings_.cell_m > 0.0) || !(settings_.margin_m >= 0.0) || !std::isfinite(settings_.cell_m) ||
      !std::isfinite(settings_.margin_m)) {
    throw std::invalid_argument("scene settings need cell_m > 0 and margin_m >= 0 (finite), got cell_m=" +
                                std::to_string(settings_.cell_m) + ", margin_m=" + std::to_string(settings_.margin_m));
  }
  const std::size_t n = prims_.size();
  cos_yaw_.resize(n);
  sin_yaw_.resize(n);
  for (std::size_t i = 0; i < n; ++i) {
    const Primitive& p = prims_[i];
    if (!finite3(p.centre_W) || !finite3(p.half) || !std::isfinite(p.yaw)) {
      throw std::invalid_argument("primitive " + std::to_string(i) + " has a non-finite centre, extent or yaw");
    }
    if (!(p.half.minCoeff() > 0.0)) {
      throw std::invalid_argument("primitive " + std::to_string(i) + " needs half extents > 0");
    }
    if (p.kind != PrimitiveKind::kCylinder && p.kind != PrimitiveKind::kBox) {
      throw std::invalid_argument("primitive " + std::to_string(i) + " has an unknown kind");
    }
    // A cylinder's yaw only turns its bounding square (screen rectangles), never its surface.
    cos_yaw_[i] = std::cos(p.yaw);
    sin_yaw_[i] = std::sin(p.yaw);
  }
  if (n == 0) return;
  // Grid bounds: every cell any primitive's footprint circle + margin reaches.
  const double cell = settings_.cell_m;
  std::vector<long> lo(2 * n), hi(2 * n);
  long xmin = std::numeric_limits<long>::max(), ymin = xmin, xmax = std::numeric_limits<long>::min(), ymax = xmax;
  for (std::size_t i = 0; i < n; ++i) {
    const double r = radius_xy(prims_[i]) + settings_.margin_m;
    for (int a = 0; a < 2; ++a) {
      lo[2 * i + a] = static_cast<long>(std::floor((prims_[i].centre_W[a] - r) / cell));
      hi[2 * i + a] = static_cast<long>(std::floor((prims_[i].centre_W[a] + r) / cell));
    }
    xmin = std::min(xmin, lo[2 * i]);
    ymin = std::min(ymin, lo[2 * i + 1]);
    xmax = std::max(xmax, hi[2 * i]);
    ymax = std::max(ymax, hi[2 * i + 1]);
  }
  gx0_ = xmin;
  gy0_ = ymin;
  gnx_ = xmax - xmin + 1;
  gny_ = ymax - ymin + 1;
  if (gnx_ * gny_ > 50'000'000L) {
    throw std::invalid_argument("scene spans " + std::to_string(gnx_) + " x " + std::to_string(gny_) +
                                " clearance cells; raise cell_m");
  }
  std::vector<int> count(static_cast<std::size_t>(gnx_ * gny_) + 1, 0);
  for (std::size_t i = 0; i < n; ++i)
    for (long ix = lo[2 * i]; ix <= hi[2 * i]; ++ix)
      for (long iy = lo[2 * i + 1]; iy <= hi[2 * i + 1]; ++iy) ++count[static_cast<std::size_t>((iy - gy0_) * gnx_ + (ix - gx0_)) + 1];
  cell_start_.assign(count.size(), 0);
  for (std::size_t c = 1; c < count.size(); ++c) cell_start_[c] = cell_start_[c - 1] + count[c];
  cell_items_.resize(static_cast<std::size_t>(cell_start_.back()));
  std::vector<int> fill(cell_start_.begin(), cell_start_.end() - 1);
  for (std::size_t i = 0; i < n; ++i)
    for (long ix = lo[2 * i]; ix <= hi[2 * i]; ++ix)
      for (long iy = lo[2 * i + 1]; iy <= hi[2 * i + 1]; ++iy)
        cell_items_[static_cast<std::size_t>(fill[static_cast<std::size_t>((iy - gy0_) * gnx_ + (ix - gx0_))]++)] =
            static_cast<int>(i);
}

double Scene::ray_hit(int i, const Eigen::Vector3d& o, const Eigen::Vector3d& d, double t_min) const {
  const Primitive& p = prims_[static_cast<std::size_t>(i)];
  const double rx = o.x() - p.centre_W.x(), ry = o.y() - p.centre_W.y(), rz = o.z() - p.centre_W.z();
  if (p.kind == PrimitiveKind::kCylinder) {
    const double r = p.half.x(), hz = p.half.z();
    // Side: |(r_xy + t d_xy)| = r, smaller root, within the height.
    const double a = d.x() * d.x() + d.y() * d.y();
    const double b = rx * d.x() + ry * d.y();
    const double c = rx * rx + ry * ry - r * r;
    const double disc = b * b - a * c;
    double best = kInf;
    if (disc >= 0.0 && a > 1e-12) {
      const double ts = (-b - std::sqrt(disc)) / a;
      if (ts > t_min && std::abs(rz + ts * d.z()) <= hz) best = ts;
    }
    // End caps (top, bottom).
    for (double sign : {1.0, -1.0}) {
      const double tc = (sign * hz - rz) / d.z();
      const double xc = rx + tc * d.x(), yc = ry + tc * d.y();
      if (tc > t_min && xc * xc + yc * yc <= r * r && tc < best) best = tc;
    }
    return best;
  }
  // Box: slabs in the box frame.
  const double cs = cos_yaw_[static_cast<std::size_t>(i)], sn = sin_yaw_[static_cast<std::size_t>(i)];
  const double pl[3] = {cs * rx + sn * ry, -sn * rx + cs * ry, rz};
  const double dl[3] = {cs * d.x() + sn * d.y(), -sn * d.x() + cs * d.y(), d.z()};
  double lo = -kInf, hi = kInf;
  for (int a = 0; a < 3; ++a) {
    const double h = p.half[a];
    double near, far;
    if (std::abs(dl[a]) < 1e-12) {
      const bool inside = std::abs(pl[a]) <= h;
      near = inside ? -kInf : kInf;
      far = inside ? kInf : -kInf;
    } else {
      const double inv = 1.0 / dl[a];
      const double ta = (-h - pl[a]) * inv, tb = (h - pl[a]) * inv;
      near = std::min(ta, tb);
      far = std::max(ta, tb);
    }
    lo = std::max(lo, near);
    hi = std::min(hi, far);
  }
  return (hi >= lo && lo > t_min) ? lo : kInf;
}

double Scene::distance(int i, const Eigen::Vector3d& p_W) const {
  const Primitive& p = prims_[static_cast<std::size_t>(i)];
  const double dx = p_W.x() - p.centre_W.x(), dy = p_W.y() - p.centre_W.y(), dz = p_W.z() - p.centre_W.z();
  if (p.kind == PrimitiveKind::kCylinder) {
    const double dr = std::hypot(dx, dy) - p.half.x();
    const double dh = std::abs(dz) - p.half.z();
    return std::hypot(std::max(dr, 0.0), std::max(dh, 0.0)) + std::min(std::max(dr, dh), 0.0);
  }
  const double cs = cos_yaw_[static_cast<std::size_t>(i)], sn = sin_yaw_[static_cast<std::size_t>(i)];
  const double qx = std::abs(cs * dx + sn * dy) - p.half.x();
  const double qy = std::abs(-sn * dx + cs * dy) - p.half.y();
  const double qz = std::abs(dz) - p.half.z();
  const double ox = std::max(qx, 0.0), oy = std::max(qy, 0.0), oz = std::max(qz, 0.0);
  return std::sqrt(ox * ox + oy * oy + oz * oz) + std::min(std::max(qx, std::max(qy, qz)), 0.0);
}

double Scene::clearance(const Eigen::Vector3d& p_W) const {
  if (prims_.empty()) return kInf;
  const double fx = std::floor(p_W.x() / settings_.cell_m), fy = std::floor(p_W.y() / settings_.cell_m);
  if (fx >= static_cast<double>(gx0_) && fx < static_cast<double>(gx0_ + gnx_) && fy >= static_cast<double>(gy0_) &&
      fy < static_cast<double>(gy0_ + gny_)) {
    const std::size_t c = static_cast<std::size_t>((static_cast<long>(fy) - gy0_) * gnx_ + (static_cast<long>(fx) - gx0_));
    const int b = cell_start_[c], e = cell_start_[c + 1];
    if (e > b) {
      double best = kInf;
      for (int k = b; k < e; ++k) best = std::min(best, distance(cell_items_[static_cast<std::size_t>(k)], p_W));
      if (best <= settings_.margin_m) return best;
    }
  }
  double best = kInf;
  for (int i = 0; i < size(); ++i) best = std::min(best, distance(i, p_W));
  return best;
}

int Scene::visible(const Eigen::Vector3d& p_WC, const Eigen::Matrix3d& R_WC, const geometry::PinholeIntrinsics& K,
                   double radius_m, double z_near, Eigen::VectorXi& idx, PixelRects& rects,
                   Eigen::VectorXd& dist) const {
  static constexpr int kEdges[12][2] = {{0, 1}, {2, 3}, {4, 5}, {6, 7}, {0, 2}, {1, 3},
                                        {4, 6}, {5, 7}, {0, 4}, {1, 5}, {2, 6}, {3, 7}};
  constexpr double kBig = 1e9;
  const double clip_hi = static_cast<double>(std::max(K.width, K.height)) + 2.0;
  if (idx.size() < size()) {
    idx.resize(size());
    rects.resize(size(), 4);
    dist.resize(size());
  }
  int count = 0;
  for (int i = 0; i < size(); ++i) {
    const Primitive& p = prims_[static_cast<std::size_t>(i)];
    const double d = std::hypot(p.centre_W.x() - p_WC.x(), p.centre_W.y() - p_WC.y()) - radius_xy(p);
    if (!(d < radius_m)) continue;
    const double cs = cos_yaw_[static_cast<std::size_t>(i)], sn = sin_yaw_[static_cast<std::size_t>(i)];
    double pc[8][3];
    bool front[8];
    int n_front = 0;
    double umin = kBig, umax = -kBig, vmin = kBig, vmax = -kBig;
    for (int k = 0; k < 8; ++k) {
      const double lx = (k & 1 ? 1.0 : -1.0) * p.half.x(), ly = (k & 2 ? 1.0 : -1.0) * p.half.y();
      const double lz = (k & 4 ? 1.0 : -1.0) * p.half.z();
      const double w[3] = {cs * lx - sn * ly + p.centre_W.x() - p_WC.x(), sn * lx + cs * ly + p.centre_W.y() - p_WC.y(),
                           lz + p.centre_W.z() - p_WC.z()};
      for (int j = 0; j < 3; ++j) pc[k][j] = w[0] * R_WC(0, j) + w[1] * R_WC(1, j) + w[2] * R_WC(2, j);
      front[k] = pc[k][2] > z_near;
      if (!front[k]) continue;
      ++n_front;
      const double u = K.fx * pc[k][0] / pc[k][2] + K.cx, v = K.fy * pc[k][1] / pc[k][2] + K.cy;
      umin = std::min(umin, u);
      umax = std::max(umax, u);
      vmin = std::min(vmin, v);
      vmax = std::max(vmax, v);
    }
    if (n_front == 0) continue;
    if (n_front < 8) {
      // Straddles the near plane: the edges' crossings bound the clipped part.
      for (const auto& e : kEdges) {
        const double za = pc[e[0]][2] - z_near, zb = pc[e[1]][2] - z_near;
        if (!(za * zb < 0.0)) continue;
        const double f = za / (za - zb);
        const double x = pc[e[0]][0] + f * (pc[e[1]][0] - pc[e[0]][0]);
        const double y = pc[e[0]][1] + f * (pc[e[1]][1] - pc[e[0]][1]);
        const double u = K.fx * x / z_near + K.cx, v = K.fy * y / z_near + K.cy;
        umin = std::min(umin, u);
        umax = std::max(umax, u);
        vmin = std::min(vmin, v);
        vmax = std::max(vmax, v);
      }
    }
    const double r[4] = {std::clamp(umin, -2.0, clip_hi), std::clamp(umax, -2.0, clip_hi),
                         std::clamp(vmin, -2.0, clip_hi), std::clamp(vmax, -2.0, clip_hi)};
    if (!(r[1] >= -0.5 && r[0] <= K.width - 0.5 && r[3] >= -0.5 && r[2] <= K.height - 0.5)) continue;
    idx[count] = i;
    for (int c = 0; c < 4; ++c) rects(count, c) = r[c];
    dist[count] = d;
    ++count;
  }
  return count;
}

void Scene::cast(const CastProblem& pb, CastResult& out) const {
  const long nx = pb.xs.size(), ny = pb.ys.size(), n = nx * ny;
  if (pb.rects.rows() != pb.idx.size()) {
    throw std::invalid_argument("rects has " + std::to_string(pb.rects.rows()) + " rows for " +
                                std::to_string(pb.idx.size()) + " candidate primitives");
  }
  if (!pb.mask.empty() && static_cast<long>(pb.mask.size()) != n) {
    throw std::invalid_argument("mask has " + std::to_string(pb.mask.size()) + " entries, expected nx*ny = " +
                                std::to_string(n));
  }
  for (Eigen::Index k = 0; k < pb.idx.size(); ++k) {
    if (pb.idx[k] < 0 || pb.idx[k] >= size()) {
      throw std::invalid_argument("candidate index " + std::to_string(pb.idx[k]) + " outside the scene of " +
                                  std::to_string(size()) + " primitives");
    }
  }
  if (out.depth.size() != n) out.depth.resize(n);
  if (out.hit.size() != n) out.hit.resize(n);
  const Eigen::Vector3d& o = pb.p_WC;
  const Eigen::Matrix3d& R = pb.R_WC;
  const geometry::PinholeIntrinsics& K = pb.K;
  // Ray direction D = R_WC (x̂, ŷ, 1) = (R x̂ e_x + R ŷ e_y) + R e_z: the hit parameter t is the z-depth.
  if (out.col_W.cols() != nx) out.col_W.resize(3, nx);
  if (out.row_W.cols() != ny) out.row_W.resize(3, ny);
  for (long i = 0; i < nx; ++i) out.col_W.col(i) = R.col(0) * ((pb.xs[i] - K.cx) / K.fx);
  for (long j = 0; j < ny; ++j) out.row_W.col(j) = R.col(1) * ((pb.ys[j] - K.cy) / K.fy);
  const Eigen::Vector3d ez = R.col(2);
  auto dir = [&](long i, long j) -> Eigen::Vector3d {
    return Eigen::Vector3d(out.col_W(0, i) + out.row_W(0, j) + ez.x(), out.col_W(1, i) + out.row_W(1, j) + ez.y(),
                           out.col_W(2, i) + out.row_W(2, j) + ez.z());
  };
  for (long j = 0; j < ny; ++j) {
    for (long i = 0; i < nx; ++i) {
      double g = kInf;
      if (pb.ground) {
        const double dz = out.col_W(2, i) + out.row_W(2, j) + ez.z();
        if (dz < -1e-9 && o.z() > 0.0) g = -o.z() / dz;
      }
      out.depth[j * nx + i] = g;
      out.hit[j * nx + i] = -1;
    }
  }
  const bool masked = !pb.mask.empty();
  for (Eigen::Index k = 0; k < pb.idx.size(); ++k) {
    long i0, i1, j0, j1;
    span(pb.xs, pb.rects(k, 0), pb.rects(k, 1), i0, i1);
    span(pb.ys, pb.rects(k, 2), pb.rects(k, 3), j0, j1);
    const int id = pb.idx[k];
    for (long j = j0; j < j1; ++j) {
      for (long i = i0; i < i1; ++i) {
        const long r = j * nx + i;
        if (masked && !pb.mask[static_cast<std::size_t>(r)]) continue;
        const double t = ray_hit(id, o, dir(i, j), pb.t_min);
        if (t <= out.depth[r] && std::isfinite(t)) {
          out.depth[r] = t;
          out.hit[r] = id;
        }
      }
    }
  }
}

}  // namespace sim
}  // namespace nova
