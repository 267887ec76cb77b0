"""`nova bench track`: the controller alone on a plant that differs from its model, the target on four paths.

Control only (issue 22): the controller is given the true relative state (perfect perception, the target's
estimated acceleration left to the controller's own observer), and flies the simulator's plant and PX4-like rate
loop (:func:`nova.sim.vehicle.flight_vehicle`) with the plant profile given (``--plant``: another airframe, a weak
battery, a slower rate loop …). The target moves on a path (:data:`PATHS`); the drone starts hovering d_safe behind
it. Scored after ``--settle`` seconds: RMS of the horizontal distance − d_safe and of the height error, the largest
tilt, the smallest distance, and whether the vehicle was lost (tilt past 90°, ground contact).

Beside NOVA's NMPC flies a plain PD baseline (:class:`PdController`): PD on the relative position with the target's
*true* acceleration fed forward, the same thrust model and tilt limit; it is not weakened to make NOVA look good.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import asdict, dataclass
from typing import Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np

NAME = "track"
HELP = "controller alone on a differing plant: NMPC vs a PD on four target paths (RMS to d_safe, tilt, loss)"

POST_X_M = 80.0  # the post beside the line path (``fly(post_offset_m=…)``), reached after ≈ 9 s
POST_Z_M = (0.5, 1.5, 2.5, 3.5, 4.5)  # its five points' heights (m): the drone flies 1–4 m high

RATE_HZ = 50.0
PLANT_HZ = 1000.0
TARGET_Z_M = 1.0  # the target's centre above the ground (m)
ACCEL_MPS2 = 5.0  # the target's acceleration on starting and stopping (m/s²)

Kinematics = Tuple[np.ndarray, np.ndarray, np.ndarray]  # p_W, v_W, a_W of the target


def _ramped_speed(t: float, v: float, a: float = ACCEL_MPS2) -> Tuple[float, float, float]:
    """Distance, speed and acceleration along the path of a start from rest at a up to v."""
    t1 = v / a
    if t < t1:
        return 0.5 * a * t * t, a * t, a
    return 0.5 * a * t1 * t1 + v * (t - t1), v, 0.0


def line(speed_mps: float = 10.0) -> Callable[[float], Kinematics]:
    """Straight along +x from rest, accelerating at ACCEL_MPS2 to speed_mps."""
    def at(t: float) -> Kinematics:
        s, v, a = _ramped_speed(t, speed_mps)
        return np.array([s, 0.0, TARGET_Z_M]), np.array([v, 0.0, 0.0]), np.array([a, 0.0, 0.0])
    return at


def circle(speed_mps: float = 5.0, radius_m: float = 20.0) -> Callable[[float], Kinematics]:
    """Counter-clockwise on a circle through the origin (centre at +y), from rest to speed_mps."""
    def at(t: float) -> Kinematics:
        s, v, a = _ramped_speed(t, speed_mps)
        th = s / radius_m
        p = np.array([radius_m * math.sin(th), radius_m * (1.0 - math.cos(th)), TARGET_Z_M])
        tang = np.array([math.cos(th), math.sin(th), 0.0])
        normal = np.array([-math.sin(th), math.cos(th), 0.0])
        return p, v * tang, a * tang + (v * v / radius_m) * normal
    return at


def zigzag(speed_mps: float = 8.0, heading_deg: float = 40.0, period_s: float = 8.0) -> Callable[[float], Kinematics]:
    """Constant speed (after the start) with the heading swinging ψ = ψ₀ sin(2π t / P) about +x: lateral
    acceleration up to v ψ₀ 2π / P (4.4 m/s² for 8 m/s, 40°, 8 s). Integrated on a fine grid (exact to 1 mm)."""
    dt = 0.001
    n = int(120.0 / dt) + 2
    tt = np.arange(n) * dt
    ramp = np.array([_ramped_speed(t, speed_mps) for t in tt[: int(speed_mps / ACCEL_MPS2 / dt) + 2]])
    v = np.full(n, speed_mps)
    dv = np.zeros(n)
    v[: len(ramp)] = ramp[:, 1]
    dv[: len(ramp)] = ramp[:, 2]
    w = 2.0 * math.pi / period_s
    psi = math.radians(heading_deg) * np.sin(w * tt)
    dpsi = math.radians(heading_deg) * w * np.cos(w * tt)
    vx, vy = v * np.cos(psi), v * np.sin(psi)
    x = np.concatenate([[0.0], np.cumsum(0.5 * (vx[1:] + vx[:-1]) * dt)])
    y = np.concatenate([[0.0], np.cumsum(0.5 * (vy[1:] + vy[:-1]) * dt)])

    def at(t: float) -> Kinematics:
        i = min(int(round(t / dt)), n - 1)
        c, s = math.cos(psi[i]), math.sin(psi[i])
        acc = dv[i] * np.array([c, s, 0.0]) + v[i] * dpsi[i] * np.array([-s, c, 0.0])
        return np.array([x[i], y[i], TARGET_Z_M]), np.array([vx[i], vy[i], 0.0]), acc
    return at


def stop_go(speed_mps: float = 10.0, cruise_s: float = 5.0, stop_s: float = 3.0) -> Callable[[float], Kinematics]:
    """Along +x: from rest to speed_mps, cruise cruise_s, brake to rest, stand stop_s, and again (±ACCEL_MPS2)."""
    t_ramp = speed_mps / ACCEL_MPS2
    period = 2 * t_ramp + cruise_s + stop_s
    s_ramp = 0.5 * speed_mps * t_ramp
    s_period = 2 * s_ramp + speed_mps * cruise_s

    def at(t: float) -> Kinematics:
        k, tau = divmod(t, period)
        base = k * s_period
        if tau < t_ramp:
            s, v, a = 0.5 * ACCEL_MPS2 * tau * tau, ACCEL_MPS2 * tau, ACCEL_MPS2
        elif tau < t_ramp + cruise_s:
            s, v, a = s_ramp + speed_mps * (tau - t_ramp), speed_mps, 0.0
        elif tau < 2 * t_ramp + cruise_s:
            u = tau - t_ramp - cruise_s
            s = s_ramp + speed_mps * cruise_s + speed_mps * u - 0.5 * ACCEL_MPS2 * u * u
            v, a = speed_mps - ACCEL_MPS2 * u, -ACCEL_MPS2
        else:
            s, v, a = s_period, 0.0, 0.0
        return np.array([base + s, 0.0, TARGET_Z_M]), np.array([v, 0.0, 0.0]), np.array([a, 0.0, 0.0])
    return at


PATHS: Dict[str, Callable[[], Callable[[float], Kinematics]]] = {
    "line": line,
    "circle": circle,
    "zigzag": zigzag,
    "stop-go": stop_go,
}
"""The four paths of issue 22: line 10 m/s, circle 5 m/s R 20 m, zigzag 8 m/s, stop-go 10 m/s."""


class PdController:
    """The baseline: a_cmd = a_target + K_p (p_goal − p) − K_d v_rel in the target frame (the goal d_safe behind the
    target on the horizontal line of sight, at the vertical offset), tilt-limited (``fly`` sets 60°, or the NMPC's
    limit when lower); thrust = m_model |a_cmd − g|
    along the body z the attitude loop is steered to; body rates = K_att · the attitude error, facing the target.

    Gains: a critically damped ω = 1.5 rad/s position loop, K_att = 6 1/s (the rate loop's 50–100 ms fits under)."""

    def __init__(self, mass_kg: float, thrust_max_N: float, d_safe_m: float, vertical_offset_m: float,
                 omega_rad_s: float = 1.5, attitude_gain: float = 6.0, tilt_max_deg: float = 45.0) -> None:
        self.mass_kg, self.thrust_max_N = float(mass_kg), float(thrust_max_N)
        self.d_safe_m, self.offset_m = float(d_safe_m), float(vertical_offset_m)
        self.kp, self.kd = omega_rad_s ** 2, 2.0 * omega_rad_s
        self.k_att = float(attitude_gain)
        self.tan_tilt = math.tan(math.radians(tilt_max_deg))

    def command(self, p_T: np.ndarray, v_T: np.ndarray, q_TB: np.ndarray, a_target: np.ndarray
                ) -> Tuple[float, np.ndarray]:
        from nova.rotations import rotation_matrix, rotvec_between

        r = math.hypot(p_T[0], p_T[1])
        u = np.array([p_T[0], p_T[1], 0.0]) / r if r > 1e-6 else np.array([-1.0, 0.0, 0.0])
        goal = self.d_safe_m * u + np.array([0.0, 0.0, self.offset_m])
        a = a_target + self.kp * (goal - p_T) - self.kd * v_T
        f = a + np.array([0.0, 0.0, 9.81])
        f[2] = max(f[2], 0.2 * 9.81)
        h = math.hypot(f[0], f[1])
        if h > self.tan_tilt * f[2]:
            f[0:2] *= self.tan_tilt * f[2] / h
        z_b = f / np.linalg.norm(f)
        psi = math.atan2(-u[1], -u[0])  # face the target
        x_c = np.array([math.cos(psi), math.sin(psi), 0.0])
        y_b = np.cross(z_b, x_c)
        y_b /= np.linalg.norm(y_b)
        x_b = np.cross(y_b, z_b)
        R_des = np.column_stack([x_b, y_b, z_b])
        R = rotation_matrix(q_TB)
        thrust = float(np.clip(self.mass_kg * float(f @ R[:, 2]), 0.0, self.thrust_max_N))
        return thrust, self.k_att * rotvec_between(q_TB, _quat_of(R_des))


def _quat_of(R: np.ndarray) -> np.ndarray:
    """[w, x, y, z] of a rotation matrix (Shepperd)."""
    tr = np.trace(R)
    if tr > 0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q = [0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s]
    else:
        i = int(np.argmax(np.diag(R)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * math.sqrt(1.0 + R[i, i] - R[j, j] - R[k, k])
        q = [0.0] * 4
        q[0] = (R[k, j] - R[j, k]) / s
        q[1 + i] = 0.25 * s
        q[1 + j] = (R[j, i] + R[i, j]) / s
        q[1 + k] = (R[k, i] + R[i, k]) / s
    q = np.array(q)
    return q / np.linalg.norm(q)


@dataclass
class TrackResult:
    path: str
    controller: str
    rms_distance_error_m: float
    """RMS of (horizontal distance − d_safe) after the settle time (m); NaN when the flight was lost before it."""
    rms_height_error_m: float
    """RMS of the height error to the controller's goal height (the target's + the vertical offset + the NMPC's
    field-of-view climb), after the settle time (m)."""
    climb_max_m: float
    """The NMPC's largest field-of-view climb above the vertical offset (m; 0 for the PD)."""
    distance_min_m: float
    tilt_max_deg: float
    lost: bool
    """Tilt past 90° or the ground touched: the flight is lost (the scores then cover the time up to it)."""
    t_lost_s: Optional[float]
    lost_reason: Optional[str]
    """"tilt" (past 90°) or "ground" (touched it), None when not lost."""
    thrust_saturated_fraction: float
    """Control ticks whose commanded thrust reached the model's full thrust."""
    post_clearance_m: Optional[float] = None
    """With a post: the smallest horizontal distance from the drone to the post's axis (m)."""
    post_swerve_m: Optional[float] = None
    """With a post: the largest sideways deviation from the same flight without the post (m; the wind's drift
    taken out)."""
    post_reaction_m: Optional[float] = None
    """With a post: how far before the post (along x, m) the drone first deviated 0.5 m from the flight without it;
    None if never."""
    height_min_m: Optional[float] = None
    """With a post: the lowest height above the ground after the settle time (m)."""


def fly(path: str, controller: str = "nmpc", config=None, plant="nominal", duration_s: float = 30.0,
        settle_s: float = 5.0, seed: int = 0, d_safe_m: Optional[float] = None,
        post_offset_m: Optional[float] = None, trace: Optional[list] = None,
        speed_mps: Optional[float] = None) -> TrackResult:
    """One flight of `controller` ("nmpc" or "pd") after the target on `path` (a key of :data:`PATHS`) with the
    plant `plant` (a :class:`nova.sim.config.PlantConfig` or a profile name). With `post_offset_m` (line path
    only) a vertical post of five points stands at x = POST_X_M, that far beside the path: the controller is given
    its points (nearest first, each moving at −v_target in T) and the passing clearance is scored against the same
    flight without the post (flown first). `trace`, a list, receives (t, p_W) per control tick. `speed_mps`
    replaces the path's cruise speed."""
    from nova.config import NovaConfig
    from nova.control import ControlInput, NmpcController
    from nova.rotations import rotation_matrix
    from nova.sim.config import InnerLoopConfig, PlantConfig
    from nova.sim.vehicle import flight_vehicle

    if path not in PATHS:
        raise ValueError(f"unknown path {path!r}; expected one of {sorted(PATHS)}")
    if controller not in ("nmpc", "pd"):
        raise ValueError(f"unknown controller {controller!r}; expected 'nmpc' or 'pd'")
    if not duration_s > settle_s >= 0:
        raise ValueError(f"need duration_s > settle_s ≥ 0, got {duration_s} and {settle_s}")
    if post_offset_m is not None and path != "line":
        raise ValueError(f"a post stands beside the line path only, not {path!r}")
    if speed_mps is not None and not 0 < speed_mps <= 40:
        raise ValueError(f"speed_mps must be in (0, 40], got {speed_mps}")
    plant_cfg = PlantConfig.profile(plant) if isinstance(plant, str) else plant
    if not isinstance(plant_cfg, PlantConfig):
        raise TypeError(f"plant must be a PlantConfig or a profile name, got {type(plant).__name__}")
    config = NovaConfig() if config is None else config
    post_W = None if post_offset_m is None else np.array([[POST_X_M, float(post_offset_m), z] for z in POST_Z_M])
    post = {"clear": math.inf, "swerve": 0.0, "react": None, "h_min": math.inf}
    reference: list = []
    if post_W is not None:
        fly(path, controller, config, plant_cfg, duration_s, settle_s, seed, d_safe_m, trace=reference,
            speed_mps=speed_mps)
    rc = config.control.reference
    d_safe = rc.d_safe_m if d_safe_m is None else float(d_safe_m)
    target = PATHS[path]() if speed_mps is None else PATHS[path](speed_mps=float(speed_mps))
    veh = config.control.vehicle
    p0_T, _, _ = target(0.0)
    p_start = p0_T + np.array([-d_safe, 0.0, rc.vertical_offset_m])
    rng = np.random.default_rng(seed)
    vehicle, inner = flight_vehicle(veh, plant_cfg, InnerLoopConfig(), p_start, 0.0, rng, ground_z=0.0)
    vehicle.hover()
    if controller == "nmpc":
        nmpc = NmpcController(config, d_safe_m=d_safe)
    else:
        pd = PdController(veh.mass_kg, veh.thrust_max_N, d_safe, rc.vertical_offset_m,
                          tilt_max_deg=min(config.control.nmpc.tilt_max_deg, 60.0))
    n_sub = int(round(PLANT_HZ / RATE_HZ))
    dt = 1.0 / PLANT_HZ
    n_ticks = int(round(duration_s * RATE_HZ))
    g = np.array([0.0, 0.0, -9.81])
    err_d: List[float] = []
    err_h: List[float] = []
    d_min, tilt_max, saturated, t_lost, why, climb, climb_max = math.inf, 0.0, 0, None, None, 0.0, 0.0
    ticks = 0
    for k in range(n_ticks):
        ticks += 1
        t = k / RATE_HZ
        st = vehicle.state
        p_tgt, v_tgt, a_tgt = target(t)
        p_T, v_T = st.p_W - p_tgt, st.v_W - v_tgt
        R = rotation_matrix(st.q_WB)
        tilt = math.degrees(math.acos(max(-1.0, min(1.0, R[2, 2]))))
        tilt_max = max(tilt_max, tilt)
        d_min = min(d_min, float(np.linalg.norm(p_T)))
        if tilt > 90.0 or st.on_ground:
            t_lost, why = t, "tilt" if tilt > 90.0 else "ground"
            break
        if trace is not None:
            trace.append((t, np.array(st.p_W, dtype=float)))
        if post_W is not None:
            post["clear"] = min(post["clear"], math.hypot(st.p_W[0] - POST_X_M, st.p_W[1] - post_offset_m))
            dev = abs(float(st.p_W[1]) - float(reference[k][1][1])) if k < len(reference) else 0.0
            post["swerve"] = max(post["swerve"], dev)
            if post["react"] is None and dev > 0.5 and st.p_W[0] < POST_X_M:
                post["react"] = POST_X_M - float(st.p_W[0])
            if t >= settle_s:
                post["h_min"] = min(post["h_min"], float(st.p_W[2]))
        if t >= settle_s:
            err_d.append(math.hypot(p_T[0], p_T[1]) - d_safe)
            err_h.append(p_T[2] - rc.vertical_offset_m - climb)
        if controller == "nmpc":
            f_B = R.T @ (st.a_W - g)
            obstacles = {}
            if post_W is not None:
                pts = post_W - p_tgt
                pts = pts[np.argsort(np.linalg.norm(pts - p_T, axis=1))]
                obstacles = {"obstacles_T": pts, "obstacle_velocities_T": np.tile(-v_tgt, (len(pts), 1))}
            out = nmpc.command(ControlInput(t=t, p_T=p_T, v_T=v_T, q_TB=np.asarray(st.q_WB), w_B=st.w_B,
                                            f_B_imu=f_B, t_last_update=t, ground_z_T=-TARGET_Z_M, v_W=st.v_W,
                                            **obstacles))
            thrust, rates = out.thrust_N, out.body_rates
            climb = nmpc.extra_height_m
            climb_max = max(climb_max, climb)
        else:
            thrust, rates = pd.command(p_T, v_T, np.asarray(st.q_WB), a_tgt)
        saturated += thrust >= 0.999 * veh.thrust_max_N
        vehicle.advance(n_sub, dt, inner, thrust, rates)

    def rms(xs: Sequence[float]) -> float:
        return float(math.sqrt(np.mean(np.square(xs)))) if len(xs) else math.nan

    return TrackResult(path=path, controller=controller, rms_distance_error_m=rms(err_d),
                       rms_height_error_m=rms(err_h), climb_max_m=climb_max, distance_min_m=d_min, tilt_max_deg=tilt_max,
                       lost=t_lost is not None, t_lost_s=t_lost, lost_reason=why,
                       thrust_saturated_fraction=saturated / max(ticks, 1),
                       **({} if post_W is None else {"post_clearance_m": post["clear"], "post_swerve_m": post["swerve"],
                                                     "post_reaction_m": post["react"], "height_min_m": post["h_min"]}))


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--paths", default=",".join(PATHS), help=f"comma-separated, of {', '.join(PATHS)}")
    parser.add_argument("--controllers", default="pd,nmpc", help="comma-separated: pd, nmpc")
    parser.add_argument("--plant", default="quadx-1kg", help="the plant profile (nova.sim.config.PlantConfig)")
    parser.add_argument("--thrust-scale", type=float, default=None,
                        help="the plant's true thrust over its airframe's (0.77: the model 30 %% over)")
    parser.add_argument("--rate-scale", type=float, default=None,
                        help="the plant's rate-loop time constant ×this (0.25–4; 1 = 50 ms before the motors)")
    parser.add_argument("--drag-scale", type=float, default=None,
                        help="the plant's rotor drag ×this (0–5; the model keeps control.vehicle.rotor_drag)")
    parser.add_argument("--speed", type=float, default=None, help="the paths' cruise speed (m/s) instead of theirs")
    parser.add_argument("--post", type=float, default=None, metavar="OFFSET_M",
                        help=f"a post of {len(POST_Z_M)} points this far beside the line path at x = {POST_X_M:g} m "
                             "(line only): the passing clearance of the CBF")
    parser.add_argument("--vehicle", default=None,
                        help="the controller's vehicle model (a profile name); default: the plant's airframe")
    parser.add_argument("--duration", type=float, default=30.0, help="seconds per flight")
    parser.add_argument("--settle", type=float, default=5.0, help="scores start after this many seconds")
    parser.add_argument("--seed", type=int, default=0, help="wind gusts")
    parser.add_argument("--config", default=None, help="a NOVA configuration file")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="a configuration value, e.g. control.rate_command_lead_s=0.2 (repeatable)")


def run(args: argparse.Namespace) -> int:
    from nova.config import load_config, parse_overrides
    from nova.sim.config import PlantConfig

    paths = [p for p in args.paths.split(",") if p]
    controllers = [c for c in args.controllers.split(",") if c]
    bad = [p for p in paths if p not in PATHS] + [c for c in controllers if c not in ("pd", "nmpc")]
    if bad:
        print(f"nova bench track: unknown path or controller {bad}; paths {list(PATHS)}, controllers pd, nmpc",
              file=sys.stderr)
        return 2
    try:
        plant = PlantConfig.profile(args.plant)
        changes = {k: v for k, v in (("thrust_scale", args.thrust_scale),
                                      ("rate_time_constant_scale", args.rate_scale)) if v is not None}
        if args.drag_scale is not None:
            if not (math.isfinite(args.drag_scale) and 0.0 <= args.drag_scale <= 5.0):
                raise ValueError(f"--drag-scale must be in [0, 5], got {args.drag_scale}")
            changes["rotor_drag"] = [args.drag_scale * d for d in plant.rotor_drag]
        plant = PlantConfig(**{**plant.model_dump(), **changes})
        config = load_config(args.config)
        vehicle = args.vehicle if args.vehicle is not None else (plant.vehicle or config.control.vehicle)
        config = config.updated(parse_overrides(args.overrides, {"control": {"vehicle": _vehicle_value(vehicle)}}))
    except (ValueError, TypeError) as e:
        print(f"nova bench track: {' '.join(str(e).split())}", file=sys.stderr)
        return 2
    if args.post is not None and paths != ["line"]:
        print("nova bench track: --post needs --paths line", file=sys.stderr)
        return 2
    try:
        results = [fly(p, c, config, plant, args.duration, args.settle, args.seed, post_offset_m=args.post,
                       speed_mps=args.speed) for p in paths for c in controllers]
    except ValueError as e:
        print(f"nova bench track: {e}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps({"plant": args.plant, "thrust_scale": plant.thrust_scale, "rotor_drag": list(plant.rotor_drag),
                          "model_rotor_drag": list(config.control.vehicle.rotor_drag),
                          "rate_time_constant_scale": plant.rate_time_constant_scale, "results": [asdict(r) for r in results]}, indent=1))
        return 0
    print(f"plant {args.plant}, thrust ×{plant.thrust_scale:g}, rate loop ×{plant.rate_time_constant_scale:g}, "
          f"drag {list(plant.rotor_drag)} (model {list(config.control.vehicle.rotor_drag)}); RMS after {args.settle:g} s of {args.duration:g} s")
    print("| path | controller | RMS d − d_safe (m) | RMS height (m) | climb max (m) | d min (m) | tilt max (°) "
          "| saturated | lost |")
    print("|---|---|---:|---:|---:|---:|---:|---:|---|")
    if args.post is not None:
        print(f"post {args.post:g} m beside the path, CBF radius {config.control.nmpc.cbf_radius_m:g} m, "
              f"λ {config.control.nmpc.cbf_lambda:g} 1/s, {config.control.nmpc.cbf_form}:")
        for r in results:
            react = "never" if r.post_reaction_m is None else f"{r.post_reaction_m:.1f} m before"
            print(f"  {r.controller}: clearance {r.post_clearance_m:.2f} m, swerve {r.post_swerve_m:.2f} m, left the "
                  f"path {react}, height min {r.height_min_m:.2f} m")
    for r in results:
        lost = f"{r.lost_reason} at {r.t_lost_s:.1f} s" if r.lost else "no"
        print(f"| {r.path} | {r.controller} | {r.rms_distance_error_m:.3f} | {r.rms_height_error_m:.3f} | "
              f"{r.climb_max_m:.2f} | {r.distance_min_m:.2f} | {r.tilt_max_deg:.1f} | {100 * r.thrust_saturated_fraction:.0f} % | {lost} |")
    return 0


def _vehicle_value(vehicle):
    """A vehicle for a configuration change: its profile name, or its values."""
    return vehicle if isinstance(vehicle, str) else vehicle.model_dump()
