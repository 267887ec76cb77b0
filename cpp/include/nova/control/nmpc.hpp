#pragma once
/// Object-centric NMPC with soft high-order CBFs, solved by SQP real-time iteration (seed "Planning and Control").
///
///   min  Σ_{k<N} ‖x_k − x̄_k‖²_Qx + ‖u_k − ū‖²_Qu + Q_o (v_y^B(x_k))²  +  ‖x_N − x̄_N‖²_Qx + Q_o (v_y^B(x_N))²
///        + ρ Σ_{k<N, i<K} max(0, −c_i(x_k, u_k)) + ρ_x Σ_{k≥1} dist(x_k; boxes, tilt, floor)
///   s.t. x_0 = x̂, x_{k+1} = RK4(x_k, u_k, dt), u_min ≤ u_k ≤ u_max,
///        c_i = ḧ + 2λḣ + λ²h of point s_i + w_i t_k (cbf.hpp; or the collision cone's ḣ + λh with
///        cbf_form = Cone), |v| ≤ v_max, |ω| ≤ ω_max,
///        e_zᵀ R(q_k) e_z ≥ cos(tilt_max) and p_z,k ≥ z_floor (set_floor; off by default) on nodes 1..N.
///
/// Multiple shooting (default): the nodes x_1..x_N are kept between iterations and steps; each SQP iteration
/// linearises RK4 exactly at every node (forward sensitivities), condenses the node deviations out including the
/// dynamics gaps d_k = RK4(x_k, u_k) − x_{k+1} (δx_{k+1} = A_k δx_k + B_k δu_k + d_k, δx_0 = 0), and solves the
/// Gauss-Newton QP in δU (4N variables, box on u, K·N soft CBF rows, 6N soft state-bound rows, N tilt rows, N floor
/// rows) with the dual active-set solver of qp.hpp. The new nodes are x_k + δx_k, so every reported node satisfies
/// the linearised bounds, and the gaps close as the iterations go on (they are reported). Single shooting (the
/// nodes are the RK4 rollout of U) is selectable. The step is accepted by backtracking on the exact-penalty merit
/// (the objective above at the nodes, plus ρ_d Σ‖d_k‖₁ in multiple shooting). One iteration per control step (RTI)
/// by default, warm-started by shifting the previous nodes and inputs by `shift_s`; the first guess is the hover
/// input and its rollout.

#include <Eigen/Core>
#include <chrono>
#include <ctime>
#include <limits>
#include <vector>

#include "nova/control/cbf.hpp"
#include "nova/control/qp.hpp"
#include "nova/control/quadrotor.hpp"
#include "nova/control/reference.hpp"

namespace nova {
namespace control {

enum class InputReference { Hover = 0, Zero = 1 };

struct NmpcSettings {
  QuadrotorParams model;
  int horizon = 10;   ///< N
  double dt = 0.2;    ///< s
  Eigen::Matrix<double, kNx, 1> Qx = (Eigen::Matrix<double, kNx, 1>() << 150, 100, 150, 15, 15, 15, 50, 15, 15,
                                      50, 5, 5, 5).finished();
  InputVec Qu = InputVec::Ones();
  double Q_orbit = 20.0;
  double v_max = 25.0;       ///< m/s, |v_i| on nodes 1..N
  double omega_max = 40.0;   ///< rad/s, |ω_i| on nodes 1..N
  double cbf_lambda = 2.0;   ///< 1/s
  double cbf_radius = 1.0;   ///< m, Q_max = max(Q_x, Q_y)
  CbfForm cbf_form = CbfForm::Hocbf;  ///< the obstacle rows' barrier (cbf.hpp)
  double slack_weight = 100.0;         ///< ρ, L1 weight of the CBF slacks
  double state_bound_weight = 1e5;     ///< ρ_x, L1 weight of the (soft) velocity / rate boxes and tilt
  double tilt_max = 3.141592653589793; ///< rad, largest angle of the body z-axis from vertical (π: no limit)
  bool multiple_shooting = true;       ///< false: single shooting (nodes = RK4 rollout of U)
  double gap_weight = 1e3;             ///< ρ_d, L1 weight of the dynamics gaps in the multiple-shooting merit
  InputReference u_ref = InputReference::Zero;  ///< ū: the seed's 0 (default, see docs/control.md) or hover
  int max_iterations = 1;    ///< SQP iterations per call (1 = RTI)
  double step_tol = 1e-8;    ///< stop iterating when ‖δU‖∞ falls below
  int line_search_steps = 8; ///< backtracking halvings on the merit function (0: always the full step)
  int max_obstacles = 10;    ///< K capacity
  double shift_s = 0.02;     ///< warm start: previous U shifted by this time (the control period)
  QpSettings qp;

