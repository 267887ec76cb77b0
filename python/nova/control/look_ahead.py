"""Look where you go: the yaw reference turned from the target toward the drone's velocity over the ground, as far
as the target stays in the camera's view (``control.reference.look_ahead_*``; docs/control.md, "Look where you
go").

The seed's yaw keeps the target in the middle of the image. Round a corner the drone follows the target's trail
50–85° off that axis, so it flies into what it last saw seconds earlier, and the world-velocity estimate is not
good enough (1–3 m/s off in the urban maze) to place what it saw then. Turning the camera by δ toward the velocity
puts the target δ off the image's centre and brings the way ahead into view.
"""

from __future__ import annotations

import math
from typing import Optional, Sequence

import numpy as np

__all__ = ["LookAheadYaw", "target_yaw"]


def target_yaw(p_T: np.ndarray, psi: float, pixel_x: Optional[float], fx: float, cx: float) -> float:
    """The yaw that puts the target on the image's centre column (rad): ψ − atan((x − cx)/fx) from the target's
    pixel column x, else the line of sight from p_T (m, T) to T's origin; ψ (rad) the drone's yaw. The reference
    generator's own rule (nova._core.control.make_reference)."""
    if pixel_x is not None and math.isfinite(float(pixel_x)):
        return float(psi) - math.atan((float(pixel_x) - cx) / fx)
    if math.hypot(float(p_T[0]), float(p_T[1])) > 1e-6:
        return math.atan2(-float(p_T[1]), -float(p_T[0]))
    return float(psi)


class LookAheadYaw:
    """The yaw offset δ (rad) added to the target's yaw: the velocity's bearing from the camera's target yaw,
    clipped to ±max_deg, faded in between speed_mps[0] and speed_mps[1], and low-passed with tau_s."""

    def __init__(self, max_deg: float, speed_mps: Sequence[float], tau_s: float) -> None:
        if not (math.isfinite(max_deg) and 0.0 <= max_deg < 90.0):
            raise ValueError(f"max_deg must be in [0, 90) deg, got {max_deg}")
        lo, hi = (float(v) for v in speed_mps)
        if not (0.0 <= lo < hi and math.isfinite(hi)):
            raise ValueError(f"speed_mps must be [low, high] with 0 <= low < high, got {list(speed_mps)}")
        if not (math.isfinite(tau_s) and tau_s > 0):
            raise ValueError(f"tau_s must be finite and > 0 s, got {tau_s}")
        self.max_rad = math.radians(max_deg)
        self.speed_mps = (lo, hi)
        self.tau_s = float(tau_s)
        self.reset()

    @property
    def enabled(self) -> bool:
        return self.max_rad > 0.0

    def reset(self) -> None:
        """Back to the target's yaw (tracking restarts)."""
        self.offset_rad = 0.0
        self._t: Optional[float] = None

    def wanted(self, psi_target: float, v_W: Optional[np.ndarray]) -> float:
        """The offset (rad) the velocity v_W (m/s, T axes; None: unknown) asks for now, before the low-pass."""
        if not self.enabled or v_W is None:
            return 0.0
        vx, vy = float(v_W[0]), float(v_W[1])
        speed = math.hypot(vx, vy)
        if not math.isfinite(speed):
            return 0.0
        lo, hi = self.speed_mps
        weight = min(1.0, max(0.0, (speed - lo) / (hi - lo)))
        if weight <= 0.0:
            return 0.0
        beta = math.remainder(math.atan2(vy, vx) - float(psi_target), 2.0 * math.pi)
        return weight * min(self.max_rad, max(-self.max_rad, beta))

    def update(self, t: float, psi_target: float, v_W: Optional[np.ndarray]) -> float:
        """The low-passed offset at time t (s)."""
        want = self.wanted(psi_target, v_W)
        dt = 0.0 if self._t is None else max(0.0, float(t) - self._t)
        self._t = float(t)
        self.offset_rad += (1.0 - math.exp(-dt / self.tau_s)) * (want - self.offset_rad)
        return self.offset_rad
