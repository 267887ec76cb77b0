"""The simulated vehicle: the NMPC's 13-state quadrotor model plus what a real airframe adds, and a PX4-like
body-rate + collective-thrust inner loop that turns the NMPC's command into motor commands.

Model (seed, "Planning and Control"), W = world ENU, B = body FLU, quaternions [w, x, y, z]:

    ṗ = v,   v̇ = (q ⊙ τ)/m + g,   q̇ = ½ q ⊗ (0, ω),   ω̇ = J⁻¹(μ − ω × Jω),   τ = (0, 0, k_τ Σ uᵢ²),

μ from the X-layout mixer (:func:`mixer_matrix`). The plant adds a first-order motor lag, linear rotor drag against
the air velocity (mean wind + Ornstein-Uhlenbeck gusts), a mass error (the true mass is 5 % above the nominal one
the NMPC uses) and flat-ground contact; it may also be another airframe than the NMPC's model, with a thrust
scale and a slower or faster rate loop (:class:`nova.sim.config.PlantConfig`, :func:`flight_vehicle`). It is
integrated at the plant rate (1 kHz) with semi-implicit Euler and the exact quaternion exponential;
:func:`model_derivative` is the model alone, for cross-checks with the NMPC.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional, Sequence, Tuple

import numpy as np

from nova.config.control import VehicleConfig
from nova.rotations import quat_mul, rotation_matrix, yaw as yaw_of
from nova.sim.config import InnerLoopConfig, PlantConfig

GRAVITY_MPS2 = 9.81

__all__ = [
    "GRAVITY_MPS2",
    "InnerLoop",
    "Plant",
    "PlantState",
    "flight_vehicle",
    "mixer_matrix",
    "model_derivative",
]


def mixer_matrix(vehicle: VehicleConfig) -> np.ndarray:
    """A (4×4) with [T, μx, μy, μz] = A · [u₀², u₁², u₂², u₃²] (N, N·m); the NMPC's layout
    (cpp/include/nova/control/quadrotor.hpp).

    X layout, motors at (±l/√2, ±l/√2): 0 front-right (+x, −y), 1 rear-left (−x, +y), 2 front-left (+x, +y),
    3 rear-right (−x, −y); yaw drag torque k_μ uᵢ² with sign −1 for motors 0, 1 and +1 for motors 2, 3.
    """
    a = vehicle.arm_length_m * math.sqrt(0.5) * vehicle.k_tau
    km = vehicle.k_mu
    return np.array(
        [
            [vehicle.k_tau] * 4,
            [-a, a, a, -a],  # roll:  y_i · f_i
            [-a, a, -a, a],  # pitch: −x_i · f_i
            [-km, -km, km, km],
        ]
    )


def model_derivative(x: np.ndarray, u: np.ndarray, vehicle: VehicleConfig = VehicleConfig()) -> np.ndarray:
    """ẋ of the NMPC's 13-state model x = (p, v, q, ω) for motor commands u (4,). No lag, drag, wind or error."""
    x = np.asarray(x, dtype=float)
    u = np.asarray(u, dtype=float)
    if x.shape != (13,) or u.shape != (4,):
        raise ValueError(f"x must have shape (13,) and u (4,), got {x.shape} and {u.shape}")
    q = x[6:10]
    w = x[10:13]
    J = np.asarray(vehicle.inertia)
    wrench = mixer_matrix(vehicle) @ (u * u)
    R = rotation_matrix(q)
    dv = R @ np.array([0.0, 0.0, wrench[0]]) / vehicle.mass_kg + np.array([0.0, 0.0, -GRAVITY_MPS2])
    dq = 0.5 * quat_mul(q, (0.0, w[0], w[1], w[2]))
    dw = (wrench[1:] - np.cross(w, J * w)) / J
    return np.concatenate([x[3:6], dv, dq, dw])


@dataclass
class PlantState:
    """True state of the simulated vehicle in W (p_W, v_W, q_WB, ω_B) plus the motors' actual commands u (4,)."""

    p_W: np.ndarray
    v_W: np.ndarray
    q_WB: np.ndarray
    w_B: np.ndarray
    u: np.ndarray
    a_W: np.ndarray  # last linear acceleration (m/s²), for the IMU and the effort metric
    on_ground: bool


