"""The drone's velocity relative to the static world, v_W (T axes), from the IMU and depth odometry.

The target-centric UKF estimates p_T, v_T relative to the target; a static obstacle moves in T at
``w = v_T − v_W``, which the UKF cannot observe. This small linear Kalman filter estimates v_W (docs/estimation.md,
"World velocity from depth odometry"):

* state ``x = (v_W, b_a, b_t, b_g)``: the velocity (T axes), the accelerometer bias (body axes; the simulator's IMU has
  biases up to 0.18 m/s², which integrate to metres per second within seconds) and, unless
  ``tilt_bias_std`` is None, the horizontal acceleration bias in T that a roll/pitch error δ of the attitude
  source makes (b_t ≈ g · (δ_y, −δ_x), 0.12 m/s² for 0.7°): the specific force rotated with a tilted attitude
  leaves a part of gravity in the horizontal plane. ``b_a`` cannot hold it, because it turns with the heading;
* **predict** with every IMU sample: ``v ← v + (R_TB (f_B − b_a) + g − E b_t) dt`` (specific force rotated into T
  plus gravity; E = the horizontal axes), ``b_a`` a random walk, ``b_t`` first-order Gauss–Markov
  (``tilt_bias_std``, ``tilt_bias_tau_s``);
* **update** with a depth-odometry displacement Δp over a frame pair [t0, t1] (the pipeline's pairs span 0.7 s):
  the mean velocity Δp / (t1 − t0) is carried to the filter's time with the IMU's own velocity increments
  (``v(t) = Δp/dt + V(t) − mean of V over the pair``, exact for any acceleration the IMU saw), one row per
  eigen-direction of the odometry's 3 × 3 information: only those with at least ``min_direction_information``
  are used (a lone plane or a lone post leaves the others to the IMU), χ²-gated;
* **target on the ground** (optional, weak): ``v_W,z ≈ v_T,z`` with std ``target_vertical_std_mps`` — the
  target-relative vertical velocity of the UKF equals the drone's own when the target does not climb; it keeps
  the vertical bias observable when no horizontal surface is in view;
* **vertical measurements correct only the vertical** (unless ``horizontal_from_vertical``): an odometry direction
  within 45° of the vertical and the pseudo-measurement above get a Schmidt "consider" gain, zero for v_x, v_y, the
  bias's body x and y and the tilt states, with the covariance of that gain (Joseph form). Through the body tilt
  those states are correlated with v_z, and the vertical's unmodelled errors, explained with a body-frame bias,
  drove v_W metres per second off over open ground while its std shrank;
* **the ground's own slope** (``ground_plane_bias_std``): a Gauss–Markov state b_g beside b_t; the ground plane
  measures b_t + b_g, so a slope that persists over many frames is not averaged away as if each frame's error
  were new, and v_W's std grows by what it leaves unknown.

The same class keeps a gyro-integrated attitude history, so the odometry gets the *relative* rotation between the
two frames from the gyro (sub-milliradian over a pair) rather than from two noisy absolute attitudes.
"""

from __future__ import annotations

import math
from collections import deque
from typing import Optional, Tuple

import numpy as np

from nova.config.pipeline import WorldVelocityConfig
from nova.rotations import quat_conj, quat_mul, rotation_matrix

__all__ = ["WorldVelocityFilter", "WorldVelocitySettings"]

GRAVITY_MPS2 = 9.81


WorldVelocitySettings = WorldVelocityConfig
"""The filter's settings: the typed configuration section ``pipeline.world_velocity`` (nova.config.pipeline)."""


