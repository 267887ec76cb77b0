"""What the NMPC's model lacks, estimated and compensated: the disturbance observer and the field-of-view climb
(docs/control.md, "Disturbance feed-forward, field-of-view climb, rate lead")."""

from __future__ import annotations

import math
from typing import Optional, Sequence

import numpy as np

from nova.rotations import rotation_matrix as _rotation

__all__ = ["DisturbanceObserver", "GRAVITY_MPS2", "fov_extra_height"]

GRAVITY_MPS2 = 9.81


class DisturbanceObserver:
    """The relative acceleration in T that the NMPC's model lacks: d = v̇_T − (R(q) e_z T/m + g + a_model), with
    a_model the model's rotor drag (control.vehicle.rotor_drag; zero in the seed's model).

    It has two parts, estimated separately so that neither closes a fast loop through the controller's own lag:

    * the drone's own (rotor drag, wind, mass error, motor lag), from the IMU: d_D = R(q) (f_B − e_z T/m) with f_B
      the accelerometer's specific force and T the thrust commanded over the last interval, low-pass filtered
      at `imu_bandwidth_rad_s`;
    * the target's (braking, turning: T moves with it), d_T = −a_target, from the UKF's v_T, whose prediction
      integrates the IMU and whose vision corrections carry the target's motion: a critically damped observer
      v̂ ← v̂ + Δt (R f_B + g + d̂_T) + 2ω Δt (v_T − v̂), d̂_T ← d̂_T + ω² Δt (v_T − v̂), ω = `bandwidth_rad_s`.

    Without an IMU sample (``f_B=None``) the second observer runs on the model's acceleration R e_z T/m + g and
    estimates the whole d (slower to trust: the controller's lag then feeds back). d̂ = d̂_D + d̂_T is clipped to
    `max_mps2` (horizontal norm, and |d_z|). It feeds :meth:`ReferenceGenerator.generate`'s a_dist_T.
    """

    def __init__(self, mass_kg: float, bandwidth_rad_s: float = 1.5, max_mps2: float = 6.0,
                 imu_bandwidth_rad_s: float = 5.0) -> None:
        for what, v, lo in (("mass_kg", mass_kg, 0.0), ("bandwidth_rad_s", bandwidth_rad_s, 0.0),
                            ("imu_bandwidth_rad_s", imu_bandwidth_rad_s, 0.0)):
            if not (math.isfinite(v) and v > lo):
                raise ValueError(f"{what} must be finite and > 0, got {v}")
        if not (math.isfinite(max_mps2) and max_mps2 >= 0):
            raise ValueError(f"max_mps2 must be finite and >= 0, got {max_mps2}")
        self.mass_kg, self.omega, self.max_mps2 = float(mass_kg), float(bandwidth_rad_s), float(max_mps2)
        self.omega_imu = float(imu_bandwidth_rad_s)
        self.reset()

    def reset(self) -> None:
        """Forget the estimate (d̂ = 0); the next :meth:`update` only initialises v̂."""
        self._t: Optional[float] = None
        self._v_hat = np.zeros(3)
        self._thrust_N = self.mass_kg * GRAVITY_MPS2
        self.d_drone = np.zeros(3)
        self.d_target = np.zeros(3)
        self.d_hat = np.zeros(3)

    def set_mass(self, mass_kg: float) -> None:
        """The mass (kg) that turns the commanded thrust into acceleration from now on (the hover-thrust estimate's
        effective mass, docs/control.md "Thrust honesty")."""
        if not (math.isfinite(mass_kg) and mass_kg > 0):
            raise ValueError(f"mass_kg must be finite and > 0, got {mass_kg}")
        self.mass_kg = float(mass_kg)

    def set_thrust(self, thrust_N: float) -> None:
        """The collective thrust (N) commanded from now until the next update."""
        self._thrust_N = float(thrust_N)

    def update(self, t: float, v_T: Sequence[float], q_TB: Sequence[float],
               f_B: Optional[Sequence[float]] = None, a_model_T: Optional[Sequence[float]] = None) -> np.ndarray:
        """Step to time t with the UKF's v_T (m/s), attitude q_TB [w, x, y, z] and the latest accelerometer
        specific force f_B (m/s², body; None: none); returns d̂ (m/s², T). `a_model_T` is an acceleration the
        NMPC's model already has beyond thrust and gravity (its rotor drag, m/s², T; None: none): the drone's
        part leaves it out, d_D = R (f_B − e_z T/m) − a_model, so that it is not fed forward twice."""
        v = np.asarray(v_T, dtype=float)
        q = np.asarray(q_TB, dtype=float)
        f = None if f_B is None else np.asarray(f_B, dtype=float)
        a_m = np.zeros(3) if a_model_T is None else np.asarray(a_model_T, dtype=float)
        if a_m.shape != (3,) or not np.all(np.isfinite(a_m)):
            raise ValueError(f"a_model_T must be finite (3,), got {a_m}")
        if v.shape != (3,) or q.shape != (4,) or not (np.all(np.isfinite(v)) and np.all(np.isfinite(q))):
            raise ValueError(f"v_T must be finite (3,) and q_TB finite (4,), got {v} and {q}")
        if f is not None and (f.shape != (3,) or not np.all(np.isfinite(f))):
            raise ValueError(f"f_B must be finite (3,), got {f}")
        if self._t is None or not t > self._t:
            if self._t is None:
                self._v_hat = v.copy()
            self._t = float(t)
            return self.d_hat
        dt = min(float(t) - self._t, 0.2)
        self._t = float(t)
        R = _rotation(q / np.linalg.norm(q))
        g = np.array([0.0, 0.0, -GRAVITY_MPS2])
        if f is not None:
            raw = R @ (f - np.array([0.0, 0.0, self._thrust_N / self.mass_kg])) - a_m
            self.d_drone = self.d_drone + min(1.0, self.omega_imu * dt) * (raw - self.d_drone)
            a_in = R @ f + g
        else:
            a_in = R[:, 2] * self._thrust_N / self.mass_kg + g + a_m
        self._v_hat = self._v_hat + dt * (a_in + self.d_target)
        err = v - self._v_hat
        self._v_hat = self._v_hat + 2.0 * self.omega * dt * err
        self.d_target = self.d_target + self.omega ** 2 * dt * err
        self.d_hat = self.clipped(self.d_drone + self.d_target)
        return self.d_hat

    def d_drone_clipped(self) -> np.ndarray:
        """The drone's own part d̂_D alone, clipped like d̂ (the "drone" feed-forward)."""
        return self.clipped(self.d_drone)

    def d_target_clipped(self) -> np.ndarray:
        """The target's part d̂_T alone, clipped like d̂ (the "target" feed-forward)."""
        return self.clipped(self.d_target)

    def clipped(self, d: np.ndarray) -> np.ndarray:
        """d bounded to max_mps2 in horizontal norm and in |d_z| (a copy)."""
        d = np.array(d, dtype=float)
        h = math.hypot(d[0], d[1])
        if h > self.max_mps2:
            d[:2] *= self.max_mps2 / h
        d[2] = float(np.clip(d[2], -self.max_mps2, self.max_mps2))
        return d


