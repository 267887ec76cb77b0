"""Synthetic chase scenario for the target-centric UKF (numpy only).

A ground target drives at up to 15 m/s with turns; a quadrotor follows about 8 m behind and 3 m above it with its
own weaving motion. Everything is expressed in the target frame T (origin at the target, axes fixed, z up), so the
truth is the robot's relative position ``p_T``, velocity ``v_T``, attitude ``q_TB`` ([w, x, y, z]) and body rate.
The IMU is synthesised from the robot's absolute motion (target acceleration + relative acceleration) with white
noise and slowly drifting biases; vision measures ``p_T`` at 30–60 Hz with range-dependent stereo noise, 40 ms late,
10 % of frames dropped; the flight controller reports the attitude at 50 Hz. See docs/estimation.md.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Dict, List, Optional, Tuple

import numpy as np

from nova.rotations import quat_conj, quat_mul, rotation_matrix

GRAVITY = 9.81


# ---- vectorised quaternion helpers, [w, x, y, z], Hamilton (products and matrices: nova.rotations) -----------


def quat_exp(r: np.ndarray) -> np.ndarray:
    r = np.asarray(r, float)
    th = np.linalg.norm(r, axis=-1, keepdims=True)
    small = th < 1e-8
    k = np.where(small, 0.5 - th**2 / 48.0, np.sin(0.5 * th) / np.where(small, 1.0, th))
    return np.concatenate([np.cos(0.5 * th), k * r], axis=-1)


def quat_log(q: np.ndarray) -> np.ndarray:
    q = np.asarray(q, float)
    q = np.where(q[..., :1] < 0, -q, q)
    v = q[..., 1:]
    s = np.linalg.norm(v, axis=-1, keepdims=True)
    th = 2.0 * np.arctan2(s, q[..., :1])
    small = s < 1e-12
    return np.where(small, 2.0 * v / q[..., :1], th / np.where(small, 1.0, s) * v)


def matrix_to_quat(R: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) → unit quaternions [w, x, y, z] with w >= 0 (Shepperd's method)."""
    R = np.asarray(R, float)
    tr = np.trace(R, axis1=-2, axis2=-1)
    cand = np.stack(
        [
            np.stack([1 + tr, R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]], -1),
            np.stack([R[..., 2, 1] - R[..., 1, 2], 1 + 2 * R[..., 0, 0] - tr, R[..., 0, 1] + R[..., 1, 0],
                      R[..., 0, 2] + R[..., 2, 0]], -1),
            np.stack([R[..., 0, 2] - R[..., 2, 0], R[..., 0, 1] + R[..., 1, 0], 1 + 2 * R[..., 1, 1] - tr,
                      R[..., 1, 2] + R[..., 2, 1]], -1),
            np.stack([R[..., 1, 0] - R[..., 0, 1], R[..., 0, 2] + R[..., 2, 0], R[..., 1, 2] + R[..., 2, 1],
                      1 + 2 * R[..., 2, 2] - tr], -1),
        ],
        -2,
    )  # row i is 4 q_i q (unnormalised): pick the best-conditioned row
    diag = np.stack([1 + tr, 1 + 2 * R[..., 0, 0] - tr, 1 + 2 * R[..., 1, 1] - tr, 1 + 2 * R[..., 2, 2] - tr], -1)
    best = np.argmax(diag, axis=-1)
    q = np.take_along_axis(cand, best[..., None, None], axis=-2)[..., 0, :]
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(q[..., :1] < 0, -q, q)


# ---- scenario --------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ChaseConfig:
    """Parameters of the synthetic chase (defaults: the benchmark's scenario)."""

    duration_s: float = 60.0
    seed: int = 0
    imu_rate_hz: float = 200.0
    # target: speed ramps 0 → 15 m/s, then varies 9–15 m/s; heading rate up to 0.08 rad/s (turns)
    max_speed_mps: float = 15.0
    ramp_s: float = 25.0
    turn_rate_radps: float = 0.08
    turn_period_s: float = 24.0
    # robot relative to target (in the target's heading frame): behind, weaving, above
    follow_distance_m: float = 8.0
    follow_height_m: float = 3.0
    weave_m: Tuple[float, float, float] = (1.0, 1.5, 0.5)
    weave_period_s: Tuple[float, float, float] = (11.0, 7.0, 5.0)
    # IMU (per-sample white noise std, constant biases + random walk per √s)
    accel_noise_std: float = 0.05
    gyro_noise_std: float = 0.005
    accel_bias: Tuple[float, float, float] = (0.08, -0.05, 0.10)
    gyro_bias: Tuple[float, float, float] = (0.010, -0.015, 0.005)
    accel_bias_walk: float = 0.002
    gyro_bias_walk: float = 0.0005
    # vision: stamps every U(1/60, 1/30) s, delivered `delay` later, `drop` of frames lost
    vision_rate_hz: Tuple[float, float] = (30.0, 60.0)
    vision_delay_s: float = 0.040
    vision_drop: float = 0.10
    depth_noise_coeff: float = 0.001  # std along the line of sight = c r² (m)
    bearing_noise_rad: float = 0.002  # std across the line of sight = σ r (m)
    noise_floor_m: float = 0.01  # per-axis floor (m)
    # flight-controller attitude
    attitude_rate_hz: float = 50.0
    attitude_noise: float = 1e-4  # per quaternion component


