"""The track's life cycle: never acquired → acquired (seeded) → fresh or stale, from the accepted measurements.

Safe behaviour keys on it (docs/simulation.md): before the first acquisition the vehicle stays disarmed on the
ground; with an estimate older than ``stale_after_s`` it holds (level, then braking) while the zoom window grows
back to the full frame to re-acquire.
"""

from __future__ import annotations

from typing import Optional

import numpy as np

from nova.pipeline.messages import Box, TrackStatus

__all__ = ["Track"]

RECENT_S = 0.2
"""A measurement younger than this (s) is recent: the yaw reference uses its box's pixel column, the target's trail
takes a point."""


class Track:
    """Times and values of the accepted measurements (the estimator holds the state itself)."""

    def __init__(self, stale_after_s: float) -> None:
        self.stale_after_s = stale_after_s
        self.acquired = False
        self.t_acquired: Optional[float] = None
        self.t_last_update: Optional[float] = None
        self.last_box: Optional[Box] = None
        self.p_T_last_update: Optional[np.ndarray] = None

    def acquire(self, t: float, box: Box, p_T: np.ndarray) -> None:
        self.acquired = True
        self.t_acquired = t
        self.t_last_update = t
        self.last_box = box
        self.p_T_last_update = np.array(p_T, dtype=float)

    def accept(self, t: float, box: Box, p_T: np.ndarray) -> None:
        """A measurement (captured at t) the estimator took; p_T the estimate after it."""
        self.t_last_update = t if self.t_last_update is None else max(self.t_last_update, t)
        self.last_box = box
        self.p_T_last_update = np.array(p_T, dtype=float)

    def is_stale(self, t: float) -> bool:
        return self.t_last_update is None or (t - self.t_last_update) > self.stale_after_s

    def locked(self, t: float) -> bool:
        """Acquired and fresh: the NMPC is following the target."""
        return self.acquired and not self.is_stale(t)

    def recent_box(self, t: float) -> Optional[Box]:
        """The last accepted box if it is recent at t (younger than RECENT_S), else None."""
        if self.last_box is not None and self.t_last_update is not None and t - self.t_last_update < RECENT_S:
            return self.last_box
        return None

    def status(self, t: float, p_T_predicted: Optional[np.ndarray]) -> TrackStatus:
        age = 0.0 if self.t_last_update is None else max(0.0, t - self.t_last_update)
        return TrackStatus(acquired=self.acquired, stale=self.is_stale(t), age_s=age, p_T_predicted=p_T_predicted,
                           p_T_last_update=self.p_T_last_update)
