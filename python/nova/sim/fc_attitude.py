"""The flight controller's attitude estimate, as PX4's EKF2 would report it without a magnetometer or GPS
(:class:`nova.sim.sensing.FcAttitudeConfig`, docs/simulation.md "Sensing profiles (issue 15)"):

    q_fc(t_k) = R_z(ψ_e(t_k)) ⊗ R_tilt(e_x(t_k), e_y(t_k)) ⊗ q_WB(t_k) ⊗ exp(n_k),
    ψ_e(t) = ∫ b_z dt,  b_z(0) = ±drift,  ḃ_z = σ_walk · white,   e_x, e_y: Gauss–Markov (σ_tilt, τ_tilt),

published at t_k = k / rate_hz (held until the next one) and delivered at t_k + latency_k, in order. The yaw and
tilt errors are rotations about *world* axes (the estimated heading and gravity direction are off), the white
noise about the body's.
"""

from __future__ import annotations

import math
from typing import Optional, Tuple

import numpy as np

from nova.rotations import quat_mul, yaw
from nova.sim.processes import GaussMarkov
from nova.sim.sensing import FcAttitudeConfig

__all__ = ["FlightControllerAttitude", "yaw_error_rad"]


def _rotvec_quat(r: np.ndarray) -> np.ndarray:
    a = float(np.linalg.norm(r))
    if a < 1e-12:
        return np.array([1.0, 0.0, 0.0, 0.0])
    return np.concatenate([[math.cos(a / 2)], math.sin(a / 2) * np.asarray(r, dtype=float) / a])


def yaw_error_rad(q_reported, q_true) -> float:
    """The reported heading minus the true one (rad, wrapped to (−π, π])."""
    return math.remainder(yaw(q_reported) - yaw(q_true), 2 * math.pi)


class FlightControllerAttitude:
    """Attitude messages of the flight controller: :meth:`publish` at each publication time with the true
    attitude; the runner delivers them after their latency."""

    def __init__(self, cfg: FcAttitudeConfig, rng: np.random.Generator) -> None:
        self.cfg = cfg
        self._rng = rng
        sign = 1.0 if rng.random() < 0.5 else -1.0
        self.gyro_z_bias_rps = sign * math.radians(cfg.yaw_drift_deg_per_min) / 60.0
        """The estimator's residual gyro-z bias (rad/s): the heading drifts at this rate."""
        self.yaw_error_rad = 0.0
        self._tilt = GaussMarkov(2, math.radians(cfg.tilt_error_deg), cfg.tilt_error_tau_s, rng)
        self._t: Optional[float] = None

    def estimate(self, t: float, q_WB_true) -> np.ndarray:
        """The estimate at time t (s) for the true attitude then (advances the error processes to t)."""
        cfg, rng = self.cfg, self._rng
        if self._t is not None:
            dt = max(0.0, t - self._t)
            b0 = self.gyro_z_bias_rps
            self.gyro_z_bias_rps = b0 + cfg.yaw_bias_walk_rps_per_sqrt_s * math.sqrt(dt) * float(
                rng.standard_normal())
            self.yaw_error_rad += 0.5 * (b0 + self.gyro_z_bias_rps) * dt
        self._t = t
        ex, ey = self._tilt.at(t)
        q_err = quat_mul(_rotvec_quat(np.array([0.0, 0.0, self.yaw_error_rad])),
                         _rotvec_quat(np.array([ex, ey, 0.0])))
        q = quat_mul(q_err, np.asarray(q_WB_true, dtype=float))
        if cfg.white_noise_rad > 0:
            q = quat_mul(q, _rotvec_quat(rng.normal(0.0, cfg.white_noise_rad, 3)))
        return q / np.linalg.norm(q)

    def publish(self, t: float, q_WB_true) -> Tuple[np.ndarray, float]:
        """The message published at t (s): (q_WB as estimated, its delivery latency in s, uniform in
        ``latency_s``). The runner delivers it, stamped t, in order."""
        q = self.estimate(t, q_WB_true)
        lo, hi = self.cfg.latency_s
        return q, float(self._rng.uniform(lo, hi))
