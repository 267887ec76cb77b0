"""SIMULATED monocular relative disparity: a smooth, monotone, unknown-scale distortion of the true disparity."""

from __future__ import annotations

import numpy as np

from nova.sensors import CameraFrame

__all__ = ["SimulatedRelativeDisparity"]


class SimulatedRelativeDisparity:
    """r = a · (1/z)^γ + b, times a smooth low-frequency gain field (1 ± `gain_noise`), plus pixel noise.

    a, γ, b are drawn once per instance (the scale is unknown to the pipeline) and drift slowly from frame to
    frame; γ ∈ [0.85, 1.15] keeps r monotone in 1/z. No holes: sky (z = inf) gets disparity 0 → r = b.
    """

    def __init__(self, seed: int = 0, gain_noise: float = 0.03, pixel_noise: float = 0.01,
                 drift: float = 0.01) -> None:
        for name, v in (("gain_noise", gain_noise), ("pixel_noise", pixel_noise), ("drift", drift)):
            if not (0.0 <= v < 0.5):
                raise ValueError(f"{name} must be in [0, 0.5), got {v}")
        self._rng = np.random.default_rng([int(seed), 505])
        self.scale = float(self._rng.uniform(0.5, 2.0))
        self.gamma = float(self._rng.uniform(0.85, 1.15))
        self.offset = float(self._rng.uniform(0.0, 0.05))
        self.gain_noise, self.pixel_noise, self.drift = gain_noise, pixel_noise, drift
        self._bank = None
        self._runs = None  # scratch of the native run-length pass
        self._native = True  # False: the numpy reference below (same fields, same float32 arithmetic, same bits)

    def _fields(self, H: int, W: int):
        if self._bank is None or self._bank[0].shape != (H, W):
            rng = np.random.default_rng(self._rng.integers(1 << 31))
            # Smooth gain: a few low-frequency cosines; pixel noise: a pre-drawn bank.
            yy, xx = np.mgrid[0:H, 0:W].astype(np.float32)
            g = np.zeros((H, W), np.float32)
            for _ in range(4):
                kx, ky, ph = rng.uniform(0.5, 2.5), rng.uniform(0.5, 2.5), rng.uniform(0, 2 * np.pi)
                g += np.cos(2 * np.pi * (kx * xx / W + ky * yy / H) + ph).astype(np.float32)
            gain = 1.0 + self.gain_noise * g / 2.0
            noise = rng.standard_normal((4, H, W)).astype(np.float32)
            self._bank = (gain.astype(np.float32), noise)
        return self._bank

    def relative_disparity(self, frame: CameraFrame) -> np.ndarray:
        truth = frame.sim_truth
        if truth is None:
            raise ValueError("SimulatedRelativeDisparity needs frame.sim_truth (a simulator frame)")
        z = truth.depth_m
        H, W = z.shape
        gain, noise = self._fields(H, W)
        self.scale *= float(np.exp(self.drift * self._rng.standard_normal()))
        k = int(self._rng.integers(noise.shape[0]))
        noise_gain = float(np.float32(self.pixel_noise * self.scale))
        if self._native:
            from nova._core import sim as _native

            # d is constant over the fast mode's 8×8 blocks: numpy's power (the reference's own) once per run of
            # equal d, the rest in one native pass.
            if self._runs is None or self._runs[0].size < z.size:
                self._runs = (np.empty(z.size, np.float32), np.empty(z.size, np.int32))
            d_runs, starts = _native.disparity_runs(z, *self._runs)
            p_runs = np.power(d_runs, self.gamma, dtype=np.float32)
            return _native.compose_relative_disparity(p_runs, starts, gain, noise[k], self.scale, noise_gain,
                                                      self.offset)
        with np.errstate(divide="ignore"):
            d = np.where(np.isfinite(z) & (z > 0), 1.0 / np.maximum(z, 1e-3), 0.0).astype(np.float32)
        r = self.scale * np.power(d, self.gamma, dtype=np.float32) * gain
        r += self.pixel_noise * self.scale * noise[k] * np.float32(0.2)
        r += np.float32(self.offset)
        return np.maximum(r, 0.0).astype(np.float32, copy=False)
