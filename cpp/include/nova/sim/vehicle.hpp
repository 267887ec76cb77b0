#pragma once
/// The simulated vehicle's plant + PX4-like inner rate loop, advanced over n plant ticks with a held command — the
/// kernel of python/nova/sim/vehicle.py (Plant.step + InnerLoop.motor_commands), which stays the reference. Every
/// expression is evaluated in the reference's order in double precision with the same libm calls, so both give
/// the same bits (no FMA contraction: the core builds without -march).
///
/// W world ENU, B body FLU, quaternions [w, x, y, z]. Per tick: motor commands from the rate loop on the current
/// ω_B, exact first-order motor lag, X-mixer wrench, Ornstein-Uhlenbeck gusts, rotor drag against the air
/// velocity, semi-implicit Euler with the exact quaternion exponential, flat-ground contact.

namespace nova {
namespace sim {

struct VehicleParams {
  double mass_kg = 1.365;                ///< true mass (nominal × (1 + mass error))
  double J[3] = {0.010, 0.010, 0.018};   ///< diagonal inertia (kg m²), the plant's and the rate loop's
  double A[4][4] = {};                   ///< [T, μx, μy, μz] = A · u² (the NMPC's X mixer)
  double A_inv[4][4] = {};               ///< nominal mixer inverse of the rate loop
  double drag[3] = {0.3, 0.3, 0.1};      ///< linear rotor drag per unit mass along B (1/s)
  double wind_mean[3] = {0.0, 0.0, 0.0}; ///< mean wind in W (m/s)
  double motor_tau_s = 0.03;             ///< first-order motor lag (s); ≤ 0: none
  double gust_std = 0.0, gust_tau_s = 2.0;  ///< OU gust std per axis (m/s), correlation time (s)
  double ground_z = 0.0;                 ///< flat ground height (m)
  double u_min = 0.05, u_max = 8.0;      ///< motor command range
  double kp[3] = {20, 20, 8}, ki[3] = {4, 4, 2}, rate_max[3] = {3.84, 3.84, 3.49};  ///< rate loop gains, limits
  double integrator_limit = 2.0;         ///< clamp of each integrated rate error (rad)
};

/// Flat state, in this order (VehicleState::kSize doubles): p_W (3), v_W (3), q_WB (4), ω_B (3), u (4), a_W (3),
/// gust_W (3), rate-loop integral (3), on_ground (1: 0 or 1).
struct VehicleState {
  static constexpr int kP = 0, kV = 3, kQ = 6, kW = 10, kU = 13, kA = 17, kGust = 20, kIntegral = 23, kGround = 26;
  static constexpr int kSize = 27;
};

/// Advance x (VehicleState layout) by n ticks of dt (s) with the command held: collective thrust (N), body rates
/// (rad/s), armed (disarmed: motors at u_min, integral reset). noise: n × 3 standard normals, row-major, one row
/// per tick (read only when gust_std > 0; may be null then).
void advance_vehicle(const VehicleParams& p, double* x, int n, double dt, double thrust_N, const double rates[3],
                     bool armed, const double* noise);

}  // namespace sim
}  // namespace nova
