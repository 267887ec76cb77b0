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
from typing import Optional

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