def flight_vehicle(model: VehicleConfig, plant: PlantConfig, inner_loop: InnerLoopConfig, p_W: Sequence[float],
                   yaw: float, rng: np.random.Generator,
                   ground_z: Optional[float] = None) -> Tuple["Plant", "InnerLoop"]:
    """The plant and its flight controller for a controller whose vehicle model is `model`: the airframe is
    ``plant.vehicle`` (None: `model`), its rate loop knows that airframe and runs ``plant.rate_time_constant_scale``
    times slower, and takes the thrust command in the model's newtons (:class:`InnerLoop`)."""
    airframe = model if plant.vehicle is None else plant.vehicle
    return (Plant(airframe, plant, p_W, yaw, rng, ground_z),
            InnerLoop(airframe, inner_loop, model=model, time_constant_scale=plant.rate_time_constant_scale))


class Plant:
    """The vehicle plant. Call :meth:`step` at the plant rate with the motor commands from :class:`InnerLoop`.

    `vehicle` is the true airframe; its motors give ``plant.thrust_scale`` times its k_τ u² (and k_μ u²)."""

    def __init__(
        self,
        vehicle: VehicleConfig,
        plant: PlantConfig,
        p_W: Sequence[float],
        yaw: float,
        rng: np.random.Generator,
        ground_z: Optional[float] = None,
    ) -> None:
        self.vehicle = vehicle
        self.cfg = plant
        self.mass_kg = vehicle.mass_kg * (1.0 + plant.mass_error)
        self._J = tuple(float(j) for j in vehicle.inertia)
        self._A = mixer_matrix(vehicle) * plant.thrust_scale
        self._A_rows = tuple(tuple(float(c) for c in row) for row in self._A)
        self.motor_scales = (1.0, 1.0, 1.0, 1.0)
        self._drag = tuple(float(d) for d in plant.rotor_drag)
        self._rng = rng
        self._gust = [0.0, 0.0, 0.0]
        self._noise = np.zeros((0, 3))
        self._noise_i = 0
        p = [float(c) for c in p_W]
        self.ground_z = p[2] if ground_z is None else float(ground_z)
        self._p = p
        self._v = [0.0, 0.0, 0.0]
        self._q = (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))
        self._w = [0.0, 0.0, 0.0]
        u_idle = vehicle.u_min
        self._u = [u_idle] * 4
        self._a = [0.0, 0.0, 0.0]
        self._on_ground = p[2] <= self.ground_z + 1e-9
        self.native = True  # advance() in C++; False: the Python step() below (the reference)
        self._kernel = None

    @property
    def state(self) -> PlantState:
        return PlantState(
            p_W=np.array(self._p), v_W=np.array(self._v), q_WB=np.array(self._q), w_B=np.array(self._w),
            u=np.array(self._u), a_W=np.array(self._a), on_ground=self._on_ground,
        )

    @property
    def wind_W(self) -> np.ndarray:
        m = self.cfg.wind_mean_mps
        return np.array([m[0] + self._gust[0], m[1] + self._gust[1], m[2] + self._gust[2]])

    def _next_noise(self) -> Tuple[float, float, float]:
        if self._noise_i >= len(self._noise):
            self._noise = self._rng.standard_normal((1024, 3))
            self._noise_i = 0
        n = self._noise[self._noise_i]
        self._noise_i += 1
        return float(n[0]), float(n[1]), float(n[2])

    def step(self, dt: float, u_cmd: Sequence[float]) -> None:
        """Advance by dt (s) with motor commands u_cmd (4,), each within [u_min, u_max]."""
        cfg = self.cfg
        # Motors: exact first-order lag for a command held over dt.
        k = 1.0 if cfg.motor_tau_s <= 0 else 1.0 - math.exp(-dt / cfg.motor_tau_s)
        u = self._u
        for i in range(4):
            u[i] += (float(u_cmd[i]) - u[i]) * k
        s = [ui * ui for ui in u]
        A = self._A_rows
        thrust = A[0][0] * s[0] + A[0][1] * s[1] + A[0][2] * s[2] + A[0][3] * s[3]
        mx = A[1][0] * s[0] + A[1][1] * s[1] + A[1][2] * s[2] + A[1][3] * s[3]
        my = A[2][0] * s[0] + A[2][1] * s[1] + A[2][2] * s[2] + A[2][3] * s[3]
        mz = A[3][0] * s[0] + A[3][1] * s[1] + A[3][2] * s[2] + A[3][3] * s[3]
        # Gusts: Ornstein-Uhlenbeck per axis.
        if cfg.gust_std_mps > 0:
            phi = math.exp(-dt / cfg.gust_tau_s)
            sig = cfg.gust_std_mps * math.sqrt(1.0 - phi * phi)
            n = self._next_noise()
            g = self._gust
            for i in range(3):
                g[i] = g[i] * phi + sig * n[i]
        wind = self.wind_W
        R = rotation_matrix(self._q).ravel().tolist()  # row-major
        v = self._v
        rel = (v[0] - wind[0], v[1] - wind[1], v[2] - wind[2])
        # Rotor drag in B: a_B = −D · (Rᵀ v_rel).
        dB = (
            -self._drag[0] * (R[0] * rel[0] + R[3] * rel[1] + R[6] * rel[2]),
            -self._drag[1] * (R[1] * rel[0] + R[4] * rel[1] + R[7] * rel[2]),
            -self._drag[2] * (R[2] * rel[0] + R[5] * rel[1] + R[8] * rel[2]),
        )
        fz = thrust / self.mass_kg
        ax = R[2] * fz + R[0] * dB[0] + R[1] * dB[1] + R[2] * dB[2]
        ay = R[5] * fz + R[3] * dB[0] + R[4] * dB[1] + R[5] * dB[2]
        az = R[8] * fz + R[6] * dB[0] + R[7] * dB[1] + R[8] * dB[2] - GRAVITY_MPS2
        w = self._w
        Jx, Jy, Jz = self._J
        dwx = (mx - (w[1] * Jz * w[2] - w[2] * Jy * w[1])) / Jx
        dwy = (my - (w[2] * Jx * w[0] - w[0] * Jz * w[2])) / Jy
        dwz = (mz - (w[0] * Jy * w[1] - w[1] * Jx * w[0])) / Jz

        p = self._p
        if self._on_ground and az <= 0.0:
            # Resting level on the landing gear: the contact force and torque cancel everything.
            self._a = [0.0, 0.0, 0.0]
            self._v = [0.0, 0.0, 0.0]
            self._w = [0.0, 0.0, 0.0]
            self._level()
            return
        self._on_ground = False
        self._a = [ax, ay, az]
        v[0] += ax * dt
        v[1] += ay * dt
        v[2] += az * dt
        p[0] += v[0] * dt
        p[1] += v[1] * dt
        p[2] += v[2] * dt
        w[0] += dwx * dt
        w[1] += dwy * dt
        w[2] += dwz * dt
        n = math.sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2])
        if n > 1e-12:
            half = 0.5 * n * dt
            sh = math.sin(half) / n
            q = quat_mul(self._q, (math.cos(half), w[0] * sh, w[1] * sh, w[2] * sh)).tolist()
            qn = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
            self._q = (q[0] / qn, q[1] / qn, q[2] / qn, q[3] / qn)
        if p[2] < self.ground_z:
            # Touch-down: stop on the ground (a landing, not a crash; obstacles are checked by the runner).
            p[2] = self.ground_z
            self._v = [0.0, 0.0, 0.0]
            self._w = [0.0, 0.0, 0.0]
            self._level()
            self._on_ground = True

    def _noise_rows(self, n: int) -> np.ndarray:
        """The next n gust-noise rows (n, 3), drawn in the same 1024-row blocks as :meth:`_next_noise`."""
        have = len(self._noise) - self._noise_i
        if have >= n:
            rows = self._noise[self._noise_i:self._noise_i + n]
            self._noise_i += n
            return rows
        parts = [self._noise[self._noise_i:]]
        need = n - have
        while need > 0:
            self._noise = self._rng.standard_normal((1024, 3))
            take = min(need, len(self._noise))
            parts.append(self._noise[:take])
            self._noise_i = take
            need -= take
        return np.concatenate(parts)

    def set_motor_scales(self, scales: Sequence[float]) -> None:
        """Each motor's thrust and drag torque × its scale (over ``thrust_scale``) from the next step on, e.g. one
        motor degraded to 0.8 mid-flight; the flight controller is not told (its rate integrators take up the
        torque the weak motor leaves). Motors in :func:`mixer_matrix`'s order."""
        if isinstance(scales, (str, bytes)) or not hasattr(scales, "__len__") or len(scales) != 4:
            raise ValueError(f"motor scales must be 4 numbers (mixer order), got {scales!r}")
        vals = tuple(float(c) for c in scales)
        if not all(math.isfinite(c) and 0.0 <= c <= 2.0 for c in vals):
            raise ValueError(f"each motor scale must be finite and in [0, 2], got {vals}")
        self.motor_scales = vals
        self._A = mixer_matrix(self.vehicle) * self.cfg.thrust_scale * np.asarray(vals)[None, :]
        self._A_rows = tuple(tuple(float(c) for c in row) for row in self._A)
        self._kernel = None  # the native kernel holds the mixer: rebuilt on the next advance

    def _kernel_for(self, inner: "InnerLoop"):
        """The native plant + rate loop for this plant and `inner` (None: use the Python reference)."""
        if not self.native:
            return None
        if self._kernel is not None and self._kernel[0] is inner:
            return self._kernel[1]
        if tuple(float(j) for j in inner.vehicle.inertia) != self._J:
            return None  # the kernel shares one inertia between the plant and the rate loop
        try:
            from nova._core import sim as _native
        except ImportError:  # pragma: no cover - the pure-Python fallback
            return None
        cfg, ic, veh = self.cfg, inner.cfg, inner.vehicle
        kernel = _native.VehicleKernel(
            mass_kg=self.mass_kg, inertia=list(self._J), mixer=np.asarray(self._A_rows),
            mixer_inverse=np.asarray(inner._Ainv_rows), rotor_drag=list(self._drag),
            wind_mean=[float(c) for c in cfg.wind_mean_mps], motor_tau_s=cfg.motor_tau_s, gust_std=cfg.gust_std_mps,
            gust_tau_s=cfg.gust_tau_s, ground_z=self.ground_z, u_min=veh.u_min, u_max=veh.u_max,
            rate_kp=list(inner._kp), rate_ki=list(inner._ki), rate_max=list(inner._rmax),
            integrator_limit=ic.integrator_limit)
        self._kernel = (inner, kernel)
        return kernel

    def advance(self, n: int, dt: float, inner: "InnerLoop", thrust_N: float, body_rates: Sequence[float],
                armed: bool = True) -> None:
        """n plant ticks of dt (s) with the command (thrust N, body rates rad/s) held: per tick
        ``step(dt, inner.motor_commands(thrust_N, body_rates, ω_B, dt, armed))``. Runs in C++
        (:class:`nova._core.sim.VehicleKernel`, bit-identical) unless ``native`` is False."""
        if n <= 0:
            return
        kernel = self._kernel_for(inner)
        if kernel is None:
            for _ in range(n):
                self.step(dt, inner.motor_commands(thrust_N, body_rates, self._w, dt, armed=armed))
            return
        noise = self._noise_rows(n) if self.cfg.gust_std_mps > 0 else None
        x = np.array(self._p + self._v + list(self._q) + self._w + self._u + self._a + self._gust + inner._integral
                     + [1.0 if self._on_ground else 0.0])
        kernel.advance(x, n, dt, inner.airframe_thrust_N(thrust_N), np.asarray(body_rates, dtype=float), bool(armed),
                       noise)
        xl = x.tolist()
        self._p, self._v, self._q, self._w = xl[0:3], xl[3:6], tuple(xl[6:10]), xl[10:13]
        self._u, self._a, self._gust = xl[13:17], xl[17:20], xl[20:23]
        inner._integral = xl[23:26]
        self._on_ground = xl[26] != 0.0

    def hover(self) -> None:
        """Start in hover, airborne: the motors at the command that holds the true mass against gravity (the true
        airframe and thrust scale), at rest."""
        per_motor = self.mass_kg * GRAVITY_MPS2 / (4.0 * self.vehicle.k_tau * self.cfg.thrust_scale)
        u = min(max(math.sqrt(per_motor), self.vehicle.u_min), self.vehicle.u_max)
        self._u = [u] * 4
        self._v = [0.0, 0.0, 0.0]
        self._w = [0.0, 0.0, 0.0]
        self._a = [0.0, 0.0, 0.0]
        self._on_ground = self._p[2] <= self.ground_z + 1e-9

    def _level(self) -> None:
        psi = yaw_of(self._q)
        self._q = (math.cos(psi / 2), 0.0, 0.0, math.sin(psi / 2))


