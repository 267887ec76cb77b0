#include "nova/control/quadrotor.hpp"

#include <Eigen/Geometry>

#include <cmath>
#include <stdexcept>
#include <string>

namespace nova {
namespace control {

namespace {

constexpr double kSqrtHalf = 0.70710678118654752440;

/// Mixer rows: μ = M (u ∘ u). Columns are motors, see the header for the layout.
Eigen::Matrix<double, 3, 4> mixer_matrix(const QuadrotorParams& P) {
  const double a = P.arm_length * kSqrtHalf * P.k_tau;
  Eigen::Matrix<double, 3, 4> M;
  M << -a, a, a, -a,    // roll:  y_i · f_i
      -a, a, -a, a,     // pitch: −x_i · f_i
      -P.k_mu, -P.k_mu, P.k_mu, P.k_mu;
  return M;
}

void require(bool ok, const std::string& what) {
  if (!ok) throw std::invalid_argument(what);
}

}  // namespace

void QuadrotorParams::validate() const {
  auto pos = [](double v) { return std::isfinite(v) && v > 0.0; };
  require(pos(mass), "mass must be a finite value > 0 kg, got " + std::to_string(mass));
  require(pos(k_tau), "k_tau must be finite and > 0, got " + std::to_string(k_tau));
  require(std::isfinite(k_mu) && k_mu >= 0.0, "k_mu must be finite and >= 0, got " + std::to_string(k_mu));
  require(pos(arm_length), "arm_length must be finite and > 0 m, got " + std::to_string(arm_length));
  require(pos(inertia[0]) && pos(inertia[1]) && pos(inertia[2]), "inertia entries must be finite and > 0");
  require(pos(gravity), "gravity must be finite and > 0, got " + std::to_string(gravity));
  require(std::isfinite(u_min) && std::isfinite(u_max) && u_min >= 0.0 && u_min < u_max,
          "need 0 <= u_min < u_max, got u_min=" + std::to_string(u_min) + ", u_max=" + std::to_string(u_max));
  require(std::isfinite(drag_xy) && drag_xy >= 0.0 && std::isfinite(drag_z) && drag_z >= 0.0,
          "rotor drag must be finite and >= 0 (1/s), got drag_xy=" + std::to_string(drag_xy) +
              ", drag_z=" + std::to_string(drag_z));
  require(air_velocity.allFinite(), "air_velocity must be finite");
}

double QuadrotorParams::hover_input() const { return std::sqrt(mass * gravity / (4.0 * k_tau)); }

double QuadrotorParams::max_thrust() const { return 4.0 * k_tau * u_max * u_max; }

double collective_thrust(const InputVec& u, const QuadrotorParams& P) { return P.k_tau * u.squaredNorm(); }

Eigen::Vector3d mixer_torque(const InputVec& u, const QuadrotorParams& P) {
  return mixer_matrix(P) * u.cwiseAbs2();
}

Eigen::Vector3d thrust_axis(const Eigen::Vector4d& q) {
  const double w = q[0], x = q[1], y = q[2], z = q[3];
  const Eigen::Vector3d r(2.0 * (x * z + w * y), 2.0 * (y * z - w * x), w * w - x * x - y * y + z * z);
  return r / q.squaredNorm();
}

Eigen::Matrix<double, 3, 4> thrust_axis_jacobian(const Eigen::Vector4d& q) {
  const double w = 2.0 * q[0], x = 2.0 * q[1], y = 2.0 * q[2], z = 2.0 * q[3];
  Eigen::Matrix<double, 3, 4> D;
  D << y, z, w, x,  //
      -x, -w, z, y,  //
      w, -x, -y, z;
  // d(r/‖q‖²) = D/‖q‖² − r̃ (2qᵀ)/‖q‖²
  const double n2 = q.squaredNorm();
  const Eigen::Vector3d rt = thrust_axis(q);
  D /= n2;
  D.noalias() -= rt * (2.0 * q.transpose() / n2);
  return D;
}

double body_lateral_velocity(const StateVec& x, StateVec* grad) {
  const Eigen::Vector4d q = x.segment<4>(kIq);
  const double w = q[0], qx = q[1], qy = q[2], qz = q[3];
  const double n2 = q.squaredNorm();
  const Eigen::Vector3d v = x.segment<3>(kIv);
  // Column y of R(q / ‖q‖).
  const Eigen::Vector3d c =
      Eigen::Vector3d(2.0 * (qx * qy - w * qz), w * w - qx * qx + qy * qy - qz * qz, 2.0 * (qy * qz + w * qx)) / n2;
  if (grad != nullptr) {
    grad->setZero();
    grad->segment<3>(kIv) = c;
    Eigen::Matrix<double, 3, 4> D;
    D << -2 * qz, 2 * qy, 2 * qx, -2 * w,  //
        2 * w, -2 * qx, 2 * qy, -2 * qz,   //
        2 * qx, 2 * w, 2 * qz, 2 * qy;
    D /= n2;
    D.noalias() -= c * (2.0 * q.transpose() / n2);
    grad->segment<4>(kIq) = D.transpose() * v;
  }
  return c.dot(v);
}

Eigen::Vector3d acceleration(const StateVec& x, const InputVec& u, const QuadrotorParams& P) {
  const Eigen::Vector3d r = thrust_axis(x.segment<4>(kIq));
  Eigen::Vector3d a = r * (collective_thrust(u, P) / P.mass);
  a[2] -= P.gravity;
  if (P.has_drag()) {
    const Eigen::Vector3d va = x.segment<3>(kIv) + P.air_velocity;
    a -= P.drag_xy * va + (P.drag_z - P.drag_xy) * r.dot(va) * r;
  }
  return a;
}

void acceleration_jacobian(const StateVec& x, const InputVec& u, const QuadrotorParams& P, Acceleration& A) {
  const Eigen::Vector4d q = x.segment<4>(kIq);
  const Eigen::Vector3d r = thrust_axis(q);
  const Eigen::Matrix<double, 3, 4> Jr = thrust_axis_jacobian(q);
  const double tau_m = collective_thrust(u, P) / P.mass;
  A.a = r * tau_m;
  A.a[2] -= P.gravity;
  A.a_q = Jr * tau_m;
  for (int i = 0; i < 4; ++i) A.a_u.col(i) = r * (2.0 * P.k_tau * u[i] / P.mass);
  if (!P.has_drag()) {
    A.a_v.setZero();
    return;
  }
  // a −= d_xy w + Δ r (rᵀ w), w = v + c, Δ = d_z − d_xy
  const Eigen::Vector3d va = x.segment<3>(kIv) + P.air_velocity;
  const double dd = P.drag_z - P.drag_xy, rw = r.dot(va);
  A.a -= P.drag_xy * va + dd * rw * r;
  A.a_v = -P.drag_xy * Eigen::Matrix3d::Identity() - dd * (r * r.transpose());
  A.a_q.noalias() -= dd * (rw * Jr + r * (va.transpose() * Jr));
}

StateVec quadrotor_dynamics(const StateVec& x, const InputVec& u, const QuadrotorParams& P) {
  const Eigen::Vector4d q = x.segment<4>(kIq);
  const Eigen::Vector3d w = x.segment<3>(kIw);
  StateVec f;
  f.segment<3>(kIp) = x.segment<3>(kIv);
  f.segment<3>(kIv) = acceleration(x, u, P);
  f[kIq + 0] = 0.5 * (-q[1] * w[0] - q[2] * w[1] - q[3] * w[2]);
  f[kIq + 1] = 0.5 * (q[0] * w[0] + q[2] * w[2] - q[3] * w[1]);
  f[kIq + 2] = 0.5 * (q[0] * w[1] - q[1] * w[2] + q[3] * w[0]);
  f[kIq + 3] = 0.5 * (q[0] * w[2] + q[1] * w[1] - q[2] * w[0]);
  const Eigen::Vector3d Jw = P.inertia.cwiseProduct(w);
  f.segment<3>(kIw) = (mixer_torque(u, P) - w.cross(Jw)).cwiseQuotient(P.inertia);
  return f;
}

namespace {

/// The non-trivial blocks of J_f_x, J_f_u at one point (the rest is zero or the identity ṗ = v).
struct DynBlocks {
  bool drag = false;                ///< ∂v̇/∂v ≠ 0 (rotor drag in the model)
  Eigen::Matrix3d v_v;              ///< ∂v̇/∂v
  Eigen::Matrix<double, 3, 4> v_q;  ///< ∂v̇/∂q
  Eigen::Matrix<double, 3, 4> v_u;  ///< ∂v̇/∂u
  Eigen::Matrix4d q_q;              ///< ∂q̇/∂q = ½ Ω(ω)
  Eigen::Matrix<double, 4, 3> q_w;  ///< ∂q̇/∂ω = ½ Ξ(q)
  Eigen::Matrix3d w_w;              ///< ∂ω̇/∂ω
  Eigen::Matrix<double, 3, 4> w_u;  ///< ∂ω̇/∂u
};

void dyn_blocks(const StateVec& x, const InputVec& u, const QuadrotorParams& P, DynBlocks& D) {
  const Eigen::Vector4d q = x.segment<4>(kIq);
  const Eigen::Vector3d w = x.segment<3>(kIw);
  Acceleration A;
  acceleration_jacobian(x, u, P, A);
  D.drag = P.has_drag();
  D.v_v = A.a_v;
  D.v_q = A.a_q;
  D.v_u = A.a_u;
  D.q_q << 0, -w[0], -w[1], -w[2],  //
      w[0], 0, w[2], -w[1],         //
      w[1], -w[2], 0, w[0],         //
      w[2], w[1], -w[0], 0;
  D.q_q *= 0.5;
  D.q_w << -q[1], -q[2], -q[3],  //
      q[0], -q[3], q[2],         //
      q[3], q[0], -q[1],         //
      -q[2], q[1], q[0];
  D.q_w *= 0.5;
  const Eigen::Vector3d& I = P.inertia;
  const Eigen::Vector3d Jw = I.cwiseProduct(w);
  // ∂(ω × Jω)/∂ω = [ω]× J − [Jω]×
  Eigen::Matrix3d S;
  S << 0, -w[2], w[1], w[2], 0, -w[0], -w[1], w[0], 0;
  Eigen::Matrix3d SJ;
  SJ << 0, -Jw[2], Jw[1], Jw[2], 0, -Jw[0], -Jw[1], Jw[0], 0;
  Eigen::Matrix3d C = S * I.asDiagonal();
  C -= SJ;
  for (int i = 0; i < 3; ++i) D.w_w.row(i) = -C.row(i) / I[i];
  const Eigen::Matrix<double, 3, 4> M = mixer_matrix(P);
  for (int j = 0; j < 4; ++j)
    for (int i = 0; i < 3; ++i) D.w_u(i, j) = M(i, j) * 2.0 * u[j] / I[i];
}

using Sens = Eigen::Matrix<double, kNx, kNx + kNu>;

/// dK = J_f_x S + [0 J_f_u], using the block structure of J_f_x.
void apply_jacobian(const DynBlocks& D, const Sens& S, Sens& dK) {
  dK.middleRows<3>(kIp) = S.middleRows<3>(kIv);
  dK.middleRows<3>(kIv).noalias() = D.v_q * S.middleRows<4>(kIq);
  if (D.drag) dK.middleRows<3>(kIv).noalias() += D.v_v * S.middleRows<3>(kIv);
  dK.middleRows<4>(kIq).noalias() = D.q_q * S.middleRows<4>(kIq);
  dK.middleRows<4>(kIq).noalias() += D.q_w * S.middleRows<3>(kIw);
  dK.middleRows<3>(kIw).noalias() = D.w_w * S.middleRows<3>(kIw);
  dK.block<3, kNu>(kIv, kNx) += D.v_u;
  dK.block<3, kNu>(kIw, kNx) += D.w_u;
}

}  // namespace

void quadrotor_dynamics_jacobian(const StateVec& x, const InputVec& u, const QuadrotorParams& P, StateVec& f,
                                 MatA& J_f_x, MatB& J_f_u) {
  f = quadrotor_dynamics(x, u, P);
  DynBlocks D;
  dyn_blocks(x, u, P, D);
  J_f_x.setZero();
  J_f_u.setZero();
  J_f_x.block<3, 3>(kIp, kIv).setIdentity();
  J_f_x.block<3, 3>(kIv, kIv) = D.v_v;
  J_f_x.block<3, 4>(kIv, kIq) = D.v_q;
  J_f_x.block<4, 4>(kIq, kIq) = D.q_q;
  J_f_x.block<4, 3>(kIq, kIw) = D.q_w;
  J_f_x.block<3, 3>(kIw, kIw) = D.w_w;
  J_f_u.block<3, 4>(kIv, 0) = D.v_u;
  J_f_u.block<3, 4>(kIw, 0) = D.w_u;
}

StateVec rk4_step(const StateVec& x, const InputVec& u, double dt, const QuadrotorParams& P) {
  const StateVec k1 = quadrotor_dynamics(x, u, P);
  const StateVec k2 = quadrotor_dynamics(x + 0.5 * dt * k1, u, P);
  const StateVec k3 = quadrotor_dynamics(x + 0.5 * dt * k2, u, P);
  const StateVec k4 = quadrotor_dynamics(x + dt * k3, u, P);
  return x + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
}

void rk4_step_sensitivities(const StateVec& x, const InputVec& u, double dt, const QuadrotorParams& P,
                            StateVec& x_next, MatA& A, MatB& B) {
  DynBlocks D;
  Sens S0, dK, acc;
  S0.setZero();
  S0.leftCols<kNx>().setIdentity();

  // Stage 1
  const StateVec k1 = quadrotor_dynamics(x, u, P);
  dyn_blocks(x, u, P, D);
  apply_jacobian(D, S0, dK);
  acc = dK;
  // Stage 2
  StateVec xs = x + 0.5 * dt * k1;
  Sens S = S0 + (0.5 * dt) * dK;
  const StateVec k2 = quadrotor_dynamics(xs, u, P);
  dyn_blocks(xs, u, P, D);
  apply_jacobian(D, S, dK);
  acc += 2.0 * dK;
  // Stage 3
  xs = x + 0.5 * dt * k2;
  S = S0 + (0.5 * dt) * dK;
  const StateVec k3 = quadrotor_dynamics(xs, u, P);
  dyn_blocks(xs, u, P, D);
  apply_jacobian(D, S, dK);
  acc += 2.0 * dK;
  // Stage 4
  xs = x + dt * k3;
  S = S0 + dt * dK;
  const StateVec k4 = quadrotor_dynamics(xs, u, P);
  dyn_blocks(xs, u, P, D);
  apply_jacobian(D, S, dK);
  acc += dK;

  x_next = x + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
  S = S0 + (dt / 6.0) * acc;
  A = S.leftCols<kNx>();
  B = S.rightCols<kNu>();
}

}  // namespace control
}  // namespace nova
