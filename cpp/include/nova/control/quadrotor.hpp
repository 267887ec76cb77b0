#pragma once
/// The NMPC's quadrotor model (seed "Planning and Control"), shared with the simulator's plant.
///
/// State x ∈ R¹³, storage and tangent order `[p_T (3), v_T (3), q_TB (4, [w, x, y, z]), ω_B (3)]`:
///   ṗ = v,  v̇ = (q ⊙ τ e_z)/m + g − R D Rᵀ (v + c),  q̇ = ½ q ⊗ (0, ω),  ω̇ = J⁻¹(μ − ω × Jω),
///   τ = k_τ Σ u_i² (N, along body +z),  μ = mixer(u²) (N·m).
/// Rotor drag (optional, zero by default, the seed's model): linear per unit mass, D = diag(d_xy, d_xy, d_z) in B,
/// so R D Rᵀ = d_xy I + (d_z − d_xy) r rᵀ with r the thrust axis; it acts on the velocity through the air,
/// v + c, where c (`air_velocity`) is the velocity of T's origin through the air (the target's velocity over the
/// ground, still air assumed), held constant over a horizon.
/// Input u ∈ R⁴: motor commands (dimensionless), motor thrust k_τ u_i². X layout, motors at (±l/√2, ±l/√2):
///   0 front-right (+x, −y), 1 rear-left (−x, +y), 2 front-left (+x, +y), 3 rear-right (−x, −y);
///   yaw torque k_μ u_i² with sign −1 for motors 0, 1 and +1 for motors 2, 3.
/// The rotation is R(q/‖q‖): the thrust axis is (polynomial R(q) e_z)/‖q‖², smooth for any q ≠ 0. RK4 with
/// dt = 0.2 s does not preserve ‖q‖ at high rates (its stability limit for q̇ = ½ q ⊗ ω is |ω| ≈ 28 rad/s);
/// normalising inside R keeps a drifting ‖q‖ from scaling the thrust (acados' RTI saw ‖q‖ → 5.9, then NaN).
/// Plants may renormalise q after each step.

#include <Eigen/Core>

namespace nova {
namespace control {

constexpr int kNx = 13;
constexpr int kNu = 4;
constexpr int kIp = 0, kIv = 3, kIq = 6, kIw = 10;  ///< segment offsets in x

using StateVec = Eigen::Matrix<double, kNx, 1>;
using InputVec = Eigen::Matrix<double, kNu, 1>;
using MatA = Eigen::Matrix<double, kNx, kNx>;
using MatB = Eigen::Matrix<double, kNx, kNu>;

/// Named segment views of a state vector (`p_T(x)`, `v_T(x)`, `q_TB(x)` [w, x, y, z], `omega_B(x)`).
template <typename V> auto p_T(V&& x) { return x.template segment<3>(kIp); }
template <typename V> auto v_T(V&& x) { return x.template segment<3>(kIv); }
template <typename V> auto q_TB(V&& x) { return x.template segment<4>(kIq); }
template <typename V> auto omega_B(V&& x) { return x.template segment<3>(kIw); }

/// Vehicle constants (SI). Defaults: the values proposed in python/nova/config/control.py.
struct QuadrotorParams {
  double mass = 1.3;            ///< kg
  double k_tau = 0.1993;        ///< N per unit² of motor command
  double k_mu = 0.1993 * 0.016; ///< N·m per unit²
  double arm_length = 0.125;    ///< m, centre to motor
  Eigen::Vector3d inertia{0.010, 0.010, 0.018};  ///< diagonal of J (kg·m²)
  double gravity = 9.81;        ///< m/s², along −z of T
  double u_min = 0.05;
  double u_max = 8.0;
  double drag_xy = 0.0;         ///< rotor drag per unit mass along body x and y (1/s)
  double drag_z = 0.0;          ///< rotor drag per unit mass along body z (1/s)
  Eigen::Vector3d air_velocity = Eigen::Vector3d::Zero();  ///< c: T's origin through the air (m/s, T axes)

  bool has_drag() const { return drag_xy != 0.0 || drag_z != 0.0; }

  /// Throws std::invalid_argument naming the bad field.
  void validate() const;
  /// Command that holds hover with all four motors equal: sqrt(m g / (4 k_τ)).
  double hover_input() const;
  /// Largest collective thrust 4 k_τ u_max² (N).
  double max_thrust() const;
};

/// Collective thrust τ = k_τ Σ u_i² (N).
double collective_thrust(const InputVec& u, const QuadrotorParams& P);

/// Body torque μ (N·m) of the X mixer.
Eigen::Vector3d mixer_torque(const InputVec& u, const QuadrotorParams& P);

/// The translational acceleration v̇ (m/s², T) and its Jacobians ∂v̇/∂v, ∂v̇/∂q, ∂v̇/∂u: thrust, gravity and
/// the rotor drag (shared by the dynamics and the CBFs' ḧ).
struct Acceleration {
  Eigen::Vector3d a;
  Eigen::Matrix3d a_v;            ///< zero without drag
  Eigen::Matrix<double, 3, 4> a_q;
  Eigen::Matrix<double, 3, 4> a_u;
};
Eigen::Vector3d acceleration(const StateVec& x, const InputVec& u, const QuadrotorParams& P);
void acceleration_jacobian(const StateVec& x, const InputVec& u, const QuadrotorParams& P, Acceleration& A);

/// ẋ = f(x, u).
StateVec quadrotor_dynamics(const StateVec& x, const InputVec& u, const QuadrotorParams& P);

/// ẋ and its Jacobians J_f_x (13×13), J_f_u (13×4).
void quadrotor_dynamics_jacobian(const StateVec& x, const InputVec& u, const QuadrotorParams& P, StateVec& f,
                                 MatA& J_f_x, MatB& J_f_u);

/// One classical RK4 step of length dt (s), u held constant.
StateVec rk4_step(const StateVec& x, const InputVec& u, double dt, const QuadrotorParams& P);

/// RK4 step and its exact sensitivities A = ∂x⁺/∂x, B = ∂x⁺/∂u (forward differentiation of the four stages).
void rk4_step_sensitivities(const StateVec& x, const InputVec& u, double dt, const QuadrotorParams& P,
                            StateVec& x_next, MatA& A, MatB& B);

/// Thrust direction R(q/‖q‖) e_z for q = [w, x, y, z], and its Jacobian (3×4).
Eigen::Vector3d thrust_axis(const Eigen::Vector4d& q);
Eigen::Matrix<double, 3, 4> thrust_axis_jacobian(const Eigen::Vector4d& q);

/// Body lateral velocity v_y^B = (R(q)ᵀ v)_y and its gradient with respect to x (orbit cost term).
double body_lateral_velocity(const StateVec& x, StateVec* grad = nullptr);

}  // namespace control
}  // namespace nova
