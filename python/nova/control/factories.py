"""The native control objects from the typed configuration: vehicle model, NMPC settings and solver, reference
settings and generator. Every NMPC and reference generator of the stack, the simulator and the benchmarks is built
here."""

from __future__ import annotations

import math
from typing import Optional

from nova._core.control import Nmpc, NmpcSettings, QuadrotorParams, ReferenceGenerator, ReferenceSettings
from nova.config import NovaConfig

__all__ = [
    "nmpc_from_config",
    "nmpc_settings_from_config",
    "quadrotor_params_from_config",
    "reference_generator_from_config",
    "reference_settings_from_config",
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
        drag_xy=v.rotor_drag[0],
        drag_z=v.rotor_drag[2],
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
        cbf_form=n.cbf_form,
        slack_weight=n.slack_weight,
        state_bound_weight=n.state_bound_weight,
        u_ref=n.u_ref,
        max_iterations=n.max_iterations,
        max_obstacles=n.max_obstacles,
        shift_s=1.0 / cfg.control.rate_hz,
        qp_max_iterations=n.qp_max_iterations,
        tilt_max=math.radians(n.tilt_max_deg),
        multiple_shooting=n.shooting == "multiple",
        gap_weight=n.gap_weight,
    )
    unknown = set(overrides) - set(kw) - {"step_tol", "line_search_steps"}
    if unknown:
        raise ValueError(f"unknown NMPC setting(s): {sorted(unknown)}")
    kw.update(overrides)
    return NmpcSettings(**kw)


def nmpc_from_config(cfg: Optional[NovaConfig] = None, **overrides) -> Nmpc:
    """A ready NMPC for `cfg` (see :func:`nmpc_settings_from_config`)."""
    return Nmpc(nmpc_settings_from_config(cfg, **overrides))


def reference_settings_from_config(cfg: Optional[NovaConfig] = None, *, d_safe_m: Optional[float] = None,
                                   vertical_offset_m: Optional[float] = None) -> ReferenceSettings:
    """ReferenceSettings of `cfg.control.reference`, with the camera's fx, cx and the NMPC's horizon and dt;
    `d_safe_m` and `vertical_offset_m` replace the configured ones (a mission's own distance and height)."""
    cfg = cfg or NovaConfig()
    r, cam, n = cfg.control.reference, cfg.camera, cfg.control.nmpc
    return ReferenceSettings(
        d_safe=r.d_safe_m if d_safe_m is None else float(d_safe_m),
        ramp_s=r.ramp_s,
        vertical_offset=r.vertical_offset_m if vertical_offset_m is None else float(vertical_offset_m),
        fx=cam.fx,
        cx=cam.cx,
        horizon=n.horizon,
        dt=n.dt,
    )


def reference_generator_from_config(cfg: Optional[NovaConfig] = None, *, d_safe_m: Optional[float] = None,
                                    vertical_offset_m: Optional[float] = None) -> ReferenceGenerator:
    """A ReferenceGenerator for `cfg` (see :func:`reference_settings_from_config`)."""
    return ReferenceGenerator(reference_settings_from_config(cfg, d_safe_m=d_safe_m,
                                                             vertical_offset_m=vertical_offset_m))
