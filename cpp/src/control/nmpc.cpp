#include "nova/control/nmpc.hpp"

#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

namespace nova {
namespace control {

namespace {
constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kPi = 3.141592653589793;
constexpr int kBoundIdx[6] = {kIv, kIv + 1, kIv + 2, kIw, kIw + 1, kIw + 2};
/// Rounding level of the merit, per unit of |φ| + ρ_d‖X‖₁: each node and RK4 gap is rounded to ~ε|x| and enters φ
/// through ρ_d|gap|. A trial worse by less than that is not worse (IPOPT relaxes its Armijo test likewise): at an
/// equilibrium the predicted decrease is ≈ 0 and the merit change pure rounding, which must not decide the step.
constexpr double kMeritRoundoff = 64.0 * std::numeric_limits<double>::epsilon();
}  // namespace

const char* to_string(NmpcStatus s) {
  switch (s) {
    case NmpcStatus::Success: return "success";
    case NmpcStatus::QpMaxIterations: return "qp_max_iterations";
    case NmpcStatus::QpInfeasible: return "qp_infeasible";
    case NmpcStatus::QpFailed: return "qp_failed";
    case NmpcStatus::NonFinite: return "non_finite";
  }
  return "unknown";
}

void NmpcSettings::validate() const {
  model.validate();
  auto fail = [](const std::string& m) { throw std::invalid_argument(m); };
  auto pos = [](double v) { return std::isfinite(v) && v > 0.0; };
  if (horizon < 1 || horizon > 100) fail("horizon must be in [1, 100], got " + std::to_string(horizon));
  if (!pos(dt)) fail("dt must be finite and > 0 s, got " + std::to_string(dt));
  if (!Qx.allFinite() || (Qx.array() < 0).any()) fail("Qx entries must be finite and >= 0");
  if (!Qu.allFinite() || (Qu.array() <= 0).any()) fail("Qu entries must be finite and > 0 (the QP needs H > 0)");
  if (!std::isfinite(Q_orbit) || Q_orbit < 0) fail("Q_orbit must be finite and >= 0");
  if (!pos(v_max) || !pos(omega_max)) fail("v_max and omega_max must be finite and > 0");
  if (!pos(cbf_lambda)) fail("cbf_lambda must be finite and > 0");
  if (!std::isfinite(cbf_radius) || cbf_radius < 0) fail("cbf_radius must be finite and >= 0 m");
  if (!pos(slack_weight)) fail("slack_weight must be finite and > 0");
  if (!pos(state_bound_weight)) fail("state_bound_weight must be finite and > 0");
  if (!(tilt_max > 0.0 && tilt_max <= 3.141592653589793 + 1e-12))
    fail("tilt_max must be in (0, pi] rad, got " + std::to_string(tilt_max));
  if (!pos(gap_weight)) fail("gap_weight must be finite and > 0");
  if (max_iterations < 1) fail("max_iterations must be >= 1");
  if (!(step_tol >= 0)) fail("step_tol must be >= 0");
  if (max_obstacles < 0 || max_obstacles > 100) fail("max_obstacles must be in [0, 100]");
  if (!std::isfinite(shift_s) || shift_s < 0) fail("shift_s must be finite and >= 0 s");
  if (line_search_steps < 0 || line_search_steps > 60) fail("line_search_steps must be in [0, 60]");
  if (qp.max_iterations < 1) fail("qp.max_iterations must be >= 1");
}

Nmpc::Nmpc(const NmpcSettings& s) : s_(s), N_(s.horizon) {
  s_.validate();
  const int n = kNu * N_;
  n_cbf_rows_ = s_.max_obstacles * N_;
  const int m_max = n_cbf_rows_ + 8 * N_;
  u_bar_ = s_.u_ref == InputReference::Hover ? InputVec::Constant(s_.model.hover_input()) : InputVec::Zero();
  U_.resize(N_, kNu);
  U_tmp_.resize(N_, kNu);
  Xlin_.resize(N_ + 1, kNx);
  X_trial_.resize(N_ + 1, kNx);
  X_tmp_.resize(N_ + 1, kNx);
  obs_.resize(s_.max_obstacles, 3);
  vel_.resize(s_.max_obstacles, 3);
  A_.resize(N_);
  B_.resize(N_);
  G_ = Eigen::MatrixXd::Zero(kNx * N_, n);
  WG_ = Eigen::MatrixXd::Zero(kNx * N_, n);
  w_ = Eigen::Matrix<double, kNx, Eigen::Dynamic>::Zero(kNx, N_ + 1);
  d_ = Eigen::Matrix<double, kNx, Eigen::Dynamic>::Zero(kNx, N_);
  c_ = Eigen::Matrix<double, kNx, Eigen::Dynamic>::Zero(kNx, N_ + 1);
  dX_ = Eigen::Matrix<double, kNx, Eigen::Dynamic>::Zero(kNx, N_ + 1);
  qp_solver_.init(n, m_max, s_.qp);
  qp_ = qp_solver_.make_problem();
  res_.X.resize(N_ + 1, kNx);
  res_.U.resize(N_, kNu);
  reset();
}

void Nmpc::reset() {
  const double uh = std::min(std::max(s_.model.hover_input(), s_.model.u_min), s_.model.u_max);
  U_.setConstant(uh);
  warm_ = false;
  nodes_valid_ = false;
}

void Nmpc::set_floor(double z_min) {
  if (std::isnan(z_min) || z_min == kInf) throw std::invalid_argument("floor must be finite or -inf m");
  z_floor_ = z_min;
}

void Nmpc::set_orbit_weight(double q_orbit) {
  if (!std::isfinite(q_orbit) || q_orbit < 0.0) throw std::invalid_argument("Q_orbit must be finite and >= 0");
  s_.Q_orbit = q_orbit;
}

void Nmpc::set_mass(double mass_kg) {
  if (!std::isfinite(mass_kg) || mass_kg <= 0.0) throw std::invalid_argument("mass must be finite and > 0 kg");
  s_.model.mass = mass_kg;
  if (s_.u_ref == InputReference::Hover) u_bar_ = InputVec::Constant(s_.model.hover_input());
}

void Nmpc::set_air_velocity(const Eigen::Vector3d& c_T, const Eigen::Vector3d& rate) {
  if (!c_T.allFinite() || !rate.allFinite()) throw std::invalid_argument("air velocity and its rate must be finite");
  s_.model.air_velocity = c_T;
  air_rate_ = rate;
}

void Nmpc::set_drag(double drag_xy, double drag_z) {
  if (!(std::isfinite(drag_xy) && drag_xy >= 0.0 && std::isfinite(drag_z) && drag_z >= 0.0))
    throw std::invalid_argument("rotor drag must be finite and >= 0 (1/s)");
  s_.model.drag_xy = drag_xy;
  s_.model.drag_z = drag_z;
}

QuadrotorParams Nmpc::model_at(double t) const {
  QuadrotorParams P = s_.model;
  if (P.has_drag()) P.air_velocity += t * air_rate_;
  return P;
}

void Nmpc::set_warm_start(const Eigen::Ref<const TrajU>& U) {
  if (U.rows() != N_) throw std::invalid_argument("warm start must have N = " + std::to_string(N_) + " rows");
  if (!U.allFinite()) throw std::invalid_argument("warm start must be finite");
  U_ = U.cwiseMax(s_.model.u_min).cwiseMin(s_.model.u_max);
  warm_ = true;
  nodes_valid_ = false;
}

Eigen::Vector3d Nmpc::point_at(int i, int k) const {
  return obs_.row(i).transpose() + (k * s_.dt) * vel_.row(i).transpose();
}

void Nmpc::rollout(const TrajU& U, TrajX& X) const {
  for (int k = 0; k < N_; ++k)
    X.row(k + 1) = rk4_step(X.row(k).transpose(), U.row(k).transpose(), s_.dt, model_at((k + 0.5) * s_.dt));
}

void Nmpc::linearize() {
  c_.col(0).setZero();
  for (int k = 0; k < N_; ++k) {
    StateVec xn;
    rk4_step_sensitivities(Xlin_.row(k).transpose(), U_.row(k).transpose(), s_.dt, model_at((k + 0.5) * s_.dt), xn,
                           A_[k], B_[k]);
    if (s_.multiple_shooting) {
      d_.col(k) = xn - Xlin_.row(k + 1).transpose();
      c_.col(k + 1).noalias() = A_[k] * c_.col(k);
      c_.col(k + 1) += d_.col(k);
    } else {
      Xlin_.row(k + 1) = xn.transpose();
      d_.col(k).setZero();
      c_.col(k + 1).setZero();
    }
  }
  // Γ_{k,j} = ∂x_k/∂u_j: Γ_{j+1,j} = B_j, Γ_{k+1,j} = A_k Γ_{k,j}
  for (int k = 1; k <= N_; ++k) {
    G(k, k - 1) = B_[k - 1];
    for (int j = 0; j < k - 1; ++j) G(k, j).noalias() = A_[k - 1] * G(k - 1, j);
  }
}

void Nmpc::node_gradients(const Eigen::Ref<const TrajX>& x_ref) {
  const bool ref_const = x_ref.rows() == 1;
  const auto& Qx = s_.Qx;
  const double Qo = s_.Q_orbit;
  for (int k = 1; k <= N_; ++k) {
    const StateVec xk = Xlin_.row(k).transpose();
    const StateVec xr = x_ref.row(ref_const ? 0 : k).transpose();
    const StateVec ck = c_.col(k);
    StateVec jo;
    const double vy = body_lateral_velocity(xk, &jo);
    w_.col(k) = Qx.cwiseProduct(xk - xr + ck) + (Qo * (vy + jo.dot(ck))) * jo;
    for (int j = 0; j < k; ++j) {
      const Eigen::Matrix<double, kNx, kNu> Gkj = G(k, j);
      const Eigen::Matrix<double, 1, kNu> jG = jo.transpose() * Gkj;
      WG(k, j).noalias() = Qx.asDiagonal() * Gkj;
      WG(k, j).noalias() += (Qo * jo) * jG;
    }
  }
}

void Nmpc::condense_cost() {
  for (int j = 0; j < N_; ++j) {
    for (int i = j; i < N_; ++i) {
      Eigen::Matrix<double, kNu, kNu> Hij = Eigen::Matrix<double, kNu, kNu>::Zero();
      for (int k = i + 1; k <= N_; ++k) Hij.noalias() += G(k, i).transpose() * WG(k, j);
      if (i == j) Hij.diagonal() += s_.Qu;
      qp_.H.block<kNu, kNu>(kNu * i, kNu * j) = 2.0 * Hij;
      if (i != j) qp_.H.block<kNu, kNu>(kNu * j, kNu * i) = 2.0 * Hij.transpose();
    }
    InputVec gj = s_.Qu.cwiseProduct(U_.row(j).transpose() - u_bar_);
    for (int k = j + 1; k <= N_; ++k) gj.noalias() += G(k, j).transpose() * w_.col(k);
    qp_.g.segment<kNu>(kNu * j) = 2.0 * gj;
  }
}

void Nmpc::input_bounds() {
  for (int j = 0; j < N_; ++j) {
    for (int i = 0; i < kNu; ++i) {
      qp_.lb[kNu * j + i] = s_.model.u_min - U_(j, i);
      qp_.ub[kNu * j + i] = s_.model.u_max - U_(j, i);
    }
  }
}

void Nmpc::set_soft_row(int r, double cl, double cu, double rho) {
  qp_.cl[r] = cl;
  qp_.cu[r] = cu;
  qp_.rho[r] = rho;
}

void Nmpc::state_row(int r, int k, int idx) {
  auto row = qp_.C.row(r);
  for (int j = 0; j < k; ++j) row.segment<kNu>(kNu * j) = G_.block<1, kNu>(kNx * (k - 1) + idx, kNu * j);
  row.tail(kNu * N_ - kNu * k).setZero();
}

int Nmpc::cbf_rows(int r) {
  const int n = kNu * N_;
  for (int k = 0; k < N_; ++k) {
    const StateVec xk = Xlin_.row(k).transpose();
    const InputVec uk = U_.row(k).transpose();
    const QuadrotorParams Pk = model_at(k * s_.dt);
    for (int i = 0; i < K_; ++i) {
      StateVec cx;
      InputVec cu;
      const CbfTerms t = cbf_terms(s_.cbf_form, xk, uk, point_at(i, k), Pk, s_.cbf_lambda, s_.cbf_radius,
                                   &cx, &cu, vel_.row(i).transpose());
      auto row = qp_.C.row(r);
      for (int j = 0; j < k; ++j) row.segment<kNu>(kNu * j).noalias() = cx.transpose() * G(k, j);
      row.segment<kNu>(kNu * k) = cu.transpose();
      row.tail(n - kNu * (k + 1)).setZero();
      set_soft_row(r, -t.c - cx.dot(c_.col(k)), kInf, s_.slack_weight);
      ++r;
    }
  }
  return r;
}

int Nmpc::state_box_rows(int r) {
  for (int k = 1; k <= N_; ++k) {
    for (int b = 0; b < 6; ++b) {
      const int idx = kBoundIdx[b];
      const double lim = b < 3 ? s_.v_max : s_.omega_max;
      state_row(r, k, idx);
      const double x_at_zero = Xlin_(k, idx) + c_(idx, k);
      set_soft_row(r, -lim - x_at_zero, lim - x_at_zero, s_.state_bound_weight);
      ++r;
    }
  }
  return r;
}

int Nmpc::tilt_rows(int r) {
  const int n = kNu * N_;
  const double cmin = std::cos(s_.tilt_max);
  for (int k = 1; k <= N_; ++k) {
    const Eigen::Vector4d q = Xlin_.row(k).segment<4>(kIq).transpose();
    const Eigen::Matrix<double, 1, 4> J = thrust_axis_jacobian(q).row(2);
    auto row = qp_.C.row(r);
    for (int j = 0; j < k; ++j)
      row.segment<kNu>(kNu * j).noalias() = J * G_.block<4, kNu>(kNx * (k - 1) + kIq, kNu * j);
    row.tail(n - kNu * k).setZero();
    set_soft_row(r, cmin - thrust_axis(q)[2] - J.dot(c_.col(k).segment<4>(kIq)), kInf, s_.state_bound_weight);
    ++r;
  }
  return r;
}

int Nmpc::floor_rows(int r) {
  for (int k = 1; k <= N_; ++k) {
    state_row(r, k, kIp + 2);
    set_soft_row(r, z_floor_ - (Xlin_(k, kIp + 2) + c_(kIp + 2, k)), kInf, s_.state_bound_weight);
    ++r;
  }
  return r;
}

void Nmpc::build_qp(const Eigen::Ref<const TrajX>& x_ref) {
  node_gradients(x_ref);
  condense_cost();
  input_bounds();
  int r = cbf_rows(0);
  n_cbf_rows_ = r;
  r = state_box_rows(r);
  if (s_.tilt_max < kPi) r = tilt_rows(r);
  if (z_floor_ > -kInf) r = floor_rows(r);
  qp_.m = r;
}

Nmpc::Merit Nmpc::merit(const TrajU& U, TrajX& X, const Eigen::Ref<const TrajX>& x_ref) const {
  const bool ref_const = x_ref.rows() == 1;
  const bool ss = !s_.multiple_shooting;
  const double cmin = std::cos(s_.tilt_max);
  Merit m;
  for (int k = 0; k < N_; ++k) {
    const StateVec xk = X.row(k).transpose();
    const InputVec uk = U.row(k).transpose();
    m.phi += s_.Qu.dot((uk - u_bar_).cwiseAbs2());
    const QuadrotorParams Pk = model_at(k * s_.dt);
    for (int i = 0; i < K_; ++i) {
      const double c =
          cbf_terms(s_.cbf_form, xk, uk, point_at(i, k), Pk, s_.cbf_lambda, s_.cbf_radius, nullptr,
                    nullptr, vel_.row(i).transpose()).c;
      if (c < 0.0) {
        m.phi -= s_.slack_weight * c;
        m.cbf_violation = std::max(m.cbf_violation, -c);
      }
    }
    const StateVec xn = rk4_step(xk, uk, s_.dt, model_at((k + 0.5) * s_.dt));
    if (ss) {
      X.row(k + 1) = xn.transpose();
    } else {
      const StateVec gap = xn - X.row(k + 1).transpose();
      m.gap_l1 += gap.lpNorm<1>();
      m.max_gap = std::max(m.max_gap, gap.lpNorm<Eigen::Infinity>());
    }
    const StateVec x1 = X.row(k + 1).transpose();
    const StateVec e = x1 - x_ref.row(ref_const ? 0 : k + 1).transpose();
    const double vy = body_lateral_velocity(x1);
    m.phi += s_.Qx.dot(e.cwiseAbs2()) + s_.Q_orbit * vy * vy;
    for (int b = 0; b < 6; ++b) {
      const double lim = b < 3 ? s_.v_max : s_.omega_max;
      const double over = std::abs(x1[kBoundIdx[b]]) - lim;
      if (over > 0.0) {
        m.phi += s_.state_bound_weight * over;
        m.bound_violation = std::max(m.bound_violation, over);
      }
    }
    const double rz = thrust_axis(x1.segment<4>(kIq))[2];
    m.max_tilt = std::max(m.max_tilt, std::acos(std::min(1.0, std::max(-1.0, rz))));
    if (s_.tilt_max < kPi && rz < cmin) m.phi += s_.state_bound_weight * (cmin - rz);
    const double under = z_floor_ - x1[kIp + 2];
    if (under > 0.0) {
      m.phi += s_.state_bound_weight * under;
      m.bound_violation = std::max(m.bound_violation, under);
    }
  }
  m.phi += s_.gap_weight * m.gap_l1;
  if (!std::isfinite(m.phi)) m.phi = kInf;
  return m;
}

void Nmpc::command() {
  const QuadrotorParams& P = s_.model;
  res_.u0 = res_.U.row(0).transpose();
  res_.thrust_N = collective_thrust(res_.u0, P);
  res_.thrust_normalized = res_.thrust_N / P.max_thrust();
  res_.body_rates = res_.X.row(N_ >= 1 ? 1 : 0).segment<3>(kIw).transpose();
}

void Nmpc::fallback(const StateVec& x0, NmpcStatus st) {
  const QuadrotorParams& P = s_.model;
  const double uh = std::min(std::max(P.hover_input(), P.u_min), P.u_max);
  res_.status = st;
  res_.ok = false;
  for (int k = 0; k < N_; ++k) res_.U.row(k).setConstant(uh);
  if (x0.allFinite()) {
    for (int k = 0; k <= N_; ++k) res_.X.row(k) = x0.transpose();
  } else {
    res_.X.setZero();
  }
  res_.u0.setConstant(uh);
  res_.thrust_N = collective_thrust(res_.u0, P);
  res_.thrust_normalized = res_.thrust_N / P.max_thrust();
  res_.body_rates.setZero();
  res_.max_slack = 0.0;
  res_.max_gap = 0.0;
  res_.max_bound_violation = 0.0;
  res_.max_tilt = 0.0;
  reset();
}

void Nmpc::check_inputs(const Eigen::Ref<const TrajX>& x_ref, const Eigen::Ref<const PointsT>& obstacles_T,
                        const Eigen::Ref<const PointsT>& velocities_T) const {
  if (x_ref.rows() != 1 && x_ref.rows() != N_ + 1)
    throw std::invalid_argument("reference must have 1 or N+1 = " + std::to_string(N_ + 1) + " rows, got " +
                                std::to_string(x_ref.rows()));
  if (obstacles_T.rows() > s_.max_obstacles)
    throw std::invalid_argument("at most max_obstacles = " + std::to_string(s_.max_obstacles) +
                                " obstacle points, got " + std::to_string(obstacles_T.rows()));
  if (velocities_T.rows() != 0 && velocities_T.rows() != obstacles_T.rows())
    throw std::invalid_argument("velocities_T must have 0 or K = " + std::to_string(obstacles_T.rows()) +
                                " rows, got " + std::to_string(velocities_T.rows()));
}

void Nmpc::shift_warm_start() {
  // Shift the previous inputs (and nodes) by shift_s (linear interpolation between nodes, the last held).
  const double f = s_.shift_s / s_.dt;
  for (int k = 0; k < N_; ++k) {
    const double src = k + f;
    const int i0 = std::min(static_cast<int>(std::floor(src)), N_ - 1);
    const int i1 = std::min(i0 + 1, N_ - 1);
    const double a = std::min(src - std::floor(src), 1.0);
    U_tmp_.row(k) = (1.0 - a) * U_.row(i0) + a * U_.row(i1);
  }
  U_ = U_tmp_;
  if (!nodes_valid_) return;
  for (int k = 1; k <= N_; ++k) {
    const double src = k + f;
    const int i0 = std::min(static_cast<int>(std::floor(src)), N_);
    const int i1 = std::min(i0 + 1, N_);
    const double a = std::min(src - std::floor(src), 1.0);
    X_tmp_.row(k) = (1.0 - a) * Xlin_.row(i0) + a * Xlin_.row(i1);
  }
  Xlin_.bottomRows(N_) = X_tmp_.bottomRows(N_);
}

void Nmpc::node_steps(const Eigen::VectorXd& dU) {
  // δx_k = Γ δU + c_k (multiple shooting moves the nodes along them).
  dX_.col(0).setZero();
  for (int k = 1; k <= N_; ++k) {
    StateVec dx = c_.col(k);
    for (int j = 0; j < k; ++j) dx.noalias() += G(k, j) * dU.segment<kNu>(kNu * j);
    dX_.col(k) = dx;
  }
}

Nmpc::Merit Nmpc::line_search(const Eigen::VectorXd& dU, double qp_objective, const Merit& mer, const StateVec& x0,
                              const Eigen::Ref<const TrajX>& x_ref, double& alpha, double& step) {
  // Predicted decrease of the QP model m(δ) − m(0) (m(0) = the L1 penalties at the linearisation point; the
  // linearised gaps vanish at the full step).
  double m0 = 0.0;
  for (int r = 0; r < qp_.m; ++r) m0 += qp_.rho[r] * std::max(0.0, std::max(qp_.cl[r], -qp_.cu[r]));
  const double predicted = std::min(qp_objective - m0, 0.0) - s_.gap_weight * mer.gap_l1;
  const double roundoff =
      kMeritRoundoff * (1.0 + std::abs(mer.phi) + (s_.multiple_shooting ? s_.gap_weight * Xlin_.cwiseAbs().sum() : 0.0));
  alpha = 1.0;
  Merit trial;
  for (int ls = 0;; ++ls) {
    step = 0.0;
    for (int k = 0; k < N_; ++k) {
      for (int i = 0; i < kNu; ++i) {
        const double du = alpha * dU[kNu * k + i];
        step = std::max(step, std::abs(du));
        U_tmp_(k, i) = std::min(std::max(U_(k, i) + du, s_.model.u_min), s_.model.u_max);
      }
    }
    X_trial_.row(0) = x0.transpose();
    if (s_.multiple_shooting) {
      for (int k = 1; k <= N_; ++k) {
        X_trial_.row(k) = Xlin_.row(k) + alpha * dX_.col(k).transpose();  // RK4 does not keep ‖q‖ = 1: no
                                                                            // renormalising (it opens gaps)
      }
    }
    trial = merit(U_tmp_, X_trial_, x_ref);
    if (trial.phi <= mer.phi + 1e-4 * alpha * predicted + roundoff || ls >= s_.line_search_steps) break;
    alpha *= 0.5;
  }
  return trial;
}

NmpcStatus Nmpc::sqp_iterations(const StateVec& x0, const Eigen::Ref<const TrajX>& x_ref, Merit& mer) {
  for (int it = 0; it < s_.max_iterations; ++it) {
    linearize();
    build_qp(x_ref);
    const QpResult& qr = qp_solver_.solve(qp_, warm_ || it > 0);
    res_.iterations = it + 1;
    res_.qp_iterations += qr.iterations;
    if (qr.status != QpStatus::Solved) {
      return qr.status == QpStatus::MaxIterations ? NmpcStatus::QpMaxIterations
             : qr.status == QpStatus::Infeasible  ? NmpcStatus::QpInfeasible
             : qr.status == QpStatus::NonFinite   ? NmpcStatus::NonFinite
                                                  : NmpcStatus::QpFailed;
    }
    if (s_.multiple_shooting) node_steps(qr.z);
    double alpha = 1.0, step = 0.0;
    const Merit trial = line_search(qr.z, qr.objective, mer, x0, x_ref, alpha, step);
    if (!std::isfinite(trial.phi)) return NmpcStatus::NonFinite;
    U_ = U_tmp_;
    Xlin_ = X_trial_;
    res_.step_length = alpha;
    mer = trial;
    if (step < s_.step_tol && mer.max_gap < 1e-6) break;
  }
  return NmpcStatus::Success;
}

const NmpcResult& Nmpc::solve(const StateVec& x0_in, const Eigen::Ref<const TrajX>& x_ref,
                              const Eigen::Ref<const PointsT>& obstacles_T,
                              const Eigen::Ref<const PointsT>& velocities_T) {
  const auto t_start = std::chrono::steady_clock::now();
  const std::clock_t c_start = std::clock();
  check_inputs(x_ref, obstacles_T, velocities_T);
  res_.iterations = 0;
  res_.qp_iterations = 0;
  res_.max_slack = 0.0;
  res_.cost = 0.0;

  auto finish = [&]() -> const NmpcResult& {
    res_.solve_time_us =
        std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t_start).count();
    res_.solve_cpu_us = 1e6 * static_cast<double>(std::clock() - c_start) / CLOCKS_PER_SEC;
    return res_;
  };

