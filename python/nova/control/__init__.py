"""Control: the quadrotor model, the reference generator and the SQP-RTI NMPC (native, :mod:`nova._core.control`).

Build the native objects from the typed configuration::

    cfg = nova.load_config()
    mpc = nova.control.nmpc_from_config(cfg)
    ref = nova.control.reference_generator_from_config(cfg)
    r = mpc.solve(x0, ref.generate(x0[:3], x0[6:10], t, pixel_x), obstacles_T)
    r.thrust_N, r.thrust_normalized, r.body_rates     # flight-controller command
"""

from __future__ import annotations

import math
from typing import Optional, Sequence

import numpy as np

from nova._core.control import (
    Nmpc,
    NmpcResult,
    NmpcSettings,
    QuadrotorParams,
    ReferenceGenerator,
    ReferenceSettings,
    hocbf,
    make_reference,
    quadrotor_dynamics,
    rk4_step,
    rk4_step_sensitivities,
    solve_qp,
)
from nova.config import NovaConfig

__all__ = [
    "DisturbanceObserver",
    "Nmpc",
    "NmpcResult",
    "NmpcSettings",
    "QuadrotorParams",
    "ReferenceGenerator",
    "ReferenceSettings",
    "hocbf",
    "make_reference",
    "nmpc_from_config",
    "nmpc_settings_from_config",
    "quadrotor_params_from_config",
    "quadrotor_dynamics",
    "reference_generator_from_config",
    "reference_settings_from_config",
    "fov_extra_height",
    "rk4_step",
    "rk4_step_sensitivities",
    "solve_qp",
]


def quadrotor_params_from_config(cfg: Optional[NovaConfig] = None) -> QuadrotorParams:
    """The vehicle model of `cfg.control.vehicle` (defaults when `cfg` is None)."""
    v = (cfg or NovaConfig()).control.vehicle
    return QuadrotorParams(
        mass=v.mass_kg,
        k_tau=v.k_tau,
        k_mu=v.k_mu,
        arm_length=v.arm_length_m,
        inertia=v.inertia,
        u_min=v.u_min,
        u_max=v.u_max,
    )


def nmpc_settings_from_config(cfg: Optional[NovaConfig] = None, **overrides) -> NmpcSettings:
    """NmpcSettings of `cfg.control` (the warm-start shift is the control period 1/rate_hz); keyword overrides
    replace single settings, e.g. ``max_iterations=20``."""
    cfg = cfg or NovaConfig()
    n = cfg.control.nmpc
    kw = dict(
        model=quadrotor_params_from_config(cfg),
        horizon=n.horizon,
        dt=n.dt,
        Qx=n.Qx,
        Qu=n.Qu,
        Q_orbit=n.Q_orbit,
        v_max=n.v_max,
        omega_max=n.omega_max,
        cbf_lambda=n.cbf_lambda,
        cbf_radius=n.cbf_radius_m,
        slack_weight=n.slack_weight,
        state_bound_weight=n.state_bound_weight,
        u_ref=n.u_ref,
        max_iterations=n.max_iterations,
        max_obstacles=n.max_obstacles,
        shift_s=1.0 / cfg.control.rate_hz,
        qp_max_iterations=n.qp_max_iterations,
    )
    unknown = set(overrides) - set(kw) - {"step_tol", "line_search_steps"}
    if unknown:
        raise ValueError(f"unknown NMPC setting(s): {sorted(unknown)}")
    kw.update(overrides)
    return NmpcSettings(**kw)


def nmpc_from_config(cfg: Optional[NovaConfig] = None, **overrides) -> Nmpc:
    """A ready NMPC for `cfg` (see :func:`nmpc_settings_from_config`)."""
    return Nmpc(nmpc_settings_from_config(cfg, **overrides))


def reference_settings_from_config(cfg: Optional[NovaConfig] = None) -> ReferenceSettings:
    """ReferenceSettings of `cfg.control.reference`, with the camera's fx, cx and the NMPC's horizon and dt."""
    cfg = cfg or NovaConfig()
    r, cam, n = cfg.control.reference, cfg.camera, cfg.control.nmpc
    return ReferenceSettings(
        d_safe=r.d_safe_m,
        ramp_s=r.ramp_s,
        vertical_offset=r.vertical_offset_m,
        fx=cam.fx,
        cx=cam.cx,
        horizon=n.horizon,
        dt=n.dt,
    )


