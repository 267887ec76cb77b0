#include "nova/control/qp.hpp"

#include <cmath>
#include <limits>
#include <stdexcept>

namespace nova {
namespace control {

namespace {
constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kEps = 1e-14;
}  // namespace

const char* to_string(QpStatus s) {
  switch (s) {
    case QpStatus::Solved: return "solved";
    case QpStatus::MaxIterations: return "max_iterations";
    case QpStatus::Infeasible: return "infeasible";
    case QpStatus::NotConvex: return "not_convex";
    case QpStatus::NonFinite: return "non_finite";
  }
  return "unknown";
}

void DenseQpSolver::init(int n, int m_max, const QpSettings& s) {
  if (n < 1 || m_max < 0) throw std::invalid_argument("DenseQpSolver needs n >= 1 and m_max >= 0");
  if (s.max_iterations < 1) throw std::invalid_argument("QpSettings.max_iterations must be >= 1");
  n_ = n;
  m_max_ = m_max;
  settings_ = s;
  llt_ = Eigen::LLT<Eigen::MatrixXd>(n);
  J_.resize(n, n);
  R_.resize(n, n);
  z_.resize(n);
  d_.resize(n);
  zstep_.resize(n);
  geff_.resize(n);
  r_.resize(n);
  u_.resize(n);
  Cz_.resize(m_max);
  row_norm_.resize(m_max);
  act_idx_.resize(n);
  act_code_.resize(n);
  active_pos_.resize(n + m_max);
  sat_.resize(m_max);
  sat_.setZero();
  last_m_ = -1;
  res_.z.resize(n);
  res_.y_box.resize(n);
  res_.y_row.resize(m_max);
}

QpProblem DenseQpSolver::make_problem() const {
  QpProblem p;
  p.H = Eigen::MatrixXd::Identity(n_, n_);
  p.g = Eigen::VectorXd::Zero(n_);
  p.lb = Eigen::VectorXd::Constant(n_, -kInf);
  p.ub = Eigen::VectorXd::Constant(n_, kInf);
  p.C = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>::Zero(m_max_, n_);
  p.cl = Eigen::VectorXd::Constant(m_max_, -kInf);
  p.cu = Eigen::VectorXd::Constant(m_max_, kInf);
  p.rho = Eigen::VectorXd::Constant(m_max_, kInf);
  p.m = 0;
  return p;
}

double DenseQpSolver::cand_sigma_beta(int idx, int code, double& beta) const {
  const QpProblem& qp = *qp_;
  if (idx < n_) {
    beta = code > 0 ? qp.lb[idx] : qp.ub[idx];
    return code > 0 ? 1.0 : -1.0;
  }
  const int i = idx - n_;
  switch (code) {
    case 1: beta = qp.cl[i]; return 1.0;
    case -1: beta = qp.cu[i]; return -1.0;
    case 2: beta = qp.cl[i]; return -1.0;
    default: beta = qp.cu[i]; return 1.0;
  }
}

double DenseQpSolver::cand_slack(int idx, int code) const {
  double beta;
  const double sigma = cand_sigma_beta(idx, code, beta);
  const double az = idx < n_ ? z_[idx] : Cz_[idx - n_];
  return sigma * (az - beta);
}

void DenseQpSolver::cand_Jt(int idx, double sigma, Eigen::VectorXd& d) const {
  if (idx < n_) {
    for (int j = 0; j < n_; ++j) d[j] = sigma * J_(idx, j);
    return;
  }
  const double* a = qp_->C.row(idx - n_).data();
  for (int j = 0; j < n_; ++j) {
    const double* Jc = J_.col(j).data();
    double s = 0.0;
    for (int k = 0; k < n_; ++k) s += Jc[k] * a[k];
    d[j] = sigma * s;
  }
}

double DenseQpSolver::cand_rho(int idx) const { return idx < n_ ? kInf : qp_->rho[idx - n_]; }

// Append the constraint whose Jᵀa is in d_: rotate d_(q+1:) to zero (columns of J follow), R(:, q) = d_(0:q).
bool DenseQpSolver::add_active(int idx, int code, double mult) {
  for (int j = n_ - 1; j > q_; --j) {
    double cc = d_[j - 1], ss = d_[j];
    const double h = std::hypot(cc, ss);
    if (h < kEps) continue;
    d_[j] = 0.0;
    ss /= h;
    cc /= h;
    if (cc < 0.0) {
      cc = -cc;
      ss = -ss;
      d_[j - 1] = -h;
    } else {
      d_[j - 1] = h;
    }
    const double xny = ss / (1.0 + cc);
    double* a = J_.col(j - 1).data();
    double* b = J_.col(j).data();
    for (int k = 0; k < n_; ++k) {
      const double t1 = a[k], t2 = b[k];
      a[k] = t1 * cc + t2 * ss;
      b[k] = xny * (t1 + a[k]) - t2;
    }
  }
  if (std::abs(d_[q_]) <= 1e-12 * R_norm_) return false;  // linearly dependent on the active set
  for (int k = 0; k <= q_; ++k) R_(k, q_) = d_[k];
  R_norm_ = std::max(R_norm_, std::abs(d_[q_]));
  act_idx_[q_] = idx;
  act_code_[q_] = code;
  u_[q_] = mult;
  active_pos_[idx] = q_;
  ++q_;
  return true;
}

// Remove active entry `pos`, restore R upper triangular with Givens rotations on rows (j, j+1).
void DenseQpSolver::drop_active(int pos) {
  active_pos_[act_idx_[pos]] = -1;
  for (int j = pos; j < q_ - 1; ++j) {
    act_idx_[j] = act_idx_[j + 1];
    act_code_[j] = act_code_[j + 1];
    u_[j] = u_[j + 1];
    active_pos_[act_idx_[j]] = j;
    for (int k = 0; k < n_; ++k) R_(k, j) = R_(k, j + 1);
  }
  --q_;
  for (int j = pos; j < q_; ++j) {
    double cc = R_(j, j), ss = R_(j + 1, j);
    const double h = std::hypot(cc, ss);
    if (h < kEps) continue;
    cc /= h;
    ss /= h;
    R_(j + 1, j) = 0.0;
    if (cc < 0.0) {
      R_(j, j) = -h;
      cc = -cc;
      ss = -ss;
    } else {
      R_(j, j) = h;
    }
    const double xny = ss / (1.0 + cc);
    for (int k = j + 1; k < q_; ++k) {
      const double t1 = R_(j, k), t2 = R_(j + 1, k);
      R_(j, k) = t1 * cc + t2 * ss;
      R_(j + 1, k) = xny * (t1 + R_(j, k)) - t2;
    }
    double* a = J_.col(j).data();
    double* b = J_.col(j + 1).data();
    for (int k = 0; k < n_; ++k) {
      const double t1 = a[k], t2 = b[k];
      a[k] = t1 * cc + t2 * ss;
      b[k] = xny * (a[k] + t1) - t2;
    }
  }
}

// A soft row whose multiplier reached ρ: its force becomes part of the data and its reversed side the candidate.
void DenseQpSolver::toggle_saturation(int idx, int code) {
  const int i = idx - n_;
  if (code == 1) sat_[i] = 1;
  else if (code == -1) sat_[i] = -1;
  else sat_[i] = 0;
}

QpStatus DenseQpSolver::check_problem(const QpProblem& qp) {
  const int m = qp.m;
  if (!qp.H.allFinite() || !qp.g.allFinite() || !qp.C.topRows(m).allFinite()) return QpStatus::NonFinite;
  for (int i = 0; i < n_; ++i) {
    if (std::isnan(qp.lb[i]) || std::isnan(qp.ub[i])) return QpStatus::NonFinite;
    if (qp.lb[i] > qp.ub[i]) return QpStatus::Infeasible;
  }
  for (int i = 0; i < m; ++i) {
    if (std::isnan(qp.cl[i]) || std::isnan(qp.cu[i]) || std::isnan(qp.rho[i])) return QpStatus::NonFinite;
    if (qp.cl[i] > qp.cu[i]) return QpStatus::Infeasible;
    const double nr = qp.C.row(i).norm();
    row_norm_[i] = nr > kEps ? nr : 1.0;
  }
  return QpStatus::Solved;
}

bool DenseQpSolver::start_unconstrained(const QpProblem& qp, bool warm_start) {
  const int m = qp.m;
  llt_.compute(qp.H);
  if (llt_.info() != Eigen::Success) return false;
  J_.setIdentity();
  llt_.matrixU().solveInPlace(J_);  // J = L⁻ᵀ
  // Saturated soft rows add their fixed force: g_eff = g − Σ ρ_i sat_i C_iᵀ; z = −H⁻¹ g_eff = −J Jᵀ g_eff.
  if (!warm_start || last_m_ != m) sat_.head(m).setZero();
  geff_ = qp.g;
  for (int i = 0; i < m; ++i) {
    if (sat_[i] != 0 && !(std::isfinite(qp.rho[i]) && std::isfinite(sat_[i] > 0 ? qp.cl[i] : qp.cu[i]))) sat_[i] = 0;
    if (sat_[i] != 0) geff_.noalias() -= (sat_[i] * qp.rho[i]) * qp.C.row(i).transpose();
  }
  last_m_ = m;
  d_.noalias() = J_.transpose() * geff_;
  z_.noalias() = -J_ * d_;
  q_ = 0;
  R_norm_ = 1.0;
  active_pos_.setConstant(-1);
  return true;
}

int DenseQpSolver::most_violated(const QpProblem& qp, int& pcode) {
  // Residuals scaled by the row norm; only violations beyond the feasibility tolerance count.
  const int m = qp.m;
  if (m > 0) Cz_.head(m).noalias() = qp.C.topRows(m) * z_;
  int p = -1;
  double worst = -settings_.feasibility_tol;
  for (int i = 0; i < n_; ++i) {
    if (active_pos_[i] >= 0) continue;
    const double sl = z_[i] - qp.lb[i], su = qp.ub[i] - z_[i];
    if (sl < worst) { worst = sl; p = i; pcode = 1; }
    if (su < worst) { worst = su; p = i; pcode = -1; }
  }
  for (int i = 0; i < m; ++i) {
    if (active_pos_[n_ + i] >= 0) continue;
    const double inv = 1.0 / row_norm_[i];
    if (sat_[i] == 0) {
      const double sl = (Cz_[i] - qp.cl[i]) * inv, su = (qp.cu[i] - Cz_[i]) * inv;
      if (sl < worst) { worst = sl; p = n_ + i; pcode = 1; }
      if (su < worst) { worst = su; p = n_ + i; pcode = -1; }
    } else if (sat_[i] == 1) {
      const double s = (qp.cl[i] - Cz_[i]) * inv;
      if (s < worst) { worst = s; p = n_ + i; pcode = 2; }
    } else {
      const double s = (Cz_[i] - qp.cu[i]) * inv;
      if (s < worst) { worst = s; p = n_ + i; pcode = -2; }
    }
  }
  return p;
}

bool DenseQpSolver::satisfy(const QpProblem& qp, int p, int pcode, int& iter) {
  double beta;
  const double sigma = cand_sigma_beta(p, pcode, beta);
  const double rho_p = cand_rho(p);
  double u_plus = 0.0;
  while (true) {
    if (++iter > settings_.max_iterations) return true;
    cand_Jt(p, sigma, d_);
    // primal direction z_step = J(:, q:) d(q:), dual direction r = R⁻¹ d(0:q)
    zstep_.setZero();
    double den = 0.0;
    for (int j = q_; j < n_; ++j) {
      const double dj = d_[j];
      den += dj * dj;
      if (dj != 0.0) zstep_ += dj * J_.col(j);
    }
    for (int i = q_ - 1; i >= 0; --i) {
      double s = d_[i];
      for (int j = i + 1; j < q_; ++j) s -= R_(i, j) * r_[j];
      r_[i] = s / R_(i, i);
    }
    const double slack_p = sigma * ((p < n_ ? z_[p] : qp.C.row(p - n_).dot(z_)) - beta);
    double t_drop = kInf, t_sat = kInf;
    int k_drop = -1, k_sat = -1;
    for (int j = 0; j < q_; ++j) {
      if (r_[j] > kEps) {
        const double t = u_[j] / r_[j];
        if (t < t_drop) { t_drop = t; k_drop = j; }
      } else if (r_[j] < -kEps) {
        const double rj = cand_rho(act_idx_[j]);
        if (std::isfinite(rj)) {
          const double t = (rj - u_[j]) / (-r_[j]);
          if (t < t_sat) { t_sat = t; k_sat = j; }
        }
      }
    }
    const double t_psat = std::isfinite(rho_p) ? std::max(0.0, rho_p - u_plus) : kInf;
    const double dnorm2 = d_.squaredNorm();
    const double t_full = den > 1e-20 * std::max(1.0, dnorm2) ? std::max(0.0, -slack_p / den) : kInf;
    const double t = std::min(std::min(t_drop, t_sat), std::min(t_psat, t_full));
    if (!std::isfinite(t)) return false;
    if (std::isfinite(t_full)) z_ += t * zstep_;
    for (int j = 0; j < q_; ++j) u_[j] -= t * r_[j];
    u_plus += t;

    if (t == t_full) {
      add_active(p, pcode, u_plus);  // false: numerically dependent, treated as satisfied
      return true;
    }
    if (t == t_psat) {
      toggle_saturation(p, pcode);
      return true;
    }
    if (t == t_drop) {
      u_[k_drop] = 0.0;
      drop_active(k_drop);
    } else {  // an active soft row saturates
      const int idx = act_idx_[k_sat], code = act_code_[k_sat];
      drop_active(k_sat);
      toggle_saturation(idx, code);
    }
  }
}

void DenseQpSolver::write_result(const QpProblem& qp, QpStatus status, int iter) {
  const int m = qp.m;
  res_.status = status;
  res_.iterations = iter;
  res_.active = q_;
  res_.z = z_;
  for (int i = 0; i < m; ++i) res_.y_row[i] = sat_[i] == 1 ? qp.rho[i] : (sat_[i] == -1 ? -qp.rho[i] : 0.0);
  for (int j = 0; j < q_; ++j) {
    const int idx = act_idx_[j], code = act_code_[j];
    const double sgn = (code == 1 || code == -2) ? 1.0 : -1.0;
    if (idx < n_) res_.y_box[idx] = sgn * u_[j];
    else res_.y_row[idx - n_] += sgn * u_[j];
  }
  if (status == QpStatus::Solved) {
    for (int i = 0; i < n_; ++i) res_.z[i] = std::min(std::max(res_.z[i], qp.lb[i]), qp.ub[i]);
  }
  d_.noalias() = qp.H.selfadjointView<Eigen::Lower>() * res_.z;
  double obj = 0.5 * res_.z.dot(d_) + qp.g.dot(res_.z);
  if (m > 0) Cz_.head(m).noalias() = qp.C.topRows(m) * res_.z;
  for (int i = 0; i < m; ++i) {
    if (!std::isfinite(qp.rho[i])) continue;
    const double v = std::max(0.0, std::max(qp.cl[i] - Cz_[i], Cz_[i] - qp.cu[i]));
    obj += qp.rho[i] * v;
  }
  res_.objective = obj;
}

const QpResult& DenseQpSolver::solve(const QpProblem& qp, bool warm_start) {
  if (qp.H.rows() != n_ || qp.H.cols() != n_ || qp.g.size() != n_ || qp.lb.size() != n_ || qp.ub.size() != n_ ||
      qp.C.cols() != n_ || qp.C.rows() < qp.m || qp.m > m_max_ || qp.m < 0 || qp.cl.size() < qp.m ||
      qp.cu.size() < qp.m || qp.rho.size() < qp.m) {
    throw std::invalid_argument("QpProblem sizes do not match DenseQpSolver::init(n, m_max)");
  }
  qp_ = &qp;
  res_.iterations = 0;
  res_.active = 0;
  res_.objective = 0.0;
  res_.z.setZero();
  res_.y_box.setZero();
  res_.y_row.setZero();
  res_.status = check_problem(qp);
  if (res_.status != QpStatus::Solved) return res_;
  if (!start_unconstrained(qp, warm_start)) {
    res_.status = QpStatus::NotConvex;
    return res_;
  }
  // Dual active set (Goldfarb–Idnani): add the most violated constraint until none is left.
  int iter = 0;
  QpStatus status = QpStatus::Solved;
  for (int pcode = 0, p = most_violated(qp, pcode); p >= 0; p = most_violated(qp, pcode)) {
    if (!satisfy(qp, p, pcode, iter)) {
      status = QpStatus::Infeasible;
      break;
    }
    if (iter > settings_.max_iterations) {
      iter = settings_.max_iterations;
      status = QpStatus::MaxIterations;
      break;
    }
  }
  write_result(qp, status, iter);
  return res_;
}

}  // namespace control
}  // namespace nova
