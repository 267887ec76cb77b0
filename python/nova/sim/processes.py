"""Random processes of the simulator's sensing models (nova.sim.sensing): two-state Markov chains (Gilbert–Elliott
loss and miss episodes) and a first-order Gauss–Markov (Ornstein–Uhlenbeck) error, each sampled exactly."""

from __future__ import annotations

import math

import numpy as np

__all__ = ["BurstChain", "EpisodeChain", "GaussMarkov"]


class BurstChain:
    """Discrete two-state chain over steps (frames): a long-run fraction ``rate`` of steps is bad, in runs of mean
    length ``mean_burst`` steps. P(bad → bad) = 1 − 1/mean_burst, P(good → bad) = rate / (mean_burst (1 − rate)),
    the first step drawn from the stationary distribution."""

    def __init__(self, rate: float, mean_burst: float, rng: np.random.Generator) -> None:
        if not 0.0 <= rate < 1.0:
            raise ValueError(f"rate must be in [0, 1), got {rate}")
        if not mean_burst >= 1.0:
            raise ValueError(f"mean_burst must be ≥ 1 step, got {mean_burst}")
        self.p_stay_bad = 1.0 - 1.0 / mean_burst
        self.p_enter_bad = rate / (mean_burst * (1.0 - rate))
        if self.p_enter_bad > 1.0:
            raise ValueError(f"rate {rate} cannot be reached with bursts of {mean_burst} steps")
        self.rate = rate
        self._rng = rng
        self.bad = None

    def step(self) -> bool:
        """The next step's state (True: bad)."""
        u = self._rng.random()
        if self.bad is None:
            self.bad = u < self.rate
        else:
            self.bad = u < (self.p_stay_bad if self.bad else self.p_enter_bad)
        return self.bad


class EpisodeChain:
    """Continuous-time two-state chain: a long-run fraction ``fraction`` of the time is spent in episodes of mean
    length ``mean_s`` (exponential). Sampled at arbitrary times with the exact transition probabilities
    P(bad at t + dt | bad) = π + (1 − π) e^{−(λ+μ) dt}, P(bad | good) = π (1 − e^{−(λ+μ) dt}), μ = 1 / mean_s,
    λ = μ π / (1 − π); the first sample from the stationary distribution."""

    def __init__(self, fraction: float, mean_s: float, rng: np.random.Generator) -> None:
        if not 0.0 <= fraction < 1.0:
            raise ValueError(f"fraction must be in [0, 1), got {fraction}")
        if not mean_s > 0:
            raise ValueError(f"mean_s must be > 0, got {mean_s}")
        self.fraction = fraction
        self.rate_sum = (1.0 / mean_s) / (1.0 - fraction)  # λ + μ
        self._rng = rng
        self.bad = None
        self.t = None

    def at(self, t: float) -> bool:
        """The state at time t (s; t not before the previous call's)."""
        u = self._rng.random()
        if self.bad is None:
            self.bad = u < self.fraction
        else:
            decay = math.exp(-self.rate_sum * max(0.0, t - self.t))
            pi = self.fraction
            self.bad = u < (pi + (1.0 - pi) * decay if self.bad else pi * (1.0 - decay))
        self.t = t
        return self.bad


class GaussMarkov:
    """First-order Gauss–Markov error of ``n`` independent components, std ``sigma``, correlation time ``tau_s``:
    x(t + dt) = e^{−dt/τ} x(t) + σ √(1 − e^{−2dt/τ}) n, started from the stationary N(0, σ²)."""

    def __init__(self, n: int, sigma: float, tau_s: float, rng: np.random.Generator) -> None:
        if not (sigma >= 0 and tau_s > 0):
            raise ValueError(f"need sigma ≥ 0 and tau_s > 0, got sigma={sigma}, tau_s={tau_s}")
        self.sigma, self.tau_s = float(sigma), float(tau_s)
        self._rng = rng
        self.x = sigma * rng.standard_normal(n)
        self.t = None

    def at(self, t: float) -> np.ndarray:
        """The error at time t (s; t not before the previous call's)."""
        if self.t is not None:
            a = math.exp(-max(0.0, t - self.t) / self.tau_s)
            self.x = a * self.x + self.sigma * math.sqrt(max(0.0, 1.0 - a * a)) * self._rng.standard_normal(
                self.x.size)
        self.t = t
        return self.x
