#pragma once
/// High-order control barrier function of one obstacle point (seed "Planning and Control", derivatives corrected).
///
///   h  = ‖s − p‖² − Q_max²
///   ḣ  = 2 (s − p)ᵀ (w − v)                (static point, w = 0: −2(s − p)ᵀv; the seed prints +2(s − p)ᵀv,
///                                            a sign error)
///   ḧ  = 2‖w − v‖² − 2 (s − p)ᵀ v̇(q, u),   v̇ = R(q) e_z τ(u)/m + g
///   c  = ḧ + 2λ ḣ + λ² h ≥ 0
/// s, p, v in the target frame T (m, m/s); w = ṡ is the point's velocity in T (constant over the horizon). A
/// point that is static in the world moves in T at −v_target: the NMPC passes s at the node's time, s + w t_k.

#include "nova/control/quadrotor.hpp"

namespace nova {
namespace control {

struct CbfTerms {
  double h = 0.0, h_dot = 0.0, h_ddot = 0.0;
  double c = 0.0;  ///< ḧ + 2λḣ + λ²h
};

/// c(x, u) and, when the pointers are given, ∂c/∂x (13) and ∂c/∂u (4).
CbfTerms hocbf(const StateVec& x, const InputVec& u, const Eigen::Vector3d& s_T, const QuadrotorParams& P,
               double lambda, double radius, StateVec* J_c_x = nullptr, InputVec* J_c_u = nullptr,
               const Eigen::Vector3d& w_T = Eigen::Vector3d::Zero());

}  // namespace control
}  // namespace nova
