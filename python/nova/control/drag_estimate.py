"""In-flight estimate of the rotor drag along body x and y (docs/control.md, "Rotor drag in the model").

The thrust acts along body z only, so the accelerometer's body x and y read what else acts on the airframe: the
linear rotor drag, f_B,xy = −d_xy · v_air,B,xy (the same model PX4's EKF2 fuses, its EKF2_MCOEF), with v_air the
velocity through the air (still air: the velocity over the ground, v_W, in body axes). A scalar Kalman filter on
d_xy fuses both axes of every new IMU sample; the measurement is linear in d_xy, so the update is exact. Only
samples while the drone flies at least `min_speed_mps` through the air and turns slower than `max_rate_rad_s`
are fused: slow, the reading is the gusts' and the IMU's noise; turning fast, an accelerometer off the centre of
mass reads the centripetal acceleration of its lever arm.
"""

from __future__ import annotations

import math
from typing import Optional, Sequence

import numpy as np

from nova.config.control import DragEstimateConfig
from nova.rotations import rotation_matrix

__all__ = ["DragEstimator"]


class DragEstimator:
    """d̂_xy (1/s) and its std; :meth:`update` once per control tick."""

    def __init__(self, initial: float, settings: DragEstimateConfig = DragEstimateConfig()) -> None:
        if not (isinstance(initial, (int, float)) and math.isfinite(initial) and 0.0 <= initial <= settings.max_drag):
            raise ValueError(f"initial must be the model's drag along body x, y (1/s) within [0, "
                             f"{settings.max_drag}], got {initial!r}")
        self.settings = settings
        self.initial = float(initial)
        self.reset()

    def reset(self) -> None:
        """Back to the configured coefficient with the initial uncertainty."""
        self._d = self.initial
        self._var = self.settings.init_std ** 2
        self._t: Optional[float] = None
        self._t_f: Optional[float] = None
        self.fused = 0

    @property
    def drag_xy(self) -> float:
        """d̂_xy (1/s)."""
        return self._d

    @property
    def std(self) -> float:
        return math.sqrt(self._var)

    def update(self, t: float, f_B: Optional[Sequence[float]], q_TB: Sequence[float],
               v_W: Optional[Sequence[float]], w_B: Optional[Sequence[float]] = None,
               f_B_t: Optional[float] = None) -> float:
        """One step at t (s): f_B the latest specific force (m/s², B; None: none yet), q_TB the attitude
        [w, x, y, z] (T axes = W axes), v_W the velocity over the ground (m/s; None: unknown), w_B the body rates
        (rad/s; None: not gated), f_B_t the time of f_B's sample (None: a new sample on every call). Returns d̂."""
        s = self.settings
        if self._t is not None and t > self._t:
            self._var += s.process_std ** 2 * min(float(t) - self._t, 1.0)
        self._t = float(t)
        if f_B is None or v_W is None:
            return self._d
        if f_B_t is not None:
            if self._t_f is not None and not float(f_B_t) > self._t_f:
                return self._d  # that sample was fused already
            self._t_f = float(f_B_t)
        f = np.asarray(f_B, dtype=float)
        v = np.asarray(v_W, dtype=float)
        q = np.asarray(q_TB, dtype=float)
        if f.shape != (3,) or v.shape != (3,) or q.shape != (4,):
            raise ValueError(f"f_B and v_W must be (3,) and q_TB (4,), got shapes {f.shape}, {v.shape}, {q.shape}")
        if not (np.all(np.isfinite(f)) and np.all(np.isfinite(v)) and np.all(np.isfinite(q))):
            return self._d  # a bad sample is not fused
        if w_B is not None and float(np.linalg.norm(np.asarray(w_B, dtype=float))) > s.max_rate_rad_s:
            return self._d
        v_B = rotation_matrix(q / np.linalg.norm(q)).T @ v
        h = v_B[:2]
        if float(np.linalg.norm(h)) < s.min_speed_mps:
            return self._d
        y = -f[:2]
        r2 = s.accel_noise_mps2 ** 2
        for hi, yi in zip(h, y):  # the two axes, one exact scalar update each
            k = self._var * hi / (hi * hi * self._var + r2)
            self._d += k * (yi - hi * self._d)
            self._var *= 1.0 - k * hi
        self._d = min(max(self._d, 0.0), s.max_drag)
        self.fused += 1
        return self._d
