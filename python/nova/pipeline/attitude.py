"""The attitude at a frame's capture time: a short history of q_TB at the IMU / attitude rate, so that the
back-projection uses the attitude the camera had, not the one after the perception latency."""

from __future__ import annotations

from collections import deque
from typing import Optional

import numpy as np

__all__ = ["AttitudeHistory"]


class AttitudeHistory:
    """(t, q_TB) samples, ~1–2 s of them, and the flight controller's latest attitude."""

    def __init__(self, maxlen: int = 400) -> None:
        self._hist: deque = deque(maxlen=maxlen)
        self.q_TB_fc: Optional[np.ndarray] = None
        """The flight controller's latest attitude (T shares W's axes, so q_TB = q_WB), normalised."""
        self.t_fc: Optional[float] = None
        """Its stamp (s): the time the flight controller's estimate was of."""

    def add(self, t: float, q_TB: np.ndarray) -> None:
        self._hist.append((float(t), q_TB))

    def flight_controller(self, q_TB, t: Optional[float] = None) -> np.ndarray:
        """A flight-controller attitude message (stamped t, s): kept (normalised) and returned."""
        q = np.asarray(q_TB, dtype=float)
        self.q_TB_fc = q / np.linalg.norm(q)
        self.t_fc = None if t is None else float(t)
        return self.q_TB_fc

    def at(self, t: float) -> Optional[np.ndarray]:
        """The latest stored attitude not after t (the oldest one if all are later); None without any."""
        best = None
        for ts, q in reversed(self._hist):
            best = q
            if ts <= t + 1e-9:
                break
        return best
