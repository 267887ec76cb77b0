#include "nova/sim/vehicle.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace nova {
namespace sim {
namespace {

constexpr double kGravity = 9.81;
using S = VehicleState;

// min/max with Python's semantics (min(a, b) = b if b < a else a), which std::min/std::max share.
inline double clamp_py(double x, double lo, double hi) { return std::min(hi, std::max(lo, x)); }

void quat_mul(const double a[4], const double b[4], double out[4]) {
  const double aw = a[0], ax = a[1], ay = a[2], az = a[3];
  const double bw = b[0], bx = b[1], by = b[2], bz = b[3];
  out[0] = aw * bw - ax * bx - ay * by - az * bz;
  out[1] = aw * bx + ax * bw + ay * bz - az * by;
  out[2] = aw * by - ax * bz + ay * bw + az * bx;
  out[3] = aw * bz + ax * by - ay * bx + az * bw;
}

void level(double* q) {
  const double w = q[0], x = q[1], y = q[2], z = q[3];
  const double yaw = std::atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z));
  q[0] = std::cos(yaw / 2);
  q[1] = 0.0;
  q[2] = 0.0;
  q[3] = std::sin(yaw / 2);
}

/// InnerLoop.motor_commands.
void motor_commands(const VehicleParams& P, double* x, double thrust_N, const double rates[3], bool armed,
                    double dt, double out[4]) {
  double* integral = x + S::kIntegral;
  if (!armed) {
    integral[0] = integral[1] = integral[2] = 0.0;
    for (int i = 0; i < 4; ++i) out[i] = P.u_min;
    return;
  }
  const double Jx = P.J[0], Jy = P.J[1], Jz = P.J[2];
  const double* w = x + S::kW;
  const double lim = P.integrator_limit;
  double tau[3];
  for (int i = 0; i < 3; ++i) {
    const double r = std::min(P.rate_max[i], std::max(-P.rate_max[i], rates[i]));
    const double e = r - w[i];
    integral[i] = clamp_py(integral[i] + e * dt, -lim, lim);
    tau[i] = P.kp[i] * e + P.ki[i] * integral[i];
  }
  const double mx = Jx * tau[0] + (w[1] * Jz * w[2] - w[2] * Jy * w[1]);
  const double my = Jy * tau[1] + (w[2] * Jx * w[0] - w[0] * Jz * w[2]);
  const double mz = Jz * tau[2] + (w[0] * Jy * w[1] - w[1] * Jx * w[0]);
  const double s_min = P.u_min * P.u_min, s_max = P.u_max * P.u_max;
  double base[4], yaw[4];
  for (int i = 0; i < 4; ++i) {
    base[i] = P.A_inv[i][0] * thrust_N + P.A_inv[i][1] * mx + P.A_inv[i][2] * my;
    yaw[i] = P.A_inv[i][3] * mz;
  }
  double scale = 1.0;
  for (int i = 0; i < 4; ++i) {
    const double b = base[i], y = yaw[i];
    if (y > 0 && b + y > s_max) {
      scale = std::min(scale, std::max(0.0, (s_max - b) / y));
    } else if (y < 0 && b + y < s_min) {
      scale = std::min(scale, std::max(0.0, (s_min - b) / y));
    }
  }
  for (int i = 0; i < 4; ++i) out[i] = std::sqrt(clamp_py(base[i] + scale * yaw[i], s_min, s_max));
}