@dataclass
class ChaseData:
    """One realisation: truth at the IMU times, the sensor streams and the merged arrival-ordered event list."""

    config: ChaseConfig
    t: np.ndarray  # (N,) IMU sample times (s)
    p_T: np.ndarray  # (N, 3) truth at t
    v_T: np.ndarray
    q_TB: np.ndarray  # (N, 4) [w, x, y, z]
    omega_B: np.ndarray  # (N, 3) body rate over the interval ending at t
    accel_bias: np.ndarray  # (N, 3)
    gyro_bias: np.ndarray
    accel_B: np.ndarray  # (N, 3) IMU specific force sample at t
    gyro_B: np.ndarray  # (N, 3)
    target_speed: np.ndarray  # (N,)
    vision_t: np.ndarray  # (M,) stamps of delivered frames
    vision_p_T: np.ndarray  # (M, 3)
    vision_cov: np.ndarray  # (M, 3, 3) the true noise covariance used
    vision_arrival: np.ndarray  # (M,)
    attitude_t: np.ndarray  # (K,)
    attitude_q_TB: np.ndarray  # (K, 4)
    events: List[Tuple[float, int, int]] = field(default_factory=list)  # (arrival, kind 0 imu/1 vision/2 att, index)


def _heading_frame(psi: np.ndarray):
    c, s = np.cos(psi), np.sin(psi)
    z = np.zeros_like(psi)
    return np.stack([c, s, z], -1), np.stack([-s, c, z], -1)


def _target(cfg: ChaseConfig, t: np.ndarray):
    """Speed, heading, heading rate and acceleration (T axes) of the target at times t."""
    T, vmax, w = cfg.ramp_s, cfg.max_speed_mps, 2 * np.pi / cfg.turn_period_s
    ramp = t < T
    speed = np.where(ramp, 0.5 * vmax * (1 - np.cos(np.pi * t / T)), vmax - 3.0 * (1 - np.cos(0.15 * (t - T))))
    dspeed = np.where(ramp, 0.5 * vmax * np.pi / T * np.sin(np.pi * t / T), -0.45 * np.sin(0.15 * (t - T)))
    psi_rate = cfg.turn_rate_radps * np.sin(w * t)
    psi = cfg.turn_rate_radps / w * (1 - np.cos(w * t))
    h, h_perp = _heading_frame(psi)
    accel = dspeed[:, None] * h + (speed * psi_rate)[:, None] * h_perp
    return speed, psi, accel


def _relative(cfg: ChaseConfig, t: np.ndarray) -> np.ndarray:
    """Robot position relative to the target, in T: behind along the heading, weaving, above."""
    _, psi, _ = _target(cfg, t)
    h, h_perp = _heading_frame(psi)
    (a1, a2, a3), (p1, p2, p3) = cfg.weave_m, cfg.weave_period_s
    along = -(cfg.follow_distance_m + a1 * np.sin(2 * np.pi * t / p1))
    side = a2 * np.sin(2 * np.pi * t / p2)
    up = cfg.follow_height_m + a3 * np.sin(2 * np.pi * t / p3)
    return along[:, None] * h + side[:, None] * h_perp + up[:, None] * np.array([0.0, 0.0, 1.0])