  void validate() const;
};

enum class NmpcStatus {
  Success = 0,
  QpMaxIterations = 1,  ///< the QP hit its iteration cap: not a solution, fallback returned
  QpInfeasible = 2,
  QpFailed = 3,         ///< H not positive definite or non-finite QP data
  NonFinite = 4,        ///< non-finite state, reference or prediction
};

const char* to_string(NmpcStatus s);

using TrajX = Eigen::Matrix<double, Eigen::Dynamic, kNx, Eigen::RowMajor>;  ///< (N+1)×13
using TrajU = Eigen::Matrix<double, Eigen::Dynamic, kNu, Eigen::RowMajor>;  ///< N×4
using PointsT = Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor>;  ///< K×3 obstacle points in T

struct NmpcResult {
  InputVec u0 = InputVec::Zero();
  TrajX X;  ///< predicted states: x_0 = x̂, then the nodes (the RK4 rollout of U in single shooting)
  TrajU U;
  NmpcStatus status = NmpcStatus::Success;
  bool ok = true;
  int iterations = 0;      ///< SQP iterations
  int qp_iterations = 0;   ///< active-set iterations, summed over the SQP iterations
  double solve_time_us = 0.0;  ///< wall time of solve (µs)
  double solve_cpu_us = 0.0;   ///< process CPU time of solve (µs): excludes time the OS ran other work
  double max_slack = 0.0;  ///< largest CBF violation max(0, −c_i(x_k, u_k)) along the returned prediction
  double step_length = 0.0;  ///< line-search step α of the last SQP iteration (1 = full step)
  double max_gap = 0.0;    ///< largest dynamics gap |RK4(x_k, u_k) − x_{k+1}|∞ of the returned nodes (0 in SS)
  double max_bound_violation = 0.0;  ///< largest excess over the velocity / rate boxes (m/s, rad/s) or below the
                                     ///< floor (m) on the nodes
  double max_tilt = 0.0;   ///< largest body-z angle from vertical on nodes 1..N (rad)
  double cost = 0.0;       ///< merit (objective incl. L1 penalties) of the returned prediction
  double thrust_N = 0.0;          ///< collective thrust k_τ Σ u0² (N)
  double thrust_normalized = 0.0; ///< thrust_N / max_thrust ∈ [0, 1]
  Eigen::Vector3d body_rates = Eigen::Vector3d::Zero();  ///< rad/s, ω_B of the predicted node x_1
};

class Nmpc {
 public:
  explicit Nmpc(const NmpcSettings& s);

  /// One control step. x0 = [p_T, v_T, q_TB (wxyz), ω_B]; x_ref (N+1)×13 or 1×13 (held over the horizon);
  /// obstacles K×3 (K ≤ max_obstacles) at the current time, velocities_T K×3 their velocities in T (0 rows:
  /// static in T). Never returns NaN: failures give the hover fallback with `ok = false`.
  const NmpcResult& solve(const StateVec& x0, const Eigen::Ref<const TrajX>& x_ref,
                          const Eigen::Ref<const PointsT>& obstacles_T,
                          const Eigen::Ref<const PointsT>& velocities_T);
  const NmpcResult& solve(const StateVec& x0, const Eigen::Ref<const TrajX>& x_ref,
                          const Eigen::Ref<const PointsT>& obstacles_T) {
    return solve(x0, x_ref, obstacles_T, PointsT(0, 3));
  }