class InnerLoop:
    """PX4-like rate controller + mixer inverse: (collective thrust N, body rates rad/s) → motor commands u (4,).

    The rate setpoint is clamped to PX4's default limits (220/220/200 °/s), then
    torque μ = J·(K_p e + K_i ∫e) + ω × Jω with e = ω_cmd − ω and the airframe's J; then [u²] = A⁻¹ [T, μ] with
    its mixer (not knowing the plant's thrust_scale), desaturated by scaling down the yaw torque first, then clipping to [u_min², u_max²].

    `vehicle` is the airframe the loop flies (its mixer and J). `model` is the controller's vehicle model, whose
    newtons the thrust command is in (None: `vehicle`): the command is passed on as the fraction of the model's full
    thrust, as PX4 takes a normalised thrust, T_airframe = T · thrust_max(vehicle) / thrust_max(model).
    `time_constant_scale` s makes the loop s times slower: gains K_p/s and K_i/s² (one time constant 1/K_p without
    the motor lag, 50 ms in roll and pitch by default).
    """

    def __init__(self, vehicle: VehicleConfig, cfg: InnerLoopConfig, model: Optional[VehicleConfig] = None,
                 time_constant_scale: float = 1.0) -> None:
        if isinstance(time_constant_scale, bool) or not isinstance(time_constant_scale, (int, float)):
            raise TypeError(f"time_constant_scale must be a number, got {type(time_constant_scale).__name__}")
        if not (math.isfinite(time_constant_scale) and time_constant_scale > 0):
            raise ValueError(f"time_constant_scale must be a finite number > 0, got {time_constant_scale}")
        self.vehicle = vehicle
        self.cfg = cfg
        self._thrust_gain = vehicle.thrust_max_N / (vehicle if model is None else model).thrust_max_N
        s = float(time_constant_scale)
        self._A_inv = np.linalg.inv(mixer_matrix(vehicle))
        self._Ainv_rows = tuple(tuple(float(c) for c in row) for row in self._A_inv)
        self._J = tuple(float(j) for j in vehicle.inertia)
        self._kp = tuple(k / s for k in cfg.rate_kp)
        self._ki = tuple(k / (s * s) for k in cfg.rate_ki)
        self._rmax = tuple(cfg.rate_max)
        self._integral = [0.0, 0.0, 0.0]
        self._s_min = vehicle.u_min ** 2
        self._s_max = vehicle.u_max ** 2

    def reset(self) -> None:
        self._integral = [0.0, 0.0, 0.0]

    def airframe_thrust_N(self, thrust_N: float) -> float:
        """The collective thrust (N) the airframe's mixer is asked for, for a command in the model's newtons."""
        return float(thrust_N) * self._thrust_gain

    def motor_commands(self, thrust_N: float, rates_cmd: Sequence[float], w_B: Sequence[float], dt: float,
                       armed: bool = True) -> list:
        """Motor commands (4,) within [u_min, u_max] for the commanded collective thrust and body rates."""
        if not armed:
            self.reset()
            return [self.vehicle.u_min] * 4
        Jx, Jy, Jz = self._J
        w = w_B
        lim = self.cfg.integrator_limit
        tau = []
        rmax = self._rmax
        for i in range(3):
            r = min(rmax[i], max(-rmax[i], float(rates_cmd[i])))
            e = r - float(w[i])
            self._integral[i] = min(lim, max(-lim, self._integral[i] + e * dt))
            tau.append(self._kp[i] * e + self._ki[i] * self._integral[i])
        mx = Jx * tau[0] + (w[1] * Jz * w[2] - w[2] * Jy * w[1])
        my = Jy * tau[1] + (w[2] * Jx * w[0] - w[0] * Jz * w[2])
        mz = Jz * tau[2] + (w[0] * Jy * w[1] - w[1] * Jx * w[0])
        B = self._Ainv_rows
        thrust_N = self.airframe_thrust_N(thrust_N)
        base = [B[i][0] * thrust_N + B[i][1] * mx + B[i][2] * my for i in range(4)]
        yaw = [B[i][3] * mz for i in range(4)]
        scale = 1.0
        for b, y in zip(base, yaw):
            if y > 0 and b + y > self._s_max:
                scale = min(scale, max(0.0, (self._s_max - b) / y))
            elif y < 0 and b + y < self._s_min:
                scale = min(scale, max(0.0, (self._s_min - b) / y))
        out = []
        for b, y in zip(base, yaw):
            s = min(self._s_max, max(self._s_min, b + scale * y))
            out.append(math.sqrt(s))
        return out