def _kinematics(cfg: ChaseConfig, t: np.ndarray, h: float = 1e-3):
    """p_T, v_T, relative and absolute robot acceleration, attitude q_TB at times t (central differences)."""
    pm, p0, pp = _relative(cfg, t - h), _relative(cfg, t), _relative(cfg, t + h)
    v = (pp - pm) / (2 * h)
    a_rel = (pp - 2 * p0 + pm) / (h * h)
    _, _, a_tgt = _target(cfg, t)
    a_robot = a_rel + a_tgt
    # Quadrotor attitude: thrust axis along a − g, yaw facing the target (which lies at −p_T).
    z_b = a_robot + np.array([0.0, 0.0, GRAVITY])
    z_b /= np.linalg.norm(z_b, axis=-1, keepdims=True)
    yaw = np.arctan2(-p0[:, 1], -p0[:, 0])
    x_c = np.stack([np.cos(yaw), np.sin(yaw), np.zeros_like(yaw)], -1)
    y_b = np.cross(z_b, x_c)
    y_b /= np.linalg.norm(y_b, axis=-1, keepdims=True)
    x_b = np.cross(y_b, z_b)
    q = matrix_to_quat(np.stack([x_b, y_b, z_b], -1))
    return p0, v, a_robot, q


def _attitude(cfg: ChaseConfig, t: np.ndarray) -> np.ndarray:
    return _kinematics(cfg, t)[3]


def range_noise_cov(p_T: np.ndarray, c: float, bearing: float, floor: float) -> np.ndarray:
    """(…, 3, 3) stereo noise: std c r² along the line of sight, bearing·r across it, floor on every axis."""
    p_T = np.asarray(p_T, float)
    r = np.linalg.norm(p_T, axis=-1)
    u = p_T / r[..., None]
    uu = u[..., :, None] * u[..., None, :]
    eye = np.eye(3)
    return ((c * r**2) ** 2)[..., None, None] * uu + ((bearing * r) ** 2)[..., None, None] * (eye - uu) + floor**2 * eye


def generate(cfg: Optional[ChaseConfig] = None) -> ChaseData:
    """One seeded realisation of the chase."""
    cfg = cfg or ChaseConfig()
    if not (cfg.duration_s > 0 and cfg.imu_rate_hz > 0):
        raise ValueError(f"duration_s and imu_rate_hz must be > 0, got {cfg.duration_s}, {cfg.imu_rate_hz}")
    rng = np.random.default_rng(cfg.seed)
    dt = 1.0 / cfg.imu_rate_hz
    n = int(round(cfg.duration_s * cfg.imu_rate_hz))
    t = np.arange(n + 1) * dt
    p, v, _, q = _kinematics(cfg, t)
    speed = _target(cfg, t)[0]

    # IMU sample k holds over (t_{k-1}, t_k]: its value is the motion at the interval's midpoint.
    tm = t - 0.5 * dt
    _, _, a_mid, q_mid = _kinematics(cfg, tm)
    hq = 1e-4
    qa, qb = _attitude(cfg, tm - hq), _attitude(cfg, tm + hq)
    omega = quat_log(quat_mul(quat_conj(qa), qb)) / (2 * hq)
    R_mid = rotation_matrix(q_mid)
    f_true = np.einsum("nji,nj->ni", R_mid, a_mid + np.array([0.0, 0.0, GRAVITY]))
    ba = np.asarray(cfg.accel_bias) + np.cumsum(rng.normal(0, cfg.accel_bias_walk * np.sqrt(dt), (n + 1, 3)), 0)
    bg = np.asarray(cfg.gyro_bias) + np.cumsum(rng.normal(0, cfg.gyro_bias_walk * np.sqrt(dt), (n + 1, 3)), 0)
    accel = f_true + ba + rng.normal(0, cfg.accel_noise_std, (n + 1, 3))
    gyro = omega + bg + rng.normal(0, cfg.gyro_noise_std, (n + 1, 3))

    # Vision: stamps at random 30–60 Hz intervals, 10 % dropped, range-dependent noise.
    lo, hi = 1.0 / cfg.vision_rate_hz[1], 1.0 / cfg.vision_rate_hz[0]
    stamps = np.cumsum(rng.uniform(lo, hi, int(cfg.duration_s / lo) + 2))
    stamps = stamps[stamps < cfg.duration_s]
    stamps = stamps[rng.random(stamps.size) >= cfg.vision_drop]
    pv = _relative(cfg, stamps)
    cov = range_noise_cov(pv, cfg.depth_noise_coeff, cfg.bearing_noise_rad, cfg.noise_floor_m)
    noise = np.einsum("nij,nj->ni", np.linalg.cholesky(cov), rng.standard_normal(pv.shape))
    vision_p = pv + noise
    arrived = stamps + cfg.vision_delay_s <= cfg.duration_s  # same frames and noise whatever the delay
    stamps, vision_p, cov = stamps[arrived], vision_p[arrived], cov[arrived]

    # Attitude from the flight controller, on time.
    att_t = np.arange(1, int(cfg.duration_s * cfg.attitude_rate_hz)) / cfg.attitude_rate_hz
    att_q = quat_mul(_attitude(cfg, att_t), quat_exp(rng.normal(0, 2 * cfg.attitude_noise, (att_t.size, 3))))

    events: List[Tuple[float, int, int]] = [(float(t[k]), 0, k) for k in range(1, n + 1)]
    events += [(float(s + cfg.vision_delay_s), 1, i) for i, s in enumerate(stamps)]
    events += [(float(s), 2, i) for i, s in enumerate(att_t)]
    events.sort(key=lambda e: (e[0], e[1]))
    return ChaseData(cfg, t, p, v, q, omega, ba, bg, accel, gyro, speed, stamps, vision_p, cov,
                     stamps + cfg.vision_delay_s, att_t, att_q, events)


