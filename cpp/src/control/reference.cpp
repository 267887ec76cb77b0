#include "nova/control/reference.hpp"

#include <Eigen/Geometry>
#include <cmath>
#include <stdexcept>
#include <string>

namespace nova {
namespace control {

namespace {
constexpr double kGravity = 9.81;  ///< m/s², QuadrotorParams' default (the tilt of q̄ only)
}  // namespace

void ReferenceSettings::validate() const {
  auto bad = [](const char* what, double v) {
    throw std::invalid_argument(std::string(what) + " got " + std::to_string(v));
  };
  if (!(std::isfinite(d_safe) && d_safe > 0)) bad("d_safe must be finite and > 0 m,", d_safe);
  if (!(std::isfinite(ramp_s) && ramp_s > 0)) bad("ramp_s must be finite and > 0 s,", ramp_s);
  if (!std::isfinite(vertical_offset)) bad("vertical_offset must be finite,", vertical_offset);
  if (!(std::isfinite(fx) && fx > 0)) bad("fx must be finite and > 0 px,", fx);
  if (!std::isfinite(cx)) bad("cx must be finite,", cx);
  if (horizon < 1) bad("horizon must be >= 1,", horizon);
  if (!(std::isfinite(dt) && dt > 0)) bad("dt must be finite and > 0 s,", dt);
}

void make_reference(const Eigen::Vector3d& p_T, const Eigen::Vector4d& q_TB_wxyz, double pixel_x,
                    double t_since_start, const ReferenceSettings& s, RefMatrix& out,
                    const Eigen::Vector3d& a_dist_T, double extra_height, double yaw_offset,
                    const Eigen::Vector2d& goal_direction) {
  if (!p_T.allFinite()) throw std::invalid_argument("p_T must be finite");
  if (!a_dist_T.allFinite()) throw std::invalid_argument("a_dist_T must be finite");
  if (!(a_dist_T[2] < 0.9 * kGravity))
    throw std::invalid_argument("a_dist_T z must be < 0.9 g (the thrust axis must point up), got " +
                                std::to_string(a_dist_T[2]));
  if (!std::isfinite(extra_height)) throw std::invalid_argument("extra_height must be finite");
  if (!std::isfinite(yaw_offset)) throw std::invalid_argument("yaw_offset must be finite");
  if (!goal_direction.allFinite()) throw std::invalid_argument("goal_direction must be finite");
  const double qn = q_TB_wxyz.norm();
  if (!q_TB_wxyz.allFinite() || qn < 1e-9) throw std::invalid_argument("q_TB must be a finite non-zero quaternion");
  if (!std::isfinite(t_since_start)) throw std::invalid_argument("t_since_start must be finite");
  const Eigen::Vector4d q = q_TB_wxyz / qn;
  // ZYX yaw of q = [w, x, y, z]
  const double psi = std::atan2(2.0 * (q[0] * q[3] + q[1] * q[2]), 1.0 - 2.0 * (q[2] * q[2] + q[3] * q[3]));

  Eigen::Vector2d dir(p_T[0], p_T[1]);
  const double dist = dir.norm();
  if (dist > 1e-6) dir /= dist;
  else dir = Eigen::Vector2d(-std::cos(psi), -std::sin(psi));  // on top of the target: keep the heading
  const double gn = goal_direction.norm();
  const Eigen::Vector2d goal_xy = s.d_safe * (gn > 1e-9 ? Eigen::Vector2d(goal_direction / gn) : dir);
  const double goal_z = s.vertical_offset + extra_height;

  double psi_ref;
  if (std::isfinite(pixel_x)) psi_ref = psi - std::atan((pixel_x - s.cx) / s.fx);
  else psi_ref = dist > 1e-6 ? std::atan2(-p_T[1], -p_T[0]) : psi;
  psi_ref += yaw_offset;
  Eigen::Vector4d q_ref(std::cos(0.5 * psi_ref), 0.0, 0.0, std::sin(0.5 * psi_ref));
  if (!a_dist_T.isZero(0.0)) {
    // Thrust axis along a_thr = −a − g, ZYX yaw ψ̄: z_d = a_thr/‖a_thr‖, x_d ∝ (−sin ψ̄, cos ψ̄, 0) × z_d (in the
    // vertical plane of the heading), y_d = z_d × x_d.
    const Eigen::Vector3d z_d = Eigen::Vector3d(-a_dist_T[0], -a_dist_T[1], kGravity - a_dist_T[2]).normalized();
    const Eigen::Vector3d x_d = Eigen::Vector3d(-std::sin(psi_ref), std::cos(psi_ref), 0.0).cross(z_d).normalized();
    Eigen::Matrix3d R;
    R.col(0) = x_d;
    R.col(1) = z_d.cross(x_d);
    R.col(2) = z_d;
    const Eigen::Quaterniond qd(R);
    q_ref = Eigen::Vector4d(qd.w(), qd.x(), qd.y(), qd.z());
  }
  if (q_ref.dot(q) < 0.0) q_ref = -q_ref;

  const int N = s.horizon;
  if (out.rows() != N + 1) out.resize(N + 1, kNx);
  const double t = std::max(0.0, t_since_start);
  const double lin = t < s.ramp_s ? 1.0 - t / s.ramp_s : 0.0;
  const double a_h = lin * lin, a_v = lin;
  StateVec x_ref = StateVec::Zero();
  x_ref[kIp + 0] = a_h * p_T[0] + (1.0 - a_h) * goal_xy[0];
  x_ref[kIp + 1] = a_h * p_T[1] + (1.0 - a_h) * goal_xy[1];
  x_ref[kIp + 2] = a_v * p_T[2] + (1.0 - a_v) * goal_z;
  x_ref.segment<4>(kIq) = q_ref;
  for (int k = 0; k <= N; ++k) {
    const double tk = k * s.dt;
    out.row(k) = x_ref.transpose();
    out.row(k).segment<3>(kIp) -= (0.5 * tk * tk) * a_dist_T.transpose();
    out.row(k).segment<3>(kIv) = -tk * a_dist_T.transpose();
  }
}

ReferenceGenerator::ReferenceGenerator(const ReferenceSettings& s) : s_(s) {
  s_.validate();
  out_.resize(s_.horizon + 1, kNx);
}

const RefMatrix& ReferenceGenerator::generate(const Eigen::Vector3d& p_T, const Eigen::Vector4d& q_TB_wxyz,
                                              double pixel_x, double t_since_start,
                                              const Eigen::Vector3d& a_dist_T, double extra_height, double yaw_offset,
                                              const Eigen::Vector2d& goal_direction) {
  make_reference(p_T, q_TB_wxyz, pixel_x, t_since_start, s_, out_, a_dist_T, extra_height, yaw_offset,
                 goal_direction);
  return out_;
}

}  // namespace control
}  // namespace nova
