#pragma once
/// High-order control barrier function of one obstacle point (seed "Planning and Control", derivatives corrected).
///
///   h  = ‖s − p‖² − Q_max²
///   ḣ  = −2 (s − p)ᵀ v                     (the seed prints +2(s − p)ᵀv: a sign error)
///   ḧ  = 2‖v‖² − 2 (s − p)ᵀ v̇(q, u),       v̇ = R(q) e_z τ(u)/m + g
///   c  = ḧ + 2λ ḣ + λ² h ≥ 0
/// s, p, v in the target frame T (m, m/s).

#include "nova/control/quadrotor.hpp"

namespace nova {
namespace control {

struct CbfTerms {
  double h = 0.0, h_dot = 0.0, h_ddot = 0.0;
  double c = 0.0;  ///< ḧ + 2λḣ + λ²h
};

/// c(x, u) and, when the pointers are given, ∂c/∂x (13) and ∂c/∂u (4).
CbfTerms hocbf(const StateVec& x, const InputVec& u, const Eigen::Vector3d& s_T, const QuadrotorParams& P,
               double lambda, double radius, StateVec* J_c_x = nullptr, InputVec* J_c_u = nullptr);

}  // namespace control
}  // namespace nova
