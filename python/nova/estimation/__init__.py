"""Target-centric state estimation: the error-state UKF (native) and its synthetic chase scenario.

The filter lives in :mod:`nova._core.estimation`; this package builds it from the typed configuration and holds
the numpy chase generator used by tests and ``nova bench ukf``.
"""

from __future__ import annotations

from typing import Optional, Union

from nova._core.estimation import (
    STATE_DIM,
    DepthOdometry,
    DepthOdometrySettings,
    TANGENT_ORDER,
    Ukf,
    UkfSettings,
    UkfStatus,
    VisionNoiseModel,
    chi2_quantile,
    status_reason,
)
from nova.config import EstimationConfig, NovaConfig
from nova.config.estimation import UkfConfig
from nova.estimation.trail import TargetTrail
from nova.perception import camera_models

__all__ = [
    "DepthOdometry",
    "DepthOdometrySettings",
    "STATE_DIM",
    "TANGENT_ORDER",
    "TargetTrail",
    "Ukf",
    "UkfSettings",
    "UkfStatus",
    "VisionNoiseModel",
    "chi2_quantile",
    "depth_odometry_from_config",
    "depth_odometry_settings_from_config",
    "settings_from_config",
    "status_reason",
    "ukf_from_config",
]

ConfigLike = Union[NovaConfig, EstimationConfig, UkfConfig, None]


def _ukf_section(cfg: ConfigLike) -> UkfConfig:
    if cfg is None:
        return UkfConfig()
    if isinstance(cfg, NovaConfig):
        return cfg.estimation.ukf
    if isinstance(cfg, EstimationConfig):
        return cfg.ukf
    if isinstance(cfg, UkfConfig):
        return cfg
    raise TypeError(f"cfg must be a NovaConfig, EstimationConfig or UkfConfig (or None), got {type(cfg).__name__}")


def settings_from_config(cfg: ConfigLike = None) -> UkfSettings:
    """Native :class:`UkfSettings` from the typed configuration (the whole NovaConfig or its ukf section)."""
    u = _ukf_section(cfg)
    s = UkfSettings()
    s.accel_noise = u.accel_noise
    s.gyro_noise = u.gyro_noise
    s.accel_bias_noise = u.accel_bias_noise
    s.gyro_bias_noise = u.gyro_bias_noise
    s.vision_noise = u.vision_noise
    s.vision_noise_model = VisionNoiseModel.range if u.vision_noise_model == "range" else VisionNoiseModel.constant
    s.vision_depth_noise_coeff = u.vision_depth_noise_coeff
    s.vision_bearing_noise = u.vision_bearing_noise
    s.vision_noise_floor = u.vision_noise_floor
    s.attitude_noise = u.attitude_noise
    s.delay_buffer_s = u.delay_buffer_s
    s.gate_probability = u.gate_probability
    s.stale_after_s = u.stale_after_s
    s.max_lead_s = u.max_lead_s
    s.max_imu_gap_s = u.max_imu_gap_s
    s.alpha = u.sigma_alpha
    s.beta = u.sigma_beta
    s.kappa = u.sigma_kappa
    s.init_position_std = u.init_position_std
    s.init_velocity_std = u.init_velocity_std
    s.init_attitude_std = u.init_attitude_std
    s.init_omega_std = u.init_omega_std
    s.init_accel_bias_std = u.init_accel_bias_std
    s.init_gyro_bias_std = u.init_gyro_bias_std
    s.validate()
    return s


def ukf_from_config(cfg: ConfigLike = None) -> Ukf:
    """A ready (not yet initialised) :class:`Ukf` from the typed configuration."""
    return Ukf(settings_from_config(cfg))


def depth_odometry_settings_from_config(cfg: Optional[NovaConfig] = None) -> DepthOdometrySettings:
    """The pipeline's depth-odometry settings for `cfg.camera`: 8-px blocks (4800 samples, stereo noise / 8; they
    also coincide with the simulator's fast-mode ray grid, one ray per 8 × 8 block, nearest-upsampled, whose
    image-fixed staircase biased 4-px blocks toward "no lateral motion", docs/estimation.md), depths inside the
    camera's valid range, at least 0.3 m and at most 12 m."""
    cfg = cfg or NovaConfig()
    cam, wv = cfg.camera, cfg.pipeline.world_velocity
    return DepthOdometrySettings(stride_px=8, min_depth_m=max(cam.depth_min_m, 0.3),
                                 max_depth_m=min(12.0, cam.depth_max_m), probe_m=wv.odometry_probe_m,
                                 max_guess_retained=wv.odometry_max_guess_retained)


def depth_odometry_from_config(cfg: Optional[NovaConfig] = None,
                               settings: Optional[DepthOdometrySettings] = None) -> DepthOdometry:
    """A :class:`DepthOdometry` for the configured camera (intrinsics and extrinsics); `settings` default to
    :func:`depth_odometry_settings_from_config`."""
    cfg = cfg or NovaConfig()
    K, X = camera_models(cfg)
    return DepthOdometry(K, X, depth_odometry_settings_from_config(cfg) if settings is None else settings)
