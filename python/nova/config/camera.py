"""Camera, extrinsics and IMU sections (seed values: RealSense D455 at 640×480)."""

from __future__ import annotations

import math
from typing import List

from pydantic import Field, field_validator

from nova.config.base import Section, vector


class CameraConfig(Section):
    """Pinhole intrinsics (px), image size and stereo parameters of the depth camera."""

    fx: float = Field(325.2, gt=0, le=1e5, description="focal length x (px)")
    fy: float = Field(430.9, gt=0, le=1e5, description="focal length y (px)")
    cx: float = Field(323.1, ge=0, le=1e5, description="principal point x (px)")
    cy: float = Field(246.9, ge=0, le=1e5, description="principal point y (px)")
    width: int = Field(640, ge=16, le=8192, description="image width (px)")
    height: int = Field(480, ge=16, le=8192, description="image height (px)")
    rate_hz: float = Field(30.0, gt=0, le=1000, description="frame rate (Hz; the D455 streams depth at 30 or 60 Hz)")
    baseline_m: float = Field(0.095, gt=0, le=2.0, description="stereo baseline (m); D455: 95 mm")
    disparity_std_px: float = Field(
        0.08, ge=0, le=10, description="the stereo matcher's disparity noise, 1 std (px): the depth's std is D² "
                                       "σ_disp / (f_x B). 0.08 is the D455's subpixel figure and the simulated "
                                       "stereo's (nova.sim.world.stereo.StereoSettings); it sets the ground "
                                       "threshold's growth with depth (pipeline.ground_margin_sigmas)")
    depth_min_m: float = Field(0.3, ge=0, le=100, description="closest valid stereo depth (m)")
    depth_max_m: float = Field(20.0, gt=0, le=200, description="farthest valid stereo depth (m)")


class ExtrinsicsConfig(Section):
    """Camera → body: p_B = q_BC ⊙ p_C + t_BC. Quaternion [w, x, y, z]; body frame FLU."""

    q_BC: vector(4, "rotation camera → body, [w, x, y, z]") = [-0.5, 0.5, -0.5, 0.5]
    t_BC: vector(3, "camera origin in body (m)") = [0.061, 0.047, -0.065]

    @field_validator("q_BC")
    @classmethod
    def _unit_quaternion(cls, q: List[float]) -> List[float]:
        n = math.sqrt(sum(c * c for c in q))
        if not math.isfinite(n) or abs(n - 1.0) > 1e-6:
            raise ValueError(f"must be a unit quaternion [w, x, y, z] (norm 1 ± 1e-6), norm is {n:.6g}")
        return q

    @field_validator("t_BC")
    @classmethod
    def _finite(cls, t: List[float]) -> List[float]:
        if not all(math.isfinite(c) and abs(c) <= 10.0 for c in t):
            raise ValueError("components must be finite and within ±10 m")
        return t


class ImuConfig(Section):
    """Inertial measurement unit."""

    rate_hz: float = Field(200.0, gt=0, le=10000, description="IMU sample rate (Hz)")
