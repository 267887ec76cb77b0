"""Estimation section: the target-centric UKF (seed noise values as defaults)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from nova.config.base import Section, vector


class UkfConfig(Section):
    """Process and measurement noise (standard deviations) and the filter's robustness settings."""

    accel_noise: vector(3, "linear acceleration noise std (m/s²), incl. the target's unknown motion") = [0.1, 0.1, 1.0]
    gyro_noise: vector(3, "angular velocity noise std (rad/s)") = [0.2, 0.2, 0.2]
    accel_bias_noise: vector(3, "accelerometer bias random-walk std (m/s²)") = [0.1, 0.1, 0.1]
    gyro_bias_noise: vector(3, "gyroscope bias random-walk std (rad/s)") = [0.1, 0.1, 0.1]
    vision_noise: vector(3, "target position measurement std (m), constant model") = [0.01, 0.01, 0.001]
    attitude_noise: float = Field(1e-4, gt=0, le=1, description="attitude measurement std per quaternion component")
    vision_noise_model: Literal["constant", "range"] = Field(
        "constant", description="constant (seed) or range-dependent vision noise"
    )
    delay_buffer_s: float = Field(0.5, ge=0, le=10, description="how far back a delayed measurement may apply (s)")
    gate_probability: float = Field(0.999, gt=0.5, lt=1.0, description="χ² gate probability for innovations")
    stale_after_s: float = Field(1.0, gt=0, le=60, description="no visual update for this long: estimate is stale")


class EstimationConfig(Section):
    ukf: UkfConfig = UkfConfig()
