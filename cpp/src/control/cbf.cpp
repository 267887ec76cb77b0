#include "nova/control/cbf.hpp"

#include <cmath>

namespace nova {
namespace control {

namespace {

/// The drone's motion relative to one point: velocity v − w, attitude, thrust axis r, τ/m and acceleration a.
struct RelativeMotion {
  Eigen::Vector3d v, r, a;
  Eigen::Vector4d q;
  double tau_m;

  RelativeMotion(const StateVec& x, const InputVec& u, const QuadrotorParams& P, const Eigen::Vector3d& w_T)
      : v(x.segment<3>(kIv) - w_T), q(x.segment<4>(kIq)) {
    r = thrust_axis(q);
    tau_m = collective_thrust(u, P) / P.mass;
    a = r * tau_m;
    a[2] -= P.gravity;
  }
};

}  // namespace

CbfTerms hocbf(const StateVec& x, const InputVec& u, const Eigen::Vector3d& s_T, const QuadrotorParams& P,
               double lambda, double radius, StateVec* J_c_x, InputVec* J_c_u, const Eigen::Vector3d& w_T) {
  const Eigen::Vector3d e = s_T - x.segment<3>(kIp);
  const RelativeMotion m(x, u, P, w_T);
  const Eigen::Vector3d &v = m.v, &r = m.r, &a = m.a;
  const Eigen::Vector4d& q = m.q;
  const double tau_m = m.tau_m;

  CbfTerms t;
  t.h = e.squaredNorm() - radius * radius;
  t.h_dot = -2.0 * e.dot(v);
  t.h_ddot = 2.0 * v.squaredNorm() - 2.0 * e.dot(a);
  t.c = t.h_ddot + 2.0 * lambda * t.h_dot + lambda * lambda * t.h;

  if (J_c_x != nullptr) {
    J_c_x->setZero();
    J_c_x->segment<3>(kIp) = 2.0 * a + 4.0 * lambda * v - 2.0 * lambda * lambda * e;
    J_c_x->segment<3>(kIv) = 4.0 * v - 4.0 * lambda * e;
    J_c_x->segment<4>(kIq) = -2.0 * tau_m * (thrust_axis_jacobian(q).transpose() * e);
  }
  if (J_c_u != nullptr) {
    const double er = e.dot(r);
    for (int i = 0; i < kNu; ++i) (*J_c_u)[i] = -2.0 * er * 2.0 * P.k_tau * u[i] / P.mass;
  }
  return t;
}

const char* to_string(CbfForm f) { return f == CbfForm::Cone ? "cone" : "hocbf"; }

CbfTerms cone_cbf(const StateVec& x, const InputVec& u, const Eigen::Vector3d& s_T, const QuadrotorParams& P,
                  double lambda, double radius, StateVec* J_c_x, InputVec* J_c_u, const Eigen::Vector3d& w_T) {
  const Eigen::Vector3d d = x.segment<3>(kIp) - s_T;
  const RelativeMotion m(x, u, P, w_T);
  const Eigen::Vector3d &v = m.v, &r = m.r, &a = m.a;
  const Eigen::Vector4d& q = m.q;
  const double tau_m = m.tau_m;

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
    J_c_x->segment<4>(kIq) = tau_m * (thrust_axis_jacobian(q).transpose() * g_a);
  }
  if (J_c_u != nullptr) {
    const double gr = g_a.dot(r);
    for (int i = 0; i < kNu; ++i) (*J_c_u)[i] = gr * 2.0 * P.k_tau * u[i] / P.mass;
  }
  return t;
}

}  // namespace control
}  // namespace nova
