#include "nova/control/cbf.hpp"

#include <cmath>

namespace nova {
namespace control {

namespace {

/// The drone's motion relative to one point: velocity v − w, its acceleration a (thrust, gravity and the model's
/// rotor drag; the point is taken unaccelerated) and a's Jacobians in x and u.
struct RelativeMotion {
  Eigen::Vector3d v;
  Acceleration A;

  /// The Jacobians only when a gradient is asked for (the merit's line search evaluates c alone).
  RelativeMotion(const StateVec& x, const InputVec& u, const QuadrotorParams& P, const Eigen::Vector3d& w_T,
                 bool jacobians)
      : v(x.segment<3>(kIv) - w_T) {
    if (jacobians) acceleration_jacobian(x, u, P, A);
    else A.a = acceleration(x, u, P);
  }

  /// Adds the terms of c's gradient that reach c through a, given ∂c/∂a.
  void add_acceleration_terms(const Eigen::Vector3d& dc_da, StateVec* J_c_x, InputVec* J_c_u) const {
    if (J_c_x != nullptr) {
      J_c_x->segment<3>(kIv).noalias() += A.a_v.transpose() * dc_da;
      J_c_x->segment<4>(kIq).noalias() += A.a_q.transpose() * dc_da;
    }
    if (J_c_u != nullptr) J_c_u->noalias() += A.a_u.transpose() * dc_da;
  }
};

}  // namespace

CbfTerms hocbf(const StateVec& x, const InputVec& u, const Eigen::Vector3d& s_T, const QuadrotorParams& P,
               double lambda, double radius, StateVec* J_c_x, InputVec* J_c_u, const Eigen::Vector3d& w_T) {
  const Eigen::Vector3d e = s_T - x.segment<3>(kIp);
  const RelativeMotion m(x, u, P, w_T, J_c_x != nullptr || J_c_u != nullptr);
  const Eigen::Vector3d &v = m.v, &a = m.A.a;

  CbfTerms t;
  t.h = e.squaredNorm() - radius * radius;
  t.h_dot = -2.0 * e.dot(v);
  t.h_ddot = 2.0 * v.squaredNorm() - 2.0 * e.dot(a);
  t.c = t.h_ddot + 2.0 * lambda * t.h_dot + lambda * lambda * t.h;

  if (J_c_x != nullptr) {
    J_c_x->setZero();
    J_c_x->segment<3>(kIp) = 2.0 * a + 4.0 * lambda * v - 2.0 * lambda * lambda * e;
    J_c_x->segment<3>(kIv) = 4.0 * v - 4.0 * lambda * e;
  }
  if (J_c_u != nullptr) J_c_u->setZero();
  m.add_acceleration_terms(-2.0 * e, J_c_x, J_c_u);
  return t;
}

const char* to_string(CbfForm f) { return f == CbfForm::Cone ? "cone" : "hocbf"; }

CbfTerms cone_cbf(const StateVec& x, const InputVec& u, const Eigen::Vector3d& s_T, const QuadrotorParams& P,
                  double lambda, double radius, StateVec* J_c_x, InputVec* J_c_u, const Eigen::Vector3d& w_T) {
  const Eigen::Vector3d d = x.segment<3>(kIp) - s_T;
  const RelativeMotion m(x, u, P, w_T, J_c_x != nullptr || J_c_u != nullptr);
  const Eigen::Vector3d &v = m.v, &a = m.A.a;

  const double gap2 = d.squaredNorm() - radius * radius;
  const bool outside = gap2 > 0.0;
  const double rho = std::sqrt((outside ? gap2 : 0.0) + kConeRhoEps_m * kConeRhoEps_m);
  const double nu = std::sqrt(v.squaredNorm() + kConeSpeedEps_mps * kConeSpeedEps_mps);
  const double dv = d.dot(v), va = v.dot(a);

  CbfTerms t;
  t.h = dv + nu * rho;
  t.h_dot = v.squaredNorm() + d.dot(a) + (va / nu) * rho + nu * dv / rho;
  t.h_ddot = 0.0;
  t.c = t.h_dot + lambda * t.h;

  // ∂ρ/∂d = d/ρ outside the radius (0 inside), ∂ν/∂v = v/ν.
  const Eigen::Vector3d drho = outside ? Eigen::Vector3d(d / rho) : Eigen::Vector3d::Zero();
  const Eigen::Vector3d g_a = d + (rho / nu) * v;  // ∂c/∂a
  if (J_c_x != nullptr) {
    J_c_x->setZero();
    J_c_x->segment<3>(kIp) = a + (va / nu) * drho + nu * (v / rho - (dv / (rho * rho)) * drho) +
                             lambda * (v + nu * drho);
    J_c_x->segment<3>(kIv) = 2.0 * v + rho * (a / nu - (va / (nu * nu * nu)) * v) + (dv / rho) * (v / nu) +
                             (nu / rho) * d + lambda * (d + (rho / nu) * v);
  }
  if (J_c_u != nullptr) J_c_u->setZero();
  m.add_acceleration_terms(g_a, J_c_x, J_c_u);
  return t;
}

}  // namespace control
}  // namespace nova
