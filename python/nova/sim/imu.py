"""Simulated IMU: specific force and angular rate in the body frame (FLU) with white noise and bias random walks.

    accel_B = R_WBᵀ (a_W − g) + b_a + n_a,   gyro_B = ω_B + b_g + n_g,   ḃ = σ_walk · white,

with a_W the vehicle's mean acceleration over the sample interval (Δv/Δt, as an IMU's anti-aliasing filter
would give) and g = (0, 0, −9.81). Default noise values (:class:`nova.sim.config.ImuNoiseConfig`) are those of a
BMI055/BMI088-class MEMS IMU at 200 Hz; they are listed in docs/simulation.md.
"""

from __future__ import annotations

import math

import numpy as np

from nova.rotations import rotation_matrix
from nova.sim.config import ImuNoiseConfig
from nova.sim.vehicle import GRAVITY_MPS2, PlantState

__all__ = ["SimulatedImu"]


def _rotate_transpose(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """R(q)ᵀ v for a unit [w, x, y, z]."""
    return rotation_matrix(q).T @ v


_GRAVITY_W = np.array([0.0, 0.0, -GRAVITY_MPS2])


class SimulatedImu:
    """Produces :class:`nova.sensors.ImuSample` from the true plant state at the IMU rate."""

    def __init__(self, cfg: ImuNoiseConfig, rate_hz: float, rng: np.random.Generator) -> None:
        self.cfg = cfg
        self.dt = 1.0 / rate_hz
        self._rng = rng
        self.accel_bias = rng.normal(0.0, cfg.accel_bias_init_mps2, 3)
        self.gyro_bias = rng.normal(0.0, cfg.gyro_bias_init_rps, 3)
        self._last_v = None
        # Per-sample bias-walk steps σ_walk √dt (the same products the expression per sample gave).
        self._accel_walk = cfg.accel_bias_walk * math.sqrt(self.dt)
        self._gyro_walk = cfg.gyro_bias_walk * math.sqrt(self.dt)
        from nova.sensors import ImuSample

        self._sample_type = ImuSample

    def sample(self, t: float, state: PlantState):
        """The IMU sample at time t (s) for the plant state at t."""
        cfg, rng, dt = self.cfg, self._rng, self.dt
        if self._last_v is None or state.on_ground:
            a_W = state.a_W
        else:
            a_W = (state.v_W - self._last_v) / dt
        self._last_v = state.v_W.copy()
        f_W = a_W - _GRAVITY_W
        n = rng.standard_normal(12)
        self.accel_bias = self.accel_bias + self._accel_walk * n[6:9]
        self.gyro_bias = self.gyro_bias + self._gyro_walk * n[9:12]
        accel = _rotate_transpose(state.q_WB, f_W) + self.accel_bias + cfg.accel_noise_mps2 * n[0:3]
        gyro = state.w_B + self.gyro_bias + cfg.gyro_noise_rps * n[3:6]
        return self._sample_type(t=float(t), accel_B=accel, gyro_B=gyro)