/// Plant.step.
void plant_step(const VehicleParams& P, double* x, double dt, const double u_cmd[4], const double* noise) {
  const double k = P.motor_tau_s <= 0 ? 1.0 : 1.0 - std::exp(-dt / P.motor_tau_s);
  double* u = x + S::kU;
  for (int i = 0; i < 4; ++i) u[i] += (u_cmd[i] - u[i]) * k;
  double s[4];
  for (int i = 0; i < 4; ++i) s[i] = u[i] * u[i];
  const auto& A = P.A;
  const double thrust = A[0][0] * s[0] + A[0][1] * s[1] + A[0][2] * s[2] + A[0][3] * s[3];
  const double mx = A[1][0] * s[0] + A[1][1] * s[1] + A[1][2] * s[2] + A[1][3] * s[3];
  const double my = A[2][0] * s[0] + A[2][1] * s[1] + A[2][2] * s[2] + A[2][3] * s[3];
  const double mz = A[3][0] * s[0] + A[3][1] * s[1] + A[3][2] * s[2] + A[3][3] * s[3];
  double* g = x + S::kGust;
  if (P.gust_std > 0) {
    const double phi = std::exp(-dt / P.gust_tau_s);
    const double sig = P.gust_std * std::sqrt(1.0 - phi * phi);
    for (int i = 0; i < 3; ++i) g[i] = g[i] * phi + sig * noise[i];
  }
  const double wind[3] = {P.wind_mean[0] + g[0], P.wind_mean[1] + g[1], P.wind_mean[2] + g[2]};
  double* q = x + S::kQ;
  const double qw = q[0], qx = q[1], qy = q[2], qz = q[3];
  const double R[9] = {
      1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qw * qz), 2 * (qx * qz + qw * qy),
      2 * (qx * qy + qw * qz), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - qw * qx),
      2 * (qx * qz - qw * qy), 2 * (qy * qz + qw * qx), 1 - 2 * (qx * qx + qy * qy),
  };
  double* v = x + S::kV;
  const double rel[3] = {v[0] - wind[0], v[1] - wind[1], v[2] - wind[2]};
  const double dB[3] = {
      -P.drag[0] * (R[0] * rel[0] + R[3] * rel[1] + R[6] * rel[2]),
      -P.drag[1] * (R[1] * rel[0] + R[4] * rel[1] + R[7] * rel[2]),
      -P.drag[2] * (R[2] * rel[0] + R[5] * rel[1] + R[8] * rel[2]),
  };
  const double fz = thrust / P.mass_kg;
  const double ax = R[2] * fz + R[0] * dB[0] + R[1] * dB[1] + R[2] * dB[2];
  const double ay = R[5] * fz + R[3] * dB[0] + R[4] * dB[1] + R[5] * dB[2];
  const double az = R[8] * fz + R[6] * dB[0] + R[7] * dB[1] + R[8] * dB[2] - kGravity;
  double* w = x + S::kW;
  const double Jx = P.J[0], Jy = P.J[1], Jz = P.J[2];
  const double dwx = (mx - (w[1] * Jz * w[2] - w[2] * Jy * w[1])) / Jx;
  const double dwy = (my - (w[2] * Jx * w[0] - w[0] * Jz * w[2])) / Jy;
  const double dwz = (mz - (w[0] * Jy * w[1] - w[1] * Jx * w[0])) / Jz;
  double* p = x + S::kP;
  double* a = x + S::kA;
  if (x[S::kGround] != 0.0 && az <= 0.0) {
    // Resting level on the landing gear: the contact force and torque cancel everything.
    for (int i = 0; i < 3; ++i) a[i] = v[i] = w[i] = 0.0;
    level(q);
    return;
  }
  x[S::kGround] = 0.0;
  a[0] = ax;
  a[1] = ay;
  a[2] = az;
  for (int i = 0; i < 3; ++i) v[i] += a[i] * dt;
  for (int i = 0; i < 3; ++i) p[i] += v[i] * dt;
  w[0] += dwx * dt;
  w[1] += dwy * dt;
  w[2] += dwz * dt;
  const double nw = std::sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2]);
  if (nw > 1e-12) {
    const double half = 0.5 * nw * dt;
    const double sh = std::sin(half) / nw;
    const double dq[4] = {std::cos(half), w[0] * sh, w[1] * sh, w[2] * sh};
    const double q0[4] = {q[0], q[1], q[2], q[3]};
    double qn[4];
    quat_mul(q0, dq, qn);
    const double nq = std::sqrt(qn[0] * qn[0] + qn[1] * qn[1] + qn[2] * qn[2] + qn[3] * qn[3]);
    for (int i = 0; i < 4; ++i) q[i] = qn[i] / nq;
  }
  if (p[2] < P.ground_z) {
    // Touch-down: stop on the ground (a landing, not a crash; obstacles are checked by the runner).
    p[2] = P.ground_z;
    for (int i = 0; i < 3; ++i) v[i] = w[i] = 0.0;
    level(q);
    x[S::kGround] = 1.0;
  }
}

}  // namespace

void advance_vehicle(const VehicleParams& p, double* x, int n, double dt, double thrust_N, const double rates[3],
                     bool armed, const double* noise) {
  if (n < 0 || !(dt > 0.0)) throw std::invalid_argument("advance_vehicle needs n >= 0 and dt > 0");
  if (p.gust_std > 0 && n > 0 && noise == nullptr) throw std::invalid_argument("advance_vehicle needs gust noise");
  for (int k = 0; k < n; ++k) {
    double u[4];
    motor_commands(p, x, thrust_N, rates, armed, dt, u);
    plant_step(p, x, dt, u, p.gust_std > 0 ? noise + 3 * k : nullptr);
  }
}

}  // namespace sim
}  // namespace nova
