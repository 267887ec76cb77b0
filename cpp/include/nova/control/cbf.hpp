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

/// Which barrier the NMPC's obstacle rows use.
enum class CbfForm {
  Hocbf,  ///< the seed's: h = ‖s − p‖² − r², c = ḧ + 2λḣ + λ²h (relative degree 2)
  Cone    ///< NOVA's collision cone (below): binds only on points the relative velocity heads into
};

const char* to_string(CbfForm f);

/// c(x, u) and, when the pointers are given, ∂c/∂x (13) and ∂c/∂u (4).
CbfTerms hocbf(const StateVec& x, const InputVec& u, const Eigen::Vector3d& s_T, const QuadrotorParams& P,
               double lambda, double radius, StateVec* J_c_x = nullptr, InputVec* J_c_u = nullptr,
               const Eigen::Vector3d& w_T = Eigen::Vector3d::Zero());

/// Collision-cone barrier of one obstacle point (a "C3BF", Tayal et al. 2024), relative degree 1:
///
///   d = p − s, v' = v − w,  ρ = √(max(‖d‖² − r², 0) + δ²),  ν = √(‖v'‖² + ε²)
///   h  = d·v' + ν ρ          (≥ 0 ⇔ the straight-line miss distance of the relative motion is ≥ r)
///   ḣ  = ‖v'‖² + d·a + (v'·a / ν) ρ + ν (d·v') / ρ,   a = v̇ = R(q) e_z τ(u)/m − g e_z
///   c  = ḣ + λ h ≥ 0
/// A point beside the path (miss distance ≥ r) does not bind however fast the drone flies past it; the squared-
/// distance HOCBF binds on every point within √(r² + 2‖v'‖²/λ²) of a straight path (11.8 m at 60 km/h, λ = 2).
/// δ = kConeRhoEps_m keeps ρ smooth at the radius, ε = kConeSpeedEps_mps keeps ν smooth at rest (then h ≈ ε ρ > 0).
/// `h_ddot` is 0 in the result.
constexpr double kConeRhoEps_m = 0.05;
constexpr double kConeSpeedEps_mps = 0.1;
CbfTerms cone_cbf(const StateVec& x, const InputVec& u, const Eigen::Vector3d& s_T, const QuadrotorParams& P,
                  double lambda, double radius, StateVec* J_c_x = nullptr, InputVec* J_c_u = nullptr,
                  const Eigen::Vector3d& w_T = Eigen::Vector3d::Zero());

/// The configured form's terms.
inline CbfTerms cbf_terms(CbfForm form, const StateVec& x, const InputVec& u, const Eigen::Vector3d& s_T,
                          const QuadrotorParams& P, double lambda, double radius, StateVec* J_c_x = nullptr,
                          InputVec* J_c_u = nullptr, const Eigen::Vector3d& w_T = Eigen::Vector3d::Zero()) {
  return form == CbfForm::Cone ? cone_cbf(x, u, s_T, P, lambda, radius, J_c_x, J_c_u, w_T)
                               : hocbf(x, u, s_T, P, lambda, radius, J_c_x, J_c_u, w_T);
}

}  // namespace control
}  // namespace nova
