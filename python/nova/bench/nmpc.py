"""`nova bench nmpc`: closed-loop SQP-RTI timing (K = 0, 10 and 16 obstacle points) and a CasADi + IPOPT reference.

The plant is the NMPC's own model (RK4 over the 50 Hz control period, quaternion renormalised) flying in a world
frame W; the target moves on a circle, so the controller sees the robot and the obstacle points in the translating
target frame T (p_T = p_W − c(t), v_T = v_W − ċ(t)). Ten obstacle points stand near the path. For a few states
of the K = 10 loop the same OCP is solved to convergence by CasADi + IPOPT (multiple shooting) and by our SQP
(many iterations), both started from the RTI prediction of that step; `solution_gap` is the largest
‖z_ours − z_ipopt‖∞ / max(1, ‖z_ipopt‖∞) over those states, z = (U, X).
`python_overhead_us` is the median time of one Python control step (reference generation, solve, reading u0,
thrust and rates) minus the time spent inside the C++ solve.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time

import numpy as np

NAME = "nmpc"
HELP = "closed-loop NMPC step timing (K = 0 / 10 / 16) and the IPOPT reference (time and solution gap)"

RATE_HZ = 50.0
RADIUS_W = 3.0     # target circle radius (m)
OMEGA_W = 0.25     # target angular rate on the circle (rad/s)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--steps", type=int, default=500, help="closed-loop steps per case (50 Hz)")
    parser.add_argument("--ipopt-samples", type=int, default=8, help="states solved by IPOPT for time and gap")


def _target(t: float):
    c = np.array([RADIUS_W * math.cos(OMEGA_W * t), RADIUS_W * math.sin(OMEGA_W * t), 0.0])
    cd = np.array([-RADIUS_W * OMEGA_W * math.sin(OMEGA_W * t), RADIUS_W * OMEGA_W * math.cos(OMEGA_W * t), 0.0])
    return c, cd


def _obstacles_W(n: int = 10) -> np.ndarray:
    """Ten points of a thin vertical post next to the goal region: the CBFs stay active during the approach; beyond
    ten (the TTC points), those of a second post 1.5 m further (the geometry memory's points along the plan)."""
    post = [[9.6, 1.6 + 0.1 * (i % 2), 0.3 + 0.3 * i] for i in range(10)]
    second = [[9.6, 3.1 + 0.1 * (i % 2), 0.3 + 0.5 * i] for i in range(max(0, n - 10))]
    return np.array(post + second)[:n]


def _start_state() -> np.ndarray:
    from nova._core import geometry as g

    x = np.zeros(13)
    x[0:3] = [RADIUS_W + 8.0, 1.5, 1.5]
    x[6:10] = g.yaw_quat(math.atan2(-1.5, -8.0))
    return x


def closed_loop(mpc, refgen, params, steps: int, with_obstacles: bool, record: bool = False, n_obstacles: int = 10):
    """Run the loop; returns per-step C++ times (µs), Python wall times (µs), the records and the min clearance."""
    from nova.control import rk4_step

    x_W = _start_state()
    obs_W = _obstacles_W(n_obstacles)
    dt = 1.0 / RATE_HZ
    cpp_us, wall_us, records, cpu_us, qp_its = [], [], [], [], []
    min_clear = math.inf
    mpc.reset()
    for i in range(steps):
        t = i * dt
        c, cd = _target(t)
        x_T = x_W.copy()
        x_T[0:3] -= c
        x_T[3:6] -= cd
        obs_T = obs_W - c if with_obstacles else None
        vel_T = -cd if with_obstacles else None  # points static in W move in T at −v_target
        t0 = time.perf_counter_ns()
        ref = refgen.generate(x_T[0:3], x_T[6:10], t)
        r = mpc.solve(x_T, ref, obs_T, vel_T)
        u0, _thrust, _rates = r.u0, r.thrust_N, r.body_rates
        wall_us.append((time.perf_counter_ns() - t0) / 1e3)
        cpp_us.append(r.solve_time_us)
        cpu_us.append(r.solve_cpu_us)
        qp_its.append(r.qp_iterations)
        if not r.ok:
            raise RuntimeError(f"NMPC step {i} failed: {r.status}")
        if record:
            records.append((x_T.copy(), ref.copy(), None if obs_T is None else obs_T.copy(), r.X.copy(), r.U.copy(),
                            None if vel_T is None else np.tile(vel_T, (len(obs_W), 1))))
        x_W = rk4_step(x_W, u0, dt, params)
        x_W[6:10] /= np.linalg.norm(x_W[6:10])
        if with_obstacles:
            min_clear = min(min_clear, float(np.min(np.linalg.norm(obs_W - x_W[0:3], axis=1))))
    closed_loop.last_cpu_us, closed_loop.last_qp_iterations = np.array(cpu_us), np.array(qp_its)
    return np.array(cpp_us), np.array(wall_us), records, min_clear


def _ipopt_part(settings_kwargs, records, samples: int, log):
    from nova.control import nmpc_from_config, nmpc_settings_from_config

    try:
        from nova.control.ipopt_reference import IpoptReference

        import casadi  # noqa: F401
    except ImportError:
        log("casadi is NOT installed: the IPOPT reference is skipped (pip install casadi, or nova[test]); "
            "ipopt_median_us and solution_gap are null")
        return None, None
    settings = nmpc_settings_from_config(**settings_kwargs)
    ref_solver = IpoptReference(settings, n_obstacles=10)
    ours = nmpc_from_config(**{**settings_kwargs, "max_iterations": 1000, "step_tol": 1e-11, "shift_s": 0.0})
    idx = np.linspace(len(records) // 10, len(records) - 1, samples).astype(int)
    times, gaps = [], []
    for j in idx:
        x0, ref, obs, X_rti, U_rti, vel = records[j]
        X_ip, U_ip, ok = ref_solver.solve(x0, ref, obs, X_init=X_rti, U_init=U_rti, obstacle_velocities_T=vel)
        if not ok:
            log(f"  IPOPT did not converge at step {j}: {ref_solver.last_status}")
            continue
        times.append(ref_solver.last_time_us)
        ours.set_warm_start(U_rti)
        r = ours.solve(x0, ref, obs, vel)
        z_ip = np.concatenate([U_ip.ravel(), X_ip.ravel()])
        z_us = np.concatenate([r.U.ravel(), r.X.ravel()])
        gap = float(np.max(np.abs(z_us - z_ip)) / max(1.0, np.max(np.abs(z_ip))))
        gaps.append(gap)
        log(f"  step {j:4d}: IPOPT {ref_solver.last_time_us / 1e3:7.1f} ms, our SQP {r.iterations:3d} it "
            f"{r.solve_time_us / 1e3:6.2f} ms, gap {gap:.2e}")
    if not times:
        return None, None
    return float(np.median(times)), float(np.max(gaps))


def run(args: argparse.Namespace) -> int:
    from nova.config import NovaConfig
    from nova.control import (nmpc_from_config, quadrotor_params_from_config,
                              reference_generator_from_config)

    log = (lambda *a: print(*a, file=sys.stderr)) if args.json else print
    if args.steps < 20:
        raise ValueError(f"--steps must be >= 20, got {args.steps}")
    if args.ipopt_samples < 0:
        raise ValueError(f"--ipopt-samples must be >= 0, got {args.ipopt_samples}")
    cfg = NovaConfig.from_dict({"control": {"rate_hz": RATE_HZ}})
    params = quadrotor_params_from_config(cfg)
    refgen = reference_generator_from_config(cfg)
    mpc = nmpc_from_config(cfg)
    warm = min(20, args.steps // 10)

    k0_cpp, k0_wall, _, _ = closed_loop(mpc, refgen, params, args.steps, with_obstacles=False)
    k0_cpu = closed_loop.last_cpu_us[warm:]
    k10_cpp, k10_wall, records, clear = closed_loop(mpc, refgen, params, args.steps, with_obstacles=True,
                                                    record=args.ipopt_samples > 0)
    k10_cpu, k10_its = closed_loop.last_cpu_us[warm:], closed_loop.last_qp_iterations[warm:]
    # The geometry memory's 6 points beside the TTC points' 10 (pipeline.geometry_memory, opt-in) need a solver
    # sized for 16; the K = 10 loop on that solver tells what the size alone costs.
    mpc16 = nmpc_from_config(cfg.updated({"control": {"nmpc": {"max_obstacles": 16}}}))
    k16_cpp, _, _, clear16 = closed_loop(mpc16, refgen, params, args.steps, with_obstacles=True, n_obstacles=16)
    k16 = k16_cpp[warm:]
    k10_cap16 = closed_loop(mpc16, refgen, params, args.steps, with_obstacles=True)[0][warm:]
    k0, k10 = k0_cpp[warm:], k10_cpp[warm:]
    overhead = float(np.median(np.concatenate([k0_wall[warm:] - k0, k10_wall[warm:] - k10])))
    log(f"NMPC SQP-RTI, N = {cfg.control.nmpc.horizon}, dt = {cfg.control.nmpc.dt} s, {args.steps} steps at "
        f"{RATE_HZ:.0f} Hz (first {warm} not timed)")
    log(f"  K = 0 : median {np.median(k0):7.1f} µs, p99 {np.percentile(k0, 99):7.1f} µs, max {k0.max():7.1f} µs")
    log(f"  K = 10: median {np.median(k10):7.1f} µs, p99 {np.percentile(k10, 99):7.1f} µs, max {k10.max():7.1f} µs"
        f" (closest approach to an obstacle point {clear:.2f} m, Q_max = {cfg.control.nmpc.cbf_radius_m} m)")
    log(f"  K = 16: median {np.median(k16):7.1f} µs, p99 {np.percentile(k16, 99):7.1f} µs, max {k16.max():7.1f} µs"
        f" (closest approach {clear16:.2f} m; the TTC points and the geometry memory's, on a solver sized for 16)")
    log(f"  K = 10 on that solver sized for 16 points: median {np.median(k10_cap16):7.1f} µs, p99 "
        f"{np.percentile(k10_cap16, 99):7.1f} µs")
    log(f"  process CPU time of the same steps (excludes preemption on a shared machine): K = 0 median "
        f"{np.median(k0_cpu):.1f} µs, p99 {np.percentile(k0_cpu, 99):.1f} µs; K = 10 median {np.median(k10_cpu):.1f} µs,"
        f" p99 {np.percentile(k10_cpu, 99):.1f} µs")
    slow = k10 > 1000.0
    log(f"  K = 10 steps over 1 ms: {int(slow.sum())} (their CPU time median "
        f"{np.median(k10_cpu[slow]) if slow.any() else 0.0:.0f} µs, QP iterations median "
        f"{np.median(k10_its[slow]) if slow.any() else 0:.0f}; QP iterations over all steps: median "
        f"{np.median(k10_its):.0f}, max {k10_its.max()})")
    log(f"  Python step overhead (reference + solve call + reading the command): median {overhead:.1f} µs")

    ipopt_us, gap = (None, None)
    if args.ipopt_samples > 0:
        log(f"CasADi + IPOPT reference on {args.ipopt_samples} states of the K = 10 loop:")
        ipopt_us, gap = _ipopt_part({}, records, args.ipopt_samples, log)
        if ipopt_us is not None:
            log(f"  IPOPT median {ipopt_us:.0f} µs = {ipopt_us / np.median(k10):.0f}× the RTI step; "
                f"largest solution gap {gap:.2e}")
    out = {
        "rti_k0_median_us": float(np.median(k0)),
        "rti_k10_median_us": float(np.median(k10)),
        "rti_k10_p99_us": float(np.percentile(k10, 99)),
        "rti_k16_median_us": float(np.median(k16)),
        "rti_k16_p99_us": float(np.percentile(k16, 99)),
        "rti_k10_capacity16_median_us": float(np.median(k10_cap16)),
        "ipopt_median_us": ipopt_us,
        "solution_gap": gap,
        "python_overhead_us": overhead,
    }
    print(json.dumps(out) if args.json else json.dumps(out, indent=2))
    return 0