class WorldVelocityFilter:
    """v_W (m/s, T axes) of the drone; feed :meth:`predict` with IMU samples, :meth:`update_odometry` with pairs."""

    def __init__(self, settings: WorldVelocitySettings = WorldVelocitySettings()) -> None:
        self.settings = settings
        self._tilt = settings.tilt_bias_std is not None
        n_tilt = 2 if self._tilt else 0
        self._ground = self._tilt and settings.ground_plane and settings.ground_plane_bias_std is not None
        n_ground = 2 if self._ground else 0
        self.x = np.zeros(6 + n_tilt + n_ground)  # (v_W, b_a[, b_t[, b_g]])
        self.P = np.diag([settings.init_velocity_std ** 2] * 3 + [settings.init_bias_std ** 2] * 3
                         + [(settings.tilt_bias_std or 0.0) ** 2] * n_tilt
                         + [(settings.ground_plane_bias_std or 0.0) ** 2] * n_ground)
        self.t: Optional[float] = None
        self._V = np.zeros(3)  # ∫ a_T dt of the IMU alone since start (m/s), for delayed updates
        self._q_g = np.array([1.0, 0.0, 0.0, 0.0])  # gyro-integrated attitude (arbitrary origin)
        # (t_k, V(t_k), a_k, q_g(t_k), ω_k): sample k holds a_k, ω_k over (t_{k−1}, t_k].
        self._hist: deque = deque(maxlen=max(8, int(settings.history_s * 400)))
        self.rejections = 0
        self.counters = {"predictions": 0, "updates": 0, "gated": 0, "skipped": 0}
        self.last_nis = 0.0
        self._horizontal_states = np.array([0, 1, 3, 4] + ([6, 7] if self._tilt else [])
                                           + ([8, 9] if self._ground else []))
        """v_x, v_y, the accelerometer bias's body x and y, the tilt bias (and the ground plane's): what a vertical
        measurement does not correct unless ``horizontal_from_vertical``."""
        self.last_horizontal_information = 0.0
        """The last applied odometry pair's velocity information in the horizontal plane (1/(m/s)², the larger
        eigenvalue of its 2 × 2 horizontal block; 0 for a pair that observed only the vertical, e.g. a ground plane
        seen from above)."""

    # -- IMU -------------------------------------------------------------------------------------------------

    def predict(self, t: float, accel_B: np.ndarray, gyro_B: np.ndarray, q_TB: np.ndarray,
                accel_bias_B: Optional[np.ndarray] = None, gyro_bias_B: Optional[np.ndarray] = None) -> None:
        """One IMU sample at t (s): specific force accel_B (m/s²) and rate gyro_B (rad/s), body FLU; q_TB the
        attitude [w, x, y, z]; optional bias estimates (body). Non-finite samples are ignored."""
        # 200 Hz in Python: the finiteness checks and the quaternion work run on floats; every product that
        # numpy (BLAS) evaluates stays a numpy product, so the results are bit for bit those of the plain
        # numpy formulation (docs/performance.md).
        t = float(t)
        f = np.asarray(accel_B, dtype=float)
        w = np.asarray(gyro_B, dtype=float)
        q = np.asarray(q_TB, dtype=float)
        if not (math.isfinite(t) and _finite(f) and _finite(w) and _finite(q)):
            return
        if accel_bias_B is not None:
            b_a = np.asarray(accel_bias_B, dtype=float)
            if _finite(b_a):
                f = f - b_a
        if gyro_bias_B is not None:
            b_g = np.asarray(gyro_bias_B, dtype=float)
            if _finite(b_g):
                w = w - b_g
        R = rotation_matrix(q / math.sqrt(float(q.dot(q))))
        a_T = R @ (f - self.x[3:6]) + _GRAVITY_T
        if self._tilt:
            a_T = a_T - np.array([self.x[6], self.x[7], 0.0])
        # _V and _q_g are rebound, never written in place: the history holds them without copies.
        if self.t is None:
            self.t = t
            self._hist.append((t, self._V, a_T, self._q_g, w))
            return
        dt = t - self.t
        if not (0.0 < dt < 1.0):
            if dt >= 1.0:  # a long gap: restart the history, keep v with a grown covariance
                self.P[:3, :3] += np.eye(3) * self.settings.accel_noise ** 2 * dt
                self.t = t
                self._hist.clear()
                self._hist.append((t, self._V, a_T, self._q_g, w))
            return
        self.x[:3] += a_T * dt
        # F = [[I, −R dt, −E dt, 0], [0, I, 0, 0], [0, 0, φ I, 0], [0, 0, 0, φ_g I]]; B = the first row's right part
        P = self.P
        B = -R * dt
        if self._tilt:
            B = np.hstack([B, np.array([[-dt, 0.0], [0.0, -dt], [0.0, 0.0]])]
                          + ([np.zeros((3, 2))] if self._ground else []))
        Pvb, Pbb = P[:3, 3:], P[3:, 3:]
        BPbb = B @ Pbb
        Pvb_new = Pvb + BPbb
        Pvv_new = P[:3, :3] + B @ Pvb.T + Pvb @ B.T + BPbb @ B.T
        _add_diagonal(Pvv_new, self.settings.accel_noise ** 2 * dt)
        if self._tilt:
            # b_a a random walk; b_t (and b_g) first-order Gauss–Markov: decayed by φ, refilled to their std.
            phi = math.exp(-dt / self.settings.tilt_bias_tau_s)
            d = [1.0, 1.0, 1.0, phi, phi]
            q = [self.settings.bias_walk ** 2 * dt] * 3 + [self.settings.tilt_bias_std ** 2 * (1.0 - phi * phi)] * 2
            if self._ground:
                phi_g = math.exp(-dt / self.settings.ground_plane_bias_tau_s)
                d += [phi_g, phi_g]
                q += [self.settings.ground_plane_bias_std ** 2 * (1.0 - phi_g * phi_g)] * 2
            d = np.array(d)
            Pvb_new = Pvb_new * d
            Pbb_new = (Pbb * d[:, None]) * d  # D Pbb D, as its matrix products round
            Pbb_new.flat[:: Pbb_new.shape[0] + 1] += q
            self.x[6:] *= d[3:]
        else:
            Pbb_new = Pbb.copy()
            _add_diagonal(Pbb_new, self.settings.bias_walk ** 2 * dt)
        P[:3, :3] = Pvv_new
        P[:3, 3:] = Pvb_new
        P[3:, :3] = Pvb_new.T
        P[3:, 3:] = Pbb_new
        self._V = self._V + a_T * dt
        self._q_g = quat_mul(self._q_g, _exp(w * dt))
        self.t = t
        self._hist.append((t, self._V, a_T, self._q_g, w))
        self.counters["predictions"] += 1

    def _at(self, t: float) -> Optional[Tuple[np.ndarray, np.ndarray]]:
        """(V(t), q_g(t)) interpolated inside the history (zero-order hold of the samples), None outside it."""
        h = self._hist
        if not h or t > h[-1][0] + 1e-9 or t < h[0][0] - 1e-9:
            return None
        for k in range(len(h) - 1, 0, -1):
            tk = h[k][0]
            tp = h[k - 1][0]
            if tp <= t + 1e-12:
                _, Vp, _, qp, _ = h[k - 1]
                _, _, a_k, _, w_k = h[k]
                tau = min(max(t - tp, 0.0), tk - tp)
                return Vp + a_k * tau, quat_mul(qp, _exp(w_k * tau))
        return h[0][1].copy(), h[0][3].copy()

    def _mean_V(self, t0: float, t1: float) -> Optional[np.ndarray]:
        """Mean of V(s) over [t0, t1] (V is piecewise linear between the samples: trapezoids are exact), None
        when the interval leaves the history."""
        a, b = self._at(t0), self._at(t1)
        if a is None or b is None or not t1 > t0:
            return None
        area = np.zeros(3)
        t_prev, V_prev = t0, a[0]
        for tk, Vk, _, _, _ in self._hist:
            if tk <= t0 or tk >= t1:
                continue
            area += 0.5 * (V_prev + Vk) * (tk - t_prev)
            t_prev, V_prev = tk, Vk
        area += 0.5 * (V_prev + b[0]) * (t1 - t_prev)
        return area / (t1 - t0)

    def relative_attitude(self, q_TB1: np.ndarray, t0: float, t1: float) -> Optional[np.ndarray]:
        """q_TB at t0 from the attitude q_TB1 at t1 and the gyro rotation between them:
        q_TB1 ⊗ q_g(t1)⁻¹ ⊗ q_g(t0).
        None when t0 or t1 lies outside the IMU history."""
        a, b = self._at(t0), self._at(t1)
        if a is None or b is None:
            return None
        q_rel = quat_mul(quat_conj(b[1]), a[1])
        q = quat_mul(np.asarray(q_TB1, dtype=float), q_rel)
        return q / np.linalg.norm(q)

    def displacement_guess(self, t0: float, t1: float) -> np.ndarray:
        """Expected Δp over [t0, t1] from the current estimate carried back with the IMU increments (m)."""
        v_mid = self._v_at(0.5 * (t0 + t1))
        return v_mid * (t1 - t0)

    def _v_at(self, t: float) -> np.ndarray:
        s = self._at(t)
        if s is None or self.t is None:
            return self.v.copy()
        return self.v - (self._V - s[0])

    # -- odometry --------------------------------------------------------------------------------------------

    def update_odometry(self, t0: float, t1: float, delta_p_T: np.ndarray, information_T: np.ndarray) -> str:
        """A depth-odometry displacement (m, T axes) over [t0, t1] with its information (1/m², 3 × 3).
        Returns "applied", "gated", or "skipped" (bad interval, outside the history, non-finite input)."""
        s = self.settings
        dt = float(t1) - float(t0)
        dp = np.asarray(delta_p_T, dtype=float).reshape(3)
        L = np.asarray(information_T, dtype=float).reshape(3, 3)
        V_mean = self._mean_V(float(t0), float(t1)) if 0.0 < dt <= s.max_pair_dt_s else None
        if V_mean is None or not (np.all(np.isfinite(dp)) and np.all(np.isfinite(L))):
            self.counters["skipped"] += 1
            return "skipped"
        # Velocity information: Δp/dt has information Λ dt²; deflated for correlated pixels, with a floor on the
        # observed directions (eigen-decomposition keeps the unobserved ones at 0 information).
        lam_raw, U = np.linalg.eigh(0.5 * (L + L.T))
        lam = np.where(lam_raw >= s.min_direction_information, lam_raw * dt * dt / s.odometry_inflation, 0.0)
        # The two frame stamps' errors (σ_t each) scale the mean velocity Δp/dt by (1 − δdt/dt): a variance
        # 2 σ_t² (u·Δp/dt)² / dt² along each eigen-direction u, large on short pairs at speed.
        stamp_var = 2.0 * s.odometry_stamp_std_s ** 2 * (U.T @ (dp / dt)) ** 2 / (dt * dt)
        with np.errstate(divide="ignore"):
            var = np.where(lam > 1e-9, 1.0 / np.maximum(lam, 1e-300) + s.odometry_floor_mps ** 2 + stamp_var,
                           np.inf)
        info = np.where(np.isfinite(var), 1.0 / var, 0.0)
        Lv = (U * info) @ U.T
        if not np.any(info > 0):
            self.counters["skipped"] += 1
            return "skipped"
        # Δp = ∫ v(s) ds over [t0, t1] and v(s) = v(t) − (V(t) − V(s)), so v(t) = Δp/dt + V(t) − mean V over the
        # pair: exact for any acceleration the IMU saw (a 0.7 s pair while braking, e.g.), and equal to the
        # mid-point value V(t_mid) for a constant one.
        z = dp / dt + (self._V - V_mean)
        r = z - self.x[:3]
        if s.horizontal_from_vertical:
            status = self._update_information_form(r, Lv)
        else:
            status = self._update_considering_the_vertical(r, U, info)
        if status != "applied":
            return status
        self.last_horizontal_information = float(np.linalg.eigvalsh(0.5 * (Lv[:2, :2] + Lv[:2, :2].T))[-1])
        self.counters["updates"] += 1
        return "applied"

    def _gate(self, nis: float) -> str:
        """The χ² gate on a pair's NIS: "applied" (go on), "gated" or "skipped" (non-finite)."""
        self.last_nis = nis
        if not math.isfinite(nis):
            self.counters["skipped"] += 1
            return "skipped"
        if nis > self.settings.gate_chi2 and self.rejections < self.settings.max_rejections:
            self.rejections += 1
            self.counters["gated"] += 1
            return "gated"
        self.rejections = 0
        return "applied"

    def _update_information_form(self, r: np.ndarray, Lv: np.ndarray) -> str:
        """The velocity residual r with information Lv (3 × 3, may be singular) on every state through its
        correlations (``horizontal_from_vertical``, the default)."""
        Hl = np.zeros((len(self.x), len(self.x)))
        Hl[:3, :3] = Lv  # Hᵀ Λ H with H = [I 0]
        P_post = np.linalg.inv(np.linalg.inv(self.P) + Hl)
        S_inv = Lv - Lv @ P_post[:3, :3] @ Lv  # (H P Hᵀ + Lv⁻¹)⁻¹ by Woodbury, valid for a singular Lv
        status = self._gate(float(r @ S_inv @ r))
        if status == "applied":
            self.x = self.x + P_post[:, :3] @ (Lv @ r)
            self.P = 0.5 * (P_post + P_post.T)
        return status

    def _update_considering_the_vertical(self, r: np.ndarray, U: np.ndarray, info: np.ndarray) -> str:
        """The same residual, one row per observed eigen-direction u (variance 1 / info), in covariance form; a row
        within 45° of the vertical does not correct the horizontal states (a Schmidt "consider" gain, Joseph
        covariance)."""
        obs = info > 0
        H = U[:, obs].T
        Rm = np.diag(1.0 / info[obs])
        S = H @ self.P[:3, :3] @ H.T + Rm
        try:
            S_inv = np.linalg.inv(S)
        except np.linalg.LinAlgError:
            self.counters["skipped"] += 1
            return "skipped"
        r_m = H @ r
        status = self._gate(float(r_m @ S_inv @ r_m))
        if status != "applied":
            return status
        K = self.P[:, :3] @ H.T @ S_inv
        K[self._horizontal_states[:, None], np.flatnonzero(np.abs(H[:, 2]) >= _VERTICAL_ROW_COS)] = 0.0
        Hx = np.zeros((len(H), len(self.x)))
        Hx[:, :3] = H
        self._joseph(K, Hx, Rm)
        self.x = self.x + K @ r_m
        return "applied"

    def update_tilt_bias(self, bias_T: np.ndarray, covariance_T: np.ndarray) -> str:
        """A measurement of the horizontal tilt bias b_t (m/s², T's x and y) with its 2 × 2 covariance, e.g. from the
        ground plane (nova.pipeline.ground_plane). Returns "applied", "gated" (χ² above ``gate_chi2``) or
        "skipped" (no tilt state, non-finite input)."""
        z = np.asarray(bias_T, dtype=float).reshape(2)
        Rm = np.asarray(covariance_T, dtype=float).reshape(2, 2)
        if not self._tilt or not (np.all(np.isfinite(z)) and np.all(np.isfinite(Rm))):
            return "skipped"
        H = np.zeros((2, len(self.x)))
        H[0, 6] = H[1, 7] = 1.0
        if self._ground:  # the ground's own slope adds to what the plane shows
            H[0, 8] = H[1, 9] = 1.0
        r = z - H @ self.x
        S = H @ self.P @ H.T + Rm
        try:
            S_inv = np.linalg.inv(S)
        except np.linalg.LinAlgError:
            return "skipped"
        if float(r @ S_inv @ r) > self.settings.gate_chi2:
            return "gated"
        K = self.P @ H.T @ S_inv
        self.x = self.x + K @ r
        self._joseph(K, H, Rm)
        return "applied"

    def _joseph(self, K: np.ndarray, H: np.ndarray, Rm: np.ndarray) -> None:
        """P ← (I − K H) P (I − K H)ᵀ + K R Kᵀ: the covariance of any gain K, so also of a gain with the rows of
        the states a measurement must not correct set to 0 (a Schmidt "consider" update)."""
        IKH = np.eye(len(self.x)) - K @ H
        self.P = IKH @ self.P @ IKH.T + K @ Rm @ K.T
        self.P = 0.5 * (self.P + self.P.T)

    def update_vertical(self, v_z: float, std: Optional[float] = None) -> bool:
        """Pseudo-measurement v_W,z = v_z (m/s), e.g. the UKF's v_T,z with the target on the ground; std default
        ``target_vertical_std_mps``. Returns whether it was applied (not when disabled or non-finite)."""
        sd = self.settings.target_vertical_std_mps if std is None else std
        if sd is None or not (math.isfinite(v_z) and math.isfinite(sd) and sd > 0):
            return False
        S = self.P[2, 2] + sd * sd
        k = self.P[:, 2] / S
        if self.settings.horizontal_from_vertical:
            self.x = self.x + k * (v_z - self.x[2])
            self.P = self.P - np.outer(k, self.P[2, :])
            self.P = 0.5 * (self.P + self.P.T)
            return True
        k[self._horizontal_states] = 0.0
        H = np.zeros((1, len(self.x)))
        H[0, 2] = 1.0
        self._joseph(k[:, None], H, np.array([[sd * sd]]))
        self.x = self.x + k * (v_z - self.x[2])
        return True

    @property
    def v(self) -> np.ndarray:
        """v_W (m/s, T axes)."""
        return self.x[:3]

    @v.setter
    def v(self, value: np.ndarray) -> None:
        self.x[:3] = np.asarray(value, dtype=float)

    @property
    def accel_bias(self) -> np.ndarray:
        """Accelerometer bias estimate (m/s², body)."""
        return self.x[3:6]

    @property
    def tilt_bias(self) -> np.ndarray:
        """Horizontal acceleration bias in T from the attitude's roll/pitch error (m/s², x and y); zeros without
        the state (``tilt_bias_std`` None)."""
        return self.x[6:8] if self._tilt else np.zeros(2)

    @property
    def std(self) -> np.ndarray:
        """Per-axis std of v_W (m/s)."""
        return np.sqrt(np.clip(np.diag(self.P)[:3], 0.0, None))

    def horizontal_std(self) -> float:
        """The largest std of v_W in the horizontal plane (m/s): the square root of the larger eigenvalue of its
        2 × 2 covariance block."""
        a, b, c = float(self.P[0, 0]), float(self.P[0, 1]), float(self.P[1, 1])
        return math.sqrt(max(0.0, 0.5 * (a + c) + math.hypot(0.5 * (a - c), b)))


_GRAVITY_T = np.array([0.0, 0.0, -GRAVITY_MPS2])
_VERTICAL_ROW_COS = math.cos(math.radians(45.0))  # an observed direction this close to the vertical is a vertical row


def _finite(v: np.ndarray) -> bool:
    """All entries finite (np.all(np.isfinite(v)) for a small vector, without the ufunc overhead)."""
    return all(map(math.isfinite, v.ravel().tolist()))


def _add_diagonal(M: np.ndarray, c: float) -> None:
    """M += c I in place (M square); the off-diagonal entries are not touched."""
    M.flat[:: M.shape[0] + 1] += c


def _exp(r: np.ndarray) -> np.ndarray:
    a = math.sqrt(float(r.dot(r)))  # = np.linalg.norm(r) (its own formula for a real vector)
    rx, ry, rz = r.tolist()
    if a < 1e-12:
        return np.array([1.0, 0.5 * rx, 0.5 * ry, 0.5 * rz])
    s = math.sin(a / 2) / a
    return np.array([math.cos(a / 2), s * rx, s * ry, s * rz])