  /// Soft floor p_z ≥ z_min (m, in T) on nodes 1..N from the next solve on, weighted like the boxes; −∞ turns it
  /// off (the default). Throws std::invalid_argument on NaN or +∞.
  void set_floor(double z_min);
  double floor() const { return z_floor_; }

  /// The orbit weight Q_o from the next solve on (the pipeline fades it with its goal's turn away from the line of
  /// sight). Throws std::invalid_argument unless finite and >= 0.
  void set_orbit_weight(double q_orbit);
  double orbit_weight() const { return s_.Q_orbit; }

  /// The model's mass (kg) from the next solve on: the hover-thrust estimate's effective mass θ̂·T_max/g
  /// (docs/control.md, "Thrust honesty"); the thrust command stays k_τ Σu² in the model's newtons. The hover input
  /// ū (u_ref = hover) follows. Throws std::invalid_argument unless finite and > 0.
  void set_mass(double mass_kg);
  double mass() const { return s_.model.mass; }

  /// The velocity of T's origin through the air (m/s, T axes; the target's velocity over the ground in still air)
  /// that the model's rotor drag acts on, v + c, from the next solve on, changing at `rate` (m/s², the target's
  /// acceleration the reference feeds forward) over the horizon: c(t) = c + rate·t, constant over each interval at
  /// its midpoint. Without drag in the model it changes nothing. Throws std::invalid_argument unless finite.
  void set_air_velocity(const Eigen::Vector3d& c_T, const Eigen::Vector3d& rate = Eigen::Vector3d::Zero());
  const Eigen::Vector3d& air_velocity() const { return s_.model.air_velocity; }
  /// The model's rotor drag (1/s per unit mass, body x = y and z) from the next solve on (the in-flight drag
  /// estimate). Throws std::invalid_argument unless finite and >= 0.
  void set_drag(double drag_xy, double drag_z);
  const Eigen::Vector3d& air_velocity_rate() const { return air_rate_; }

  /// Forget the warm start (next solve starts from ū).
  void reset();
  /// Replace the warm start (N×4).
  void set_warm_start(const Eigen::Ref<const TrajU>& U);

  const NmpcSettings& settings() const { return s_; }
  const NmpcResult& result() const { return res_; }
  const InputVec& u_ref() const { return u_bar_; }