  StateVec x0 = x0_in;
  const double qn = x0.segment<4>(kIq).norm();
  if (!x0.allFinite() || !x_ref.allFinite() || !obstacles_T.allFinite() || !velocities_T.allFinite() ||
      !(qn > 1e-9)) {
    fallback(x0, NmpcStatus::NonFinite);
    return finish();
  }
  x0.segment<4>(kIq) /= qn;
  K_ = static_cast<int>(obstacles_T.rows());
  for (int i = 0; i < K_; ++i) {
    obs_.row(i) = obstacles_T.row(i);
    if (velocities_T.rows() == 0) vel_.row(i).setZero();
    else vel_.row(i) = velocities_T.row(i);
  }

  // Warm start from the previous plan. Node 0 is the new measurement x̂; in multiple shooting the gap it opens is
  // closed by the QP.
  if (warm_ && s_.shift_s > 0.0) shift_warm_start();
  Xlin_.row(0) = x0.transpose();
  if (!nodes_valid_ || !s_.multiple_shooting) rollout(U_, Xlin_);

  Merit mer = merit(U_, Xlin_, x_ref);
  const NmpcStatus status = sqp_iterations(x0, x_ref, mer);
  if (status != NmpcStatus::Success) {
    fallback(x0, status);
    return finish();
  }
  res_.X = Xlin_;
  res_.max_slack = mer.cbf_violation;
  res_.max_gap = mer.max_gap;
  res_.max_bound_violation = mer.bound_violation;
  res_.max_tilt = mer.max_tilt;
  res_.cost = mer.phi;
  if (!res_.X.allFinite() || !U_.allFinite()) {
    fallback(x0, NmpcStatus::NonFinite);
    return finish();
  }
  res_.U = U_;
  res_.status = NmpcStatus::Success;
  res_.ok = true;
  command();
  warm_ = true;
  nodes_valid_ = true;
  return finish();
}

}  // namespace control
}  // namespace nova