def tangent_error(data: ChaseData, k: int, ukf) -> np.ndarray:
    """Truth ⊟ estimate at IMU index k, in the filter's tangent order (18,)."""
    q_err = quat_log(quat_mul(quat_conj(ukf.q_TB), data.q_TB[k]))
    return np.concatenate([data.p_T[k] - ukf.p_T, data.v_T[k] - ukf.v_T, q_err, data.omega_B[k] - ukf.omega_B,
                           data.accel_bias[k] - ukf.accel_bias, data.gyro_bias[k] - ukf.gyro_bias])


def run_filter(data: ChaseData, ukf, warmup_s: float = 5.0, range_hint: bool = False) -> Dict[str, float]:
    """Feed the chase to an (uninitialised) Ukf in arrival order; accuracy after `warmup_s`.

    The filter starts at t = 0 from the first-frame-like guess: p_T with the vision noise, v_T = 0, attitude from
    the flight controller, zero biases. Returns RMSEs, the mean NEES (full 18-D error state and its p/v part) and
    the filter's counters.
    """
    cfg = data.config
    rng = np.random.default_rng(cfg.seed + 1)
    p0 = data.p_T[0] + rng.multivariate_normal(np.zeros(3), range_noise_cov(
        data.p_T[0], cfg.depth_noise_coeff, cfg.bearing_noise_rad, cfg.noise_floor_m))
    ukf.initialize(0.0, p0, [0.0, 0.0, 0.0], data.q_TB[0])
    pos_sq, vel_sq, nees, nees_pv, att_sq = [], [], [], [], []
    statuses: Dict[str, int] = {}
    for arrival, kind, i in data.events:
        if kind == 0:
            ukf.predict(float(data.t[i]), data.accel_B[i], data.gyro_B[i])
            if data.t[i] >= warmup_s:
                e = tangent_error(data, i, ukf)
                P = ukf.covariance
                pos_sq.append(e[:3] @ e[:3])
                vel_sq.append(e[3:6] @ e[3:6])
                att_sq.append(e[6:9] @ e[6:9])
                nees.append(float(e @ np.linalg.solve(P, e)))
                nees_pv.append(float(e[:6] @ np.linalg.solve(P[:6, :6], e[:6])))
        elif kind == 1:
            z = data.vision_p_T[i]
            st = ukf.update_position(float(data.vision_t[i]), z, range=float(np.linalg.norm(z))) if range_hint \
                else ukf.update_position(float(data.vision_t[i]), z)
            statuses[st.name] = statuses.get(st.name, 0) + 1
        else:
            ukf.update_attitude(float(data.attitude_t[i]), data.attitude_q_TB[i])
    return {
        "position_rmse_m": float(np.sqrt(np.mean(pos_sq))),
        "velocity_rmse_mps": float(np.sqrt(np.mean(vel_sq))),
        "attitude_rmse_rad": float(np.sqrt(np.mean(att_sq))),
        "nees_mean": float(np.mean(nees)),
        "nees_pv_mean": float(np.mean(nees_pv)),
        "vision_statuses": statuses,
        "counters": dict(ukf.counters),
        "max_target_speed_mps": float(np.max(data.target_speed)),
        "mean_range_m": float(np.mean(np.linalg.norm(data.p_T, axis=1))),
    }
