"""Camera and IMU timing of the simulated sensors (:class:`nova.sim.sensing.TimingConfig`, docs/simulation.md
"Sensing profiles (issue 15)"): per camera frame whether it is lost (a :class:`~nova.sim.processes.BurstChain`
over frames), its timestamp (capture time + uniform jitter + the camera's clock offset to the IMU) and its
perception latency (triangular); per IMU sample whether it is lost."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from nova.sim.processes import BurstChain
from nova.sim.sensing import TimingConfig

__all__ = ["FrameTiming", "SensorTiming"]


@dataclass(frozen=True)
class FrameTiming:
    dropped: bool
    """The frame never reaches the pipeline."""
    stamp_s: float
    """Its timestamp (s, the pipeline's clock = the IMU's): capture time + jitter + clock offset."""
    latency_s: float
    """Capture → arrival at the pipeline (s), before the in-order constraint."""


class SensorTiming:
    """Draws the timing of each camera frame (:meth:`frame`) and the loss of each IMU sample (:meth:`imu_lost`)
    from two independent streams, so IMU losses do not change the frames' draws."""

    def __init__(self, cfg: TimingConfig, rng_camera: np.random.Generator, rng_imu: np.random.Generator) -> None:
        self.cfg = cfg
        self._rng = rng_camera
        self._rng_imu = rng_imu
        self._drops = BurstChain(cfg.frame_drop_rate, cfg.frame_drop_burst_frames, rng_camera)

    def frame(self, t_capture: float) -> FrameTiming:
        """The timing of the frame captured at t_capture (s)."""
        cfg, rng = self.cfg, self._rng
        dropped = self._drops.step()
        jitter = float(rng.uniform(-cfg.camera_jitter_s, cfg.camera_jitter_s))
        lo, hi = cfg.latency_s
        latency = float(rng.triangular(lo, cfg.latency_mode_s, hi)) if hi > lo else float(lo)
        return FrameTiming(dropped, t_capture + jitter + cfg.camera_clock_offset_s, latency)

    def imu_lost(self) -> bool:
        """Whether the next IMU sample is lost."""
        return bool(self._rng_imu.random() < self.cfg.imu_loss_rate)