def fov_extra_height(p_T: Sequence[float], a_dist_T: Sequence[float], optical_axis_B: Sequence[float],
                     vertical_offset_m: float, d_safe_m: float, margin_deg: float, max_extra_m: float) -> float:
    """Climb (m, ≥ 0, ≤ max_extra_m) above `vertical_offset_m` that keeps the target at most `margin_deg` above a
    body-fixed camera's optical axis at the tilt the disturbance needs.

    The expected attitude has its thrust axis along −a − g and faces the target (the reference's q̄); its optical
    axis (R · optical_axis_B) has elevation ε. From height h at horizontal distance d (the current one, at least
    d_safe) the target lies at elevation −atan(h/d), i.e. −atan(h/d) − ε above the axis; the climb is the h that
    brings this to `margin_deg`, less the vertical offset. Zero while the target stays inside the margin.
    """
    if max_extra_m <= 0:
        return 0.0
    p = np.asarray(p_T, dtype=float)
    a = np.asarray(a_dist_T, dtype=float)
    c_B = np.asarray(optical_axis_B, dtype=float)
    dist = max(float(d_safe_m), math.hypot(p[0], p[1]))
    psi = math.atan2(-p[1], -p[0]) if math.hypot(p[0], p[1]) > 1e-6 else 0.0
    z_d = np.array([-a[0], -a[1], GRAVITY_MPS2 - a[2]])
    z_d /= np.linalg.norm(z_d)
    x_d = np.cross([-math.sin(psi), math.cos(psi), 0.0], z_d)
    x_d /= np.linalg.norm(x_d)
    R = np.column_stack([x_d, np.cross(z_d, x_d), z_d])
    c = R @ c_B
    eps = math.atan2(c[2], math.hypot(c[0], c[1]))
    e_max = eps + math.radians(margin_deg)  # the target may not sit higher than this elevation
    if e_max >= 0.5 * math.pi - 1e-3:
        return 0.0
    h_needed = -dist * math.tan(max(e_max, -0.5 * math.pi + 1e-3))
    return float(np.clip(h_needed - vertical_offset_m, 0.0, max_extra_m))
