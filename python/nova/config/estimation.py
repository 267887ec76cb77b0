"""Estimation section: the target-centric UKF (seed noise values as defaults)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from nova.config.base import Section, vector


class UkfConfig(Section):
    """Process and measurement noise (standard deviations) and the filter's robustness settings.

    Process noise values are continuous-time white-noise densities (std per √s); see docs/estimation.md.
    """

    accel_noise: vector(3, "linear acceleration noise density (m/s²/√s), incl. the target's unknown motion") = [
        0.1,
        0.1,
        1.0,
    ]
    gyro_noise: vector(3, "angular velocity noise density (rad/s/√s)") = [0.2, 0.2, 0.2]
    accel_bias_noise: vector(3, "accelerometer bias random walk (m/s²/√s)") = [0.1, 0.1, 0.1]
    gyro_bias_noise: vector(3, "gyroscope bias random walk (rad/s/√s)") = [0.1, 0.1, 0.1]
    vision_noise: vector(3, "target position measurement std (m) on the T axes, constant model") = [0.01, 0.01, 0.001]
    attitude_noise: float = Field(1e-4, gt=0, le=1, description="attitude measurement std per quaternion component")
    vision_noise_model: Literal["constant", "range"] = Field(
        "constant", description="constant (seed) or range-dependent vision noise"
    )
    vision_depth_noise_coeff: float = Field(
        0.001, ge=0, le=1, description="range model: std along the line of sight = c·r² (1/m)"
    )
    vision_bearing_noise: float = Field(
        0.002, ge=0, le=0.5, description="range model: std across the line of sight = σ_b·r (rad)"
    )
    vision_noise_floor: float = Field(0.01, gt=0, le=10, description="range model: per-axis std floor (m)")
    delay_buffer_s: float = Field(0.5, ge=0, le=10, description="how far back a delayed measurement may apply (s)")
    gate_probability: float = Field(0.999, gt=0.5, lt=1.0, description="χ² gate probability for innovations")
    stale_after_s: float = Field(1.0, gt=0, le=60, description="no visual update for this long: estimate is stale")
    max_lead_s: float = Field(0.05, ge=0, le=1, description="a measurement may be this far ahead of the IMU (s)")
    max_imu_gap_s: float = Field(5.0, gt=0, le=60, description="a longer IMU gap is rejected; re-initialise (s)")
    sigma_alpha: float = Field(1.0, gt=0, le=10, description="sigma-point spread α (Van der Merwe)")
    sigma_beta: float = Field(2.0, ge=0, le=10, description="sigma-point β (2: Gaussian)")
    sigma_kappa: float = Field(0.0, ge=-17, le=100, description="sigma-point κ (n + κ > 0, n = 18)")
    init_position_std: float = Field(1.0, gt=0, le=1000, description="initial position std (m)")
    init_velocity_std: float = Field(2.0, gt=0, le=100, description="initial / re-initialised velocity std (m/s)")
    init_attitude_std: float = Field(0.05, gt=0, le=0.5, description="initial attitude std (rad)")
    init_omega_std: float = Field(0.1, gt=0, le=10, description="initial body-rate std (rad/s)")
    init_accel_bias_std: float = Field(0.2, gt=0, le=10, description="initial accelerometer bias std (m/s²)")
    init_gyro_bias_std: float = Field(0.05, gt=0, le=1, description="initial gyroscope bias std (rad/s)")


class EstimationConfig(Section):
    ukf: UkfConfig = UkfConfig()
