"""Collective thrust in newtons ↔ PX4's normalised thrust (``SET_ATTITUDE_TARGET.thrust`` ∈ [0, 1]).

PX4 hands the normalised collective thrust to its mixer, which maps each motor's share through the thrust model of
``THR_MDL_FAC`` (f): ``thrust_rel = (1 − f)·u + f·u²`` for a motor command u ∈ [0, 1], and inverts it, so that with
f matching the motors the normalised thrust is *linear* in newtons. NOVA models what remains after PX4's
compensation with the same shape and its own factor k (``curve_factor``):

    T / T_max = (1 − k)·u + k·u²,     u = PX4's normalised thrust, T_max = the thrust at u = 1 (N)

k = 0 (default) is the linear model a correctly set THR_MDL_FAC gives; k > 0 a vehicle whose motors are more
quadratic than PX4 was told (k = 1: THR_MDL_FAC = 0 on motors with thrust ∝ u²). T_max comes either from NOVA's
vehicle model (``VehicleConfig.thrust_max_N``) or from one measured point, the hover thrust u_h (PX4's
``MPC_THR_HOVER`` or its hover-thrust estimate) at the weight m·g: T_max = m·g / ((1 − k)·u_h + k·u_h²); with k = 0
this is "linear from hover thrust", u = u_h · T / (m·g).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from nova.runtime._checks import finite_number

__all__ = ["ThrustModel"]

GRAVITY_MPS2 = 9.81  # the value nova.sim and nova.pipeline.hold use


@dataclass(frozen=True)
class ThrustModel:
    """T / T_max = (1 − k)·u + k·u² between newtons and PX4's normalised thrust u (module docstring)."""

    thrust_max_N: float
    """T_max: the collective thrust at u = 1 (N), > 0."""
    weight_N: float
    """m·g: the collective thrust that hovers the vehicle (N), in (0, thrust_max_N)."""
    curve_factor: float = 0.0
    """k ∈ [0, 1]: 0 linear (PX4's THR_MDL_FAC matches the motors), 1 quadratic."""

    def __post_init__(self) -> None:
        t_max = finite_number(self.thrust_max_N, "thrust_max_N")
        w = finite_number(self.weight_N, "weight_N")
        k = finite_number(self.curve_factor, "curve_factor")
        if t_max <= 0:
            raise ValueError(f"thrust_max_N must be > 0 N, got {t_max}")
        if not 0 < w < t_max:
            raise ValueError(f"weight_N must lie in (0, thrust_max_N = {t_max}) N for the vehicle to hover, got {w}")
        if not 0.0 <= k <= 1.0:
            raise ValueError(f"curve_factor must lie in [0, 1], got {k}")

    @classmethod
    def from_vehicle(cls, vehicle, curve_factor: float = 0.0) -> "ThrustModel":
        """T_max and m·g of NOVA's vehicle model (a :class:`nova.config.control.VehicleConfig`)."""
        return cls(float(vehicle.thrust_max_N), float(vehicle.mass_kg) * GRAVITY_MPS2, curve_factor)

    @classmethod
    def from_hover(cls, hover_normalized: float, mass_kg: float, curve_factor: float = 0.0) -> "ThrustModel":
        """T_max from the normalised hover thrust u_h (PX4's MPC_THR_HOVER) of a vehicle of mass_kg."""
        u_h = finite_number(hover_normalized, "hover_normalized")
        m = finite_number(mass_kg, "mass_kg")
        k = finite_number(curve_factor, "curve_factor")
        if not 0.0 < u_h < 1.0:
            raise ValueError(f"hover_normalized must lie in (0, 1), got {u_h}")
        if m <= 0:
            raise ValueError(f"mass_kg must be > 0, got {m}")
        if not 0.0 <= k <= 1.0:
            raise ValueError(f"curve_factor must lie in [0, 1], got {k}")
        weight = m * GRAVITY_MPS2
        return cls(weight / ((1.0 - k) * u_h + k * u_h * u_h), weight, k)

    @property
    def hover_normalized(self) -> float:
        """u at T = m·g."""
        return self.normalized(self.weight_N)

    def normalized(self, thrust_N: float) -> float:
        """u ∈ [0, 1] for a collective thrust (N) ≥ 0; thrust above T_max saturates at 1, as PX4's mixer does."""
        t = finite_number(thrust_N, "thrust_N")
        if t < 0:
            raise ValueError(f"thrust_N must be >= 0 N (a quadrotor cannot push down), got {t}")
        r = min(t / self.thrust_max_N, 1.0)
        k = self.curve_factor
        if k < 1e-9:
            return r
        b = 1.0 - k  # k u² + b u − r = 0, the root in [0, 1]; 2r / (b + √(b² + 4kr)) avoids b − √… cancellation
        return 2.0 * r / (b + math.sqrt(b * b + 4.0 * k * r)) if r > 0 else 0.0

    def newtons(self, normalized: float) -> float:
        """T (N) for PX4's normalised thrust u ∈ [0, 1]."""
        u = finite_number(normalized, "normalized")
        if not 0.0 <= u <= 1.0:
            raise ValueError(f"normalized thrust must lie in [0, 1], got {u}")
        k = self.curve_factor
        return self.thrust_max_N * ((1.0 - k) * u + k * u * u)
