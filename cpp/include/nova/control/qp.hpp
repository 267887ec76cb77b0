#pragma once
/// Dense strictly convex QP with box bounds, general two-sided rows and exact (L1) soft rows:
///
///   min_z  ½ zᵀH z + gᵀz + Σ_i ρ_i · dist(C_i z, [cl_i, cu_i])      (ρ_i = +inf: hard row)
///   s.t.   lb ≤ z ≤ ub,
///
/// solved by a dual active-set method (Goldfarb–Idnani 1983: H = L Lᵀ, the active normals kept in the
/// factorisation J = L⁻ᵀ Q, R upper triangular, updated by Givens rotations). Soft rows are the box-constrained
/// dual 0 ≤ y_i ≤ ρ_i: a multiplier reaching ρ_i "saturates" the row, which then adds the fixed force ρ_i ∇ to the
/// gradient and enters with its reversed inequality. Bounds may be ±inf (or any huge finite value); they are only
/// ever compared, never used in arithmetic with other bounds.
///
/// Multipliers y (returned for box and rows): y > 0 on an active lower side, y < 0 on an active upper side, so
/// that at the solution  H z + g − y_box − Cᵀ y_row = 0.

#include <Eigen/Cholesky>
#include <Eigen/Core>

namespace nova {
namespace control {

enum class QpStatus {
  Solved = 0,         ///< all KKT conditions hold to tolerance
  MaxIterations = 1,  ///< iteration cap reached: z is NOT a solution
  Infeasible = 2,     ///< the hard rows and bounds admit no point
  NotConvex = 3,      ///< H not positive definite
  NonFinite = 4,      ///< NaN/inf in H, g or C
};

const char* to_string(QpStatus s);

struct QpSettings {
  int max_iterations = 2000;   ///< active-set changes (adds, drops, saturations) per solve
  double feasibility_tol = 1e-9;  ///< on row residuals scaled by the row norm
};

/// Problem data; sized by `DenseQpSolver::init` (n variables, up to m_max rows), rows in use set by `m`.
struct QpProblem {
  Eigen::MatrixXd H;               ///< n×n, symmetric positive definite (lower triangle read)
  Eigen::VectorXd g;               ///< n
  Eigen::VectorXd lb, ub;          ///< n, box (±inf allowed)
  Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> C;  ///< m_max×n, first m rows used
  Eigen::VectorXd cl, cu;          ///< m_max
  Eigen::VectorXd rho;             ///< m_max, L1 weight per row; +inf = hard
  int m = 0;
};

struct QpResult {
  Eigen::VectorXd z;       ///< n
  Eigen::VectorXd y_box;   ///< n
  Eigen::VectorXd y_row;   ///< m_max (first m used)
  QpStatus status = QpStatus::MaxIterations;
  int iterations = 0;
  int active = 0;          ///< size of the final active set
  double objective = 0.0;  ///< ½zᵀHz + gᵀz + Σ ρ_i · violation_i
};

class DenseQpSolver {
 public:
  DenseQpSolver() = default;
  DenseQpSolver(int n, int m_max, const QpSettings& s = {}) { init(n, m_max, s); }

  /// Allocate every workspace; `solve` does not allocate afterwards.
  void init(int n, int m_max, const QpSettings& s = {});

  /// A zeroed problem of the right sizes (H = I, bounds ±inf, all rows hard) to fill in.
  QpProblem make_problem() const;

  /// Solve `qp` (its first qp.m rows). With `warm_start`, the soft rows saturated at the end of the previous
  /// solve start saturated (their multipliers at ρ: a valid dual start, so this only saves iterations when the
  /// rows keep their meaning between calls). Not thread-safe per instance.
  const QpResult& solve(const QpProblem& qp, bool warm_start = false);

  const QpResult& result() const { return res_; }
  int n() const { return n_; }
  int m_max() const { return m_max_; }

 private:
  // A one-sided candidate constraint σ·(a·z) ≥ σ·β: idx < n is box variable idx (a = e_idx), otherwise row
  // idx − n (a = C_row). code +1: lower side (σ = +1, β = lower), −1: upper side (σ = −1, β = upper);
  // +2 / −2: the reversed lower / upper side of a saturated soft row (σ = −1, β = cl / σ = +1, β = cu).
  double cand_slack(int idx, int code) const;  ///< σ(a·z − β), uses Cz_
  double cand_sigma_beta(int idx, int code, double& beta) const;
  void cand_Jt(int idx, double sigma, Eigen::VectorXd& d) const;  ///< d = Jᵀ (σ a)
  double cand_rho(int idx) const;
  /// NonFinite / Infeasible inputs, else Solved (and the row norms set).
  QpStatus check_problem(const QpProblem& qp);
  /// The unconstrained minimiser (saturated soft rows' forces included) and an empty active set; false if H is
  /// not positive definite.
  bool start_unconstrained(const QpProblem& qp, bool warm_start);
  /// The most violated inactive one-sided constraint beyond the tolerance (its code in pcode), −1 if none.
  int most_violated(const QpProblem& qp, int& pcode);
  /// Steps until candidate p is satisfied (added, or its soft row saturated), dropping or saturating active
  /// constraints on the way; counts iterations in `iter`. False when the problem is infeasible.
  bool satisfy(const QpProblem& qp, int p, int pcode, int& iter);
  void write_result(const QpProblem& qp, QpStatus status, int iter);
  bool add_active(int idx, int code, double mult);
  void drop_active(int pos);
  void toggle_saturation(int idx, int code);

  int n_ = 0, m_max_ = 0;
  QpSettings settings_;
  const QpProblem* qp_ = nullptr;
  Eigen::LLT<Eigen::MatrixXd> llt_;
  Eigen::MatrixXd J_, R_;
  Eigen::VectorXd z_, d_, zstep_, r_, u_, Cz_, row_norm_, geff_;
  Eigen::VectorXi act_idx_, act_code_, active_pos_;
  Eigen::VectorXi sat_;  ///< per row: 0 normal, +1 lower side saturated (force +ρ), −1 upper side saturated
  int q_ = 0;
  int last_m_ = -1;
  double R_norm_ = 1.0;
  QpResult res_;
};

}  // namespace control
}  // namespace nova