 private:
  void linearize();
  /// The QP in δU at the nodes Xlin_: cost, input box, then the soft rows (CBF, velocity / rate boxes, tilt, floor).
  void build_qp(const Eigen::Ref<const TrajX>& x_ref);
  /// Node gradients w_k + W_k c_k (the Gauss-Newton model at δx_k = c_k) and W_k Γ (W_k = diag(Qx) + Q_o j jᵀ,
  /// j = ∇ v_y^B), k = 1..N.
  void node_gradients(const Eigen::Ref<const TrajX>& x_ref);
  /// H = 2 (Γᵀ W Γ + Qu), g = 2 (Γᵀ w + Qu (u − ū)); lower blocks i ≥ j then mirrored.
  void condense_cost();
  /// u_min ≤ u_k + δu_k ≤ u_max.
  void input_bounds();
  /// Row r of C: the Γ row of state component idx at node k (δx_k[idx] − c_k[idx] = Γ δU), zeros after node k.
  void state_row(int r, int k, int idx);
  /// Bounds cl ≤ C_r δU ≤ cu of row r, softened with the L1 weight rho.
  void set_soft_row(int r, double cl, double cu, double rho);
  /// Soft CBF rows from row r: c + ∂c/∂x (Γ δU + c_k) + ∂c/∂u δu_k ≥ 0, node k = 0..N−1. Return the next row.
  int cbf_rows(int r);
  /// Soft velocity / rate boxes on nodes 1..N: rows of Γ.
  int state_box_rows(int r);
  /// Soft tilt rows on nodes 1..N: r_z(q_k) + ∂r_z/∂q δq_k ≥ cos(tilt_max).
  int tilt_rows(int r);
  /// Soft floor rows on nodes 1..N: p_z,k + Γ δU ≥ z_floor.
  int floor_rows(int r);
  /// Exact-penalty merit φ(X, U): the OCP objective at the nodes (single shooting: X is first overwritten with
  /// the RK4 rollout from x0), plus ρ_d Σ‖d_k‖₁ in multiple shooting. Fills the report fields of `m`.
  struct Merit {
    double phi = 0.0, cbf_violation = 0.0, gap_l1 = 0.0, max_gap = 0.0, bound_violation = 0.0, max_tilt = 0.0;
  };
  Merit merit(const TrajU& U, TrajX& X, const Eigen::Ref<const TrajX>& x_ref) const;
  void check_inputs(const Eigen::Ref<const TrajX>& x_ref, const Eigen::Ref<const PointsT>& obstacles_T,
                    const Eigen::Ref<const PointsT>& velocities_T) const;
  /// The previous inputs (and nodes) moved shift_s along the horizon: the warm start.
  void shift_warm_start();
  /// SQP-RTI iterations from the merit `mer` of the current plan; `mer` ends as the accepted plan's.
  NmpcStatus sqp_iterations(const StateVec& x0, const Eigen::Ref<const TrajX>& x_ref, Merit& mer);
  /// Multiple shooting: the node steps δx_k = Γ δU + c_k of the QP's input step δU (into dX_).
  void node_steps(const Eigen::VectorXd& dU);
  /// Backtracking on the merit along the QP step (into U_tmp_, X_trial_); the trial's merit, its step length
  /// `alpha` and the largest input change `step`.
  Merit line_search(const Eigen::VectorXd& dU, double qp_objective, const Merit& mer, const StateVec& x0,
                    const Eigen::Ref<const TrajX>& x_ref, double& alpha, double& step);
  /// The obstacle point i at node k: s_i + w_i k dt.
  Eigen::Vector3d point_at(int i, int k) const;
  /// The model at time t of the horizon (its air velocity c + rate·t).
  QuadrotorParams model_at(double t) const;
  void rollout(const TrajU& U, TrajX& X) const;
  void fallback(const StateVec& x0, NmpcStatus st);
  void command();
  auto G(int k, int j) { return G_.block<kNx, kNu>(kNx * (k - 1), kNu * j); }    ///< ∂x_k/∂u_j, k ≥ 1
  auto WG(int k, int j) { return WG_.block<kNx, kNu>(kNx * (k - 1), kNu * j); }

  NmpcSettings s_;
  int N_;
  Eigen::Vector3d air_rate_ = Eigen::Vector3d::Zero();  ///< dc/dt over the horizon (set_air_velocity)
  InputVec u_bar_;
  TrajU U_, U_tmp_;
  TrajX Xlin_, X_trial_, X_tmp_;
  PointsT obs_, vel_;   ///< this call's obstacle points and their velocities (K×3, preallocated to max_obstacles)
  int K_ = 0;
  std::vector<MatA> A_;
  std::vector<MatB> B_;
  Eigen::MatrixXd G_, WG_;
  Eigen::Matrix<double, kNx, Eigen::Dynamic> w_;  ///< cost gradient per node (columns 1..N)
  Eigen::Matrix<double, kNx, Eigen::Dynamic> d_;  ///< dynamics gaps d_k = RK4(x_k, u_k) − x_{k+1} (columns 0..N−1)
  Eigen::Matrix<double, kNx, Eigen::Dynamic> c_;  ///< δx_k at δU = 0: the propagated gaps (columns 0..N, c_0 = 0)
  Eigen::Matrix<double, kNx, Eigen::Dynamic> dX_; ///< node steps δx_k of the QP solution (columns 0..N)
  DenseQpSolver qp_solver_;
  QpProblem qp_;
  int n_cbf_rows_ = 0;
  double z_floor_ = -std::numeric_limits<double>::infinity();
  bool warm_ = false;
  bool nodes_valid_ = false;  ///< the nodes Xlin_ belong to U_ (false: roll out before the first iteration)
  NmpcResult res_;
};

}  // namespace control
}  // namespace nova
