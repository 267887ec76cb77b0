"""Control: the quadrotor model, the reference generator and the SQP-RTI NMPC (native, :mod:`nova._core.control`),
and the control stage around them (:class:`NmpcController`).

Build the native objects from the typed configuration::

    cfg = nova.load_config()
    mpc = nova.control.nmpc_from_config(cfg)
    ref = nova.control.reference_generator_from_config(cfg)
    r = mpc.solve(x0, ref.generate(x0[:3], x0[6:10], t, pixel_x), obstacles_T)
    r.thrust_N, r.thrust_normalized, r.body_rates     # flight-controller command

or the whole control stage, fed one :class:`ControlInput` per tick::

    ctl = nova.control.NmpcController(cfg, d_safe_m=6.0)
    out = ctl.command(nova.control.ControlInput(t, p_T, v_T, q_TB, w_B))
    out.thrust_N, out.body_rates, out.status
"""

from __future__ import annotations

from nova._core.control import (
    Nmpc,
    NmpcResult,
    NmpcSettings,
    QuadrotorParams,
    ReferenceGenerator,
    ReferenceSettings,
    cone_cbf,
    hocbf,
    make_reference,
    quadrotor_dynamics,
    rk4_step,
    rk4_step_sensitivities,
    solve_qp,
)
from nova.control.controller import ControlInput, ControlOutput, NmpcController
from nova.control.disturbance import DisturbanceObserver, fov_extra_height
from nova.control.factories import (
    nmpc_from_config,
    nmpc_settings_from_config,
    quadrotor_params_from_config,
    reference_generator_from_config,
    reference_settings_from_config,
)
from nova.control.drag_estimate import DragEstimator
from nova.control.hover_thrust import HoverThrustEstimator

__all__ = [
    "ControlInput",
    "ControlOutput",
    "DisturbanceObserver",
    "DragEstimator",
    "HoverThrustEstimator",
    "Nmpc",
    "NmpcController",
    "NmpcResult",
    "NmpcSettings",
    "QuadrotorParams",
    "ReferenceGenerator",
    "ReferenceSettings",
    "cone_cbf",
    "fov_extra_height",
    "hocbf",
    "make_reference",
    "nmpc_from_config",
    "nmpc_settings_from_config",
    "quadrotor_dynamics",
    "quadrotor_params_from_config",
    "reference_generator_from_config",
    "reference_settings_from_config",
    "rk4_step",
    "rk4_step_sensitivities",
    "solve_qp",
]