def reference_generator_from_config(cfg: Optional[NovaConfig] = None) -> ReferenceGenerator:
    """A ReferenceGenerator for `cfg`."""
    return ReferenceGenerator(reference_settings_from_config(cfg))


GRAVITY_MPS2 = 9.81


class DisturbanceObserver:
    """The relative acceleration in T that the NMPC's model lacks: d = v̇_T − (R(q) e_z T/m + g).

    It collects the target's own acceleration (braking, turning: T moves with it), rotor drag, wind and the mass
    error. A critically damped second-order observer on the UKF's v_T (ω = `bandwidth_rad_s`):
    v̂ ← v̂ + Δt (a_model + d̂) + 2ω Δt (v_T − v̂), d̂ ← d̂ + ω² Δt (v_T − v̂), where a_model is the model's
    acceleration for the thrust commanded over the last interval along the current attitude. d̂ is clipped to
    `max_mps2` (horizontal norm, and |d_z|). Its estimate feeds :meth:`ReferenceGenerator.generate`'s a_dist_T.
    """

    def __init__(self, mass_kg: float, bandwidth_rad_s: float = 3.0, max_mps2: float = 6.0) -> None:
        if not (math.isfinite(mass_kg) and mass_kg > 0):
            raise ValueError(f"mass_kg must be finite and > 0, got {mass_kg}")
        if not (math.isfinite(bandwidth_rad_s) and bandwidth_rad_s > 0):
            raise ValueError(f"bandwidth_rad_s must be finite and > 0, got {bandwidth_rad_s}")
        if not (math.isfinite(max_mps2) and max_mps2 >= 0):
            raise ValueError(f"max_mps2 must be finite and >= 0, got {max_mps2}")
        self.mass_kg, self.omega, self.max_mps2 = float(mass_kg), float(bandwidth_rad_s), float(max_mps2)
        self.reset()

    def reset(self) -> None:
        """Forget the estimate (d̂ = 0); the next :meth:`update` only initialises v̂."""
        self._t: Optional[float] = None
        self._v_hat = np.zeros(3)
        self._thrust_N = self.mass_kg * GRAVITY_MPS2
        self.d_hat = np.zeros(3)

    def set_thrust(self, thrust_N: float) -> None:
        """The collective thrust (N) commanded from now until the next update."""
        self._thrust_N = float(thrust_N)

    def update(self, t: float, v_T: Sequence[float], q_TB: Sequence[float]) -> np.ndarray:
        """Step to time t with the UKF's v_T (m/s) and attitude q_TB [w, x, y, z]; returns d̂ (m/s², T)."""
        v = np.asarray(v_T, dtype=float)
        q = np.asarray(q_TB, dtype=float)
        if v.shape != (3,) or q.shape != (4,) or not (np.all(np.isfinite(v)) and np.all(np.isfinite(q))):
            raise ValueError(f"v_T must be finite (3,) and q_TB finite (4,), got {v} and {q}")
        if self._t is None or not t > self._t:
            if self._t is None:
                self._v_hat = v.copy()
            self._t = float(t)
            return self.d_hat
        dt = min(float(t) - self._t, 0.2)
        self._t = float(t)
        w, x, y, z = q / np.linalg.norm(q)
        e_z = np.array([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)])
        a_model = e_z * self._thrust_N / self.mass_kg - np.array([0.0, 0.0, GRAVITY_MPS2])
        self._v_hat = self._v_hat + dt * (a_model + self.d_hat)
        err = v - self._v_hat
        self._v_hat = self._v_hat + 2.0 * self.omega * dt * err
        d = self.d_hat + self.omega ** 2 * dt * err
        h = math.hypot(d[0], d[1])
        if h > self.max_mps2:
            d[:2] *= self.max_mps2 / h
        d[2] = float(np.clip(d[2], -self.max_mps2, self.max_mps2))
        self.d_hat = d
        return self.d_hat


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
    y_d = np.cross(z_d, [math.cos(psi), math.sin(psi), 0.0])
    y_d /= np.linalg.norm(y_d)
    R = np.column_stack([np.cross(y_d, z_d), y_d, z_d])
    c = R @ c_B
    eps = math.atan2(c[2], math.hypot(c[0], c[1]))
    e_max = eps + math.radians(margin_deg)  # the target may not sit higher than this elevation
    if e_max >= 0.5 * math.pi - 1e-3:
        return 0.0
    h_needed = -dist * math.tan(max(e_max, -0.5 * math.pi + 1e-3))
    return float(np.clip(h_needed - vertical_offset_m, 0.0, max_extra_m))
