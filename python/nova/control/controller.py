"""The control stage: the native NMPC + the reference generator, with what the NMPC's model lacks compensated
(disturbance feed-forward, field-of-view climb, floor, orbit fade, rate lead; docs/control.md).

It is built from the configuration and the few values that are the mission's or the vehicle's own (d_safe, the
vertical offset, the camera's optical axis in B); each tick receives everything else as a :class:`ControlInput`
and returns a :class:`ControlOutput`. It knows nothing of the pipeline that feeds it.

Frames: T the target frame (gravity aligned, at the target), B body FLU. Quaternions [w, x, y, z].
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field
from typing import Any, Optional, Sequence

import numpy as np

from nova import _core
from nova.config import NovaConfig
from nova.control.disturbance import GRAVITY_MPS2, DisturbanceObserver, fov_extra_height
from nova.control.drag_estimate import DragEstimator
from nova.control.factories import nmpc_from_config, reference_generator_from_config
from nova.control.hover_thrust import HoverThrustEstimator
from nova.control.look_ahead import LookAheadYaw, target_yaw
from nova.rotations import rotation_matrix, yaw

__all__ = ["ControlInput", "ControlOutput", "NmpcController"]

_log = logging.getLogger(__name__)

FEATURE_OBSTACLE_VELOCITIES = "nmpc.obstacle_velocities_T"
"""The native capability (``nova._core.features``) of Nmpc.solve taking each obstacle point's velocity in T."""
FEATURE_SET_MASS = "nmpc.set_mass"
"""The native capability of Nmpc.set_mass (the hover-thrust estimate's effective mass)."""
FEATURE_ROTOR_DRAG = "nmpc.rotor_drag"
"""The native capability of rotor drag in the NMPC's model (QuadrotorParams.drag_xy, Nmpc.set_air_velocity)."""


def _no_points() -> np.ndarray:
    return np.zeros((0, 3))


@dataclass(frozen=True)
class ControlInput:
    """What one control tick needs (SI units; T axes = W axes)."""

    t: float
    """Tick time (s)."""
    p_T: np.ndarray
    """Estimated drone position in T (m)."""
    v_T: np.ndarray
    """Estimated drone velocity in T (m/s)."""
    q_TB: np.ndarray
    """Estimated attitude [w, x, y, z]."""
    w_B: np.ndarray
    """Estimated body rates (rad/s, B)."""
    pixel_x: Optional[float] = None
    """Pixel column of a recent target box (yaw reference ψ̄ = ψ − atan((x − cx)/fx)); None: line-of-sight yaw."""
    obstacles_T: np.ndarray = field(default_factory=_no_points)
    """(K, 3) obstacle points in T (m), nearest first."""
    obstacle_velocities_T: Optional[np.ndarray] = None
    """(K, 3) velocity of each point in T (m/s); None: the points are static in T over the horizon."""
    f_B_imu: Optional[np.ndarray] = None
    """Latest accelerometer specific force (m/s², B); None: none yet."""
    t_f_B_imu: Optional[float] = None
    """Time of ``f_B_imu``'s sample (s); None: a new sample on every tick. The hover-thrust estimate fuses each
    sample once, so a stalled IMU does not feed one old sample against the commands sent since."""
    t_last_update: Optional[float] = None
    """Time of the last accepted target measurement (s); None: none. The disturbance is fed forward only while
    it is recent."""
    ground_z_T: Optional[float] = None
    """Height of the ground under the target in T (m); None: unknown (no floor)."""
    goal_bearing_T: Optional[np.ndarray] = None
    """Unit horizontal bearing of the goal from the target in T; None: the line of sight."""
    goal_angle_rad: float = 0.0
    """Angle of that bearing from the line of sight (rad); fades the orbit cost."""
    v_W: Optional[np.ndarray] = None
    """Estimated drone velocity over the ground (m/s, T axes); None: unknown. The hover-thrust estimate's
    speed gate and the look-ahead yaw (control.reference.look_ahead_max_deg) read it."""
    accel_bias_B: Optional[np.ndarray] = None
    """Accelerometer-bias estimate (m/s², B), taken off ``f_B_imu`` by the hover-thrust estimate only (a 0.18 m/s²
    bias along body z reads as a 1.8 % hover-thrust error); None: none."""


@dataclass(frozen=True)
class ControlOutput:
    """The NMPC's command for one tick."""

    thrust_N: float
    thrust_normalized: float
    body_rates: np.ndarray
    """Body-rate command (rad/s, B)."""
    status: str
    """The NMPC's status: "success", or the reason its fallback (level hover thrust, zero rates) was returned."""
    solve_us: float = 0.0
    max_slack: float = 0.0
    plan_p_T: Optional[np.ndarray] = None
    """(N + 1, 3) the plan's positions in T (m), node k at t + k·plan_dt_s; None when the NMPC failed."""
    plan_dt_s: float = 0.0

    @property
    def ok(self) -> bool:
        return self.status == "success"


class NmpcController:
    """:class:`nova._core.control.Nmpc` + the reference generator.

    The reference ramp restarts (t_since_start = 0) whenever tracking (re)starts (:meth:`restart`). With
    ``control.reference.disturbance_feedforward`` a :class:`nova.control.DisturbanceObserver` estimates the
    relative acceleration the NMPC's model lacks (target acceleration, drag, wind, mass error) and the reference
    feeds it forward over the horizon; :func:`nova.control.fov_extra_height` raises the goal when the tilt that
    acceleration needs would put the target above the camera's view (docs/control.md). Both restart with tracking.

    ``d_safe_m`` and ``vertical_offset_m`` default to ``control.reference``'s; ``optical_axis_B`` (the camera's
    optical axis in B) to the configured extrinsics'.
    """

    def __init__(self, config: NovaConfig, *, d_safe_m: Optional[float] = None,
                 vertical_offset_m: Optional[float] = None,
                 optical_axis_B: Optional[Sequence[float]] = None) -> None:
        rc = config.control.reference
        self._rc = rc
        self._d_safe_m = rc.d_safe_m if d_safe_m is None else float(d_safe_m)
        self._vertical_offset_m = rc.vertical_offset_m if vertical_offset_m is None else float(vertical_offset_m)
        if optical_axis_B is None:
            optical_axis_B = rotation_matrix(np.asarray(config.extrinsics.q_BC, dtype=float))[:, 2]
        self._optical_axis_B = np.array(optical_axis_B, dtype=float)
        self._nmpc = nmpc_from_config(config)
        self._ref = reference_generator_from_config(config, d_safe_m=self._d_safe_m,
                                                    vertical_offset_m=self._vertical_offset_m)
        self._observer = DisturbanceObserver(config.control.vehicle.mass_kg, rc.disturbance_bandwidth_rad_s,
                                             rc.disturbance_max_mps2, rc.disturbance_imu_bandwidth_rad_s) \
            if rc.disturbance_feedforward != "off" or rc.fov_max_extra_height_m > 0 else None
        self.max_obstacles = int(config.control.nmpc.max_obstacles)
        self._orbit_weight = float(config.control.nmpc.Q_orbit)
        self.takes_velocities = FEATURE_OBSTACLE_VELOCITIES in _core.features
        """Whether this build's Nmpc.solve takes obstacle_velocities_T (the moving-point CBF)."""
        self._dt = float(config.control.nmpc.dt)
        self._horizon = int(config.control.nmpc.horizon)
        self._plan_gate_m = config.control.nmpc.plan_gate_m
        self._gate_radius_m = config.control.nmpc.cbf_radius_m + (self._plan_gate_m or 0.0)
        self.gated_points = 0
        """Obstacle points the plan gate left out on the last tick (control.nmpc.plan_gate_m)."""
        self._rate_lead_nodes = config.control.rate_command_lead_s / config.control.nmpc.dt
        self._look_ahead = LookAheadYaw(rc.look_ahead_max_deg, rc.look_ahead_speed_mps, rc.look_ahead_tau_s)
        self._fx, self._cx = float(config.camera.fx), float(config.camera.cx)
        self._look_ahead_nodes = min(int(config.control.nmpc.horizon),
                                     int(round(rc.look_ahead_s / config.control.nmpc.dt)))
        """The plan node whose velocity the look-ahead turns toward (control.reference.look_ahead_s)."""
        self._feedforward_max_age_s = 0.1  # feed the disturbance forward only on a fresh estimate (3 frames)
        self._has_floor = rc.floor_clearance_m > 0
        veh = config.control.vehicle
        self._thrust_max_N = veh.thrust_max_N
        self._drag_xy, self._drag_z = float(veh.rotor_drag[0]), float(veh.rotor_drag[2])
        de = config.control.drag_estimate
        self._drag_estimate = DragEstimator(self._drag_xy, de) if de.enabled else None
        self._has_drag = self._drag_xy > 0 or self._drag_z > 0 or self._drag_estimate is not None
        if self._has_drag and FEATURE_ROTOR_DRAG not in _core.features:
            raise RuntimeError(f"control.vehicle.rotor_drag needs a native core with {FEATURE_ROTOR_DRAG!r}; this "
                               f"build offers {sorted(_core.features)}: rebuild (pip install .)")
        ht = config.control.hover_thrust
        if ht.enabled and FEATURE_SET_MASS not in _core.features:
            raise RuntimeError(f"control.hover_thrust.enabled needs a native core with {FEATURE_SET_MASS!r}; this "
                               f"build offers {sorted(_core.features)}: rebuild (pip install .)")
        self._hover_thrust = HoverThrustEstimator(veh.mass_kg * GRAVITY_MPS2 / veh.thrust_max_N, ht) \
            if ht.enabled else None
        self._airborne_height_m = ht.airborne_height_m
        self._z_lowest = math.inf  # lowest estimated height since the start (take-off without a ground estimate)
        self._saturation = sat = config.control.saturation
        limits = ([config.control.nmpc.tilt_max_deg] if sat.tilt_guard else []) + \
            ([sat.flip_guard_deg] if sat.flip_guard_deg is not None else [])
        self._tilt_cos_max = math.cos(math.radians(min(limits))) if limits else None
        """cos of the guard's tilt limit (control.saturation): the NMPC's tilt limit with tilt_guard, the flip
        guard's, the smaller of both; None: no guard."""
        self.saturation_ticks = {"thrust_capped": 0, "tilt_guard": 0}
        """Control ticks on which the saturation rule acted (control.saturation)."""
        self._warned: set = set()
        self._t_start: Optional[float] = None
        self._t_last: Optional[float] = None
        self.last_result: Any = None
        self.restart(None)

    @property
    def nmpc(self) -> Any:
        return self._nmpc

    @property
    def observer(self) -> Optional[DisturbanceObserver]:
        """The disturbance observer (None when neither the feed-forward nor the field-of-view climb is on)."""
        return self._observer

    def restart(self, t: Optional[float]) -> None:
        """Tracking (re)starts at t (s): the reference ramp, the observer, the climb and the floor start over."""
        self._t_start = t
        self._t_last = None
        self.extra_height_m = 0.0
        self._height_max_m = -math.inf  # highest estimated height above the ground since tracking (re)started
        self.floor_z_T = -math.inf
        self.a_dist_T = np.zeros(3)
        self._target_feedforward_T = np.zeros(3)
        self.view_acceleration_T = np.zeros(3)
        """The acceleration beyond thrust and gravity whose tilt the field-of-view climb answers (m/s², T): the
        observer's d̂ plus the model's rotor drag."""
        self._look_ahead.reset()
        self._t_plan: Optional[float] = None  # time of the last successful plan since tracking (re)started
        self._last_thrust_normalized: Optional[float] = None  # the command of the previous tick (hover thrust)
        if self._observer is not None:
            self._observer.reset()

    @property
    def drag_estimate(self) -> Optional[DragEstimator]:
        """The in-flight drag estimate (None unless control.drag_estimate.enabled)."""
        return self._drag_estimate

    @property
    def hover_thrust(self) -> Optional[HoverThrustEstimator]:
        """The hover-thrust estimate (None unless control.hover_thrust.enabled)."""
        return self._hover_thrust

    @property
    def hover_thrust_N(self) -> Optional[float]:
        """The estimated hover thrust in the model's newtons, θ̂ · T_max (None without the estimate: the model's
        m g holds)."""
        return None if self._hover_thrust is None else self._hover_thrust.hover * self._thrust_max_N

    def note_command(self, thrust_N: float) -> None:
        """The thrust actually sent this tick when the caller overrides the NMPC (its fallback hold)."""
        if self._observer is not None:
            self._observer.set_thrust(thrust_N)
        self._last_thrust_normalized = float(thrust_N) / self._thrust_max_N

    def command(self, inp: ControlInput) -> ControlOutput:
        """One NMPC step."""
        if self._t_start is None:
            self._t_start = inp.t
        if self._hover_thrust is not None:
            self._update_hover_thrust(inp)
        if self._drag_estimate is not None:
            f_B = inp.f_B_imu
            if f_B is not None and inp.accel_bias_B is not None:
                f_B = np.asarray(f_B, dtype=float) - np.asarray(inp.accel_bias_B, dtype=float)
            self._drag_xy = self._drag_estimate.update(inp.t, f_B, inp.q_TB, inp.v_W, inp.w_B, inp.t_f_B_imu)
            self._nmpc.set_drag(self._drag_xy, self._drag_z)
        c_T, a_drag = self._air_velocity(inp)
        d_hat = self._update_disturbance(inp, a_drag)
        if c_T is not None:
            # the air velocity follows the target's acceleration that the reference feeds forward
            self._nmpc.set_air_velocity(c_T, -self._target_feedforward_T)
        dt = 0.0 if self._t_last is None else max(0.0, inp.t - self._t_last)
        # the climb answers the tilt of everything beyond thrust and gravity: the model's drag included
        self.view_acceleration_T = d_hat if a_drag is None else d_hat + a_drag
        self._climb_for_the_view(inp.p_T, self.view_acceleration_T, dt)
        self._t_last = inp.t
        self._update_floor(inp.p_T, inp.ground_z_T, dt)
        self._fade_orbit(inp.goal_bearing_T, inp.goal_angle_rad)
        ref = self._ref.generate(inp.p_T, inp.q_TB, inp.t - self._t_start, pixel_x=inp.pixel_x,
                                 a_dist_T=self.a_dist_T, extra_height=self.extra_height_m,
                                 yaw_offset=self._look_ahead_offset(inp), goal_direction=inp.goal_bearing_T)
        res = self._solve(inp, ref)
        self.last_result = res
        self._t_plan = inp.t if res.ok else None
        thrust_N, thrust_normalized = float(res.thrust_N), float(res.thrust_normalized)
        rates = self._rates_ahead(res, inp.w_B)
        if res.ok:
            thrust_N, thrust_normalized = self._cap_thrust(thrust_N, thrust_normalized)
            rates = self._guard_tilt(inp.q_TB, rates)
        if self._observer is not None:
            self._observer.set_thrust(thrust_N)
        self._last_thrust_normalized = thrust_normalized
        plan = np.asarray(res.X, dtype=float)[:, 0:3].copy() if res.ok else None
        return ControlOutput(thrust_N=thrust_N, thrust_normalized=thrust_normalized, body_rates=rates,
                             status=str(res.status), solve_us=float(res.solve_time_us),
                             max_slack=float(res.max_slack), plan_p_T=plan, plan_dt_s=self._dt)

    # -- the parts of a step -----------------------------------------------------------------------------------

    def _update_hover_thrust(self, inp: ControlInput) -> None:
        """θ̂ from the previous tick's command and the latest specific force → the mass the NMPC and the
        observer see, m_eff = θ̂ T_max / g (their thrust stays in the model's newtons)."""
        z = float(inp.p_T[2])
        self._z_lowest = min(self._z_lowest, z)
        if inp.ground_z_T is not None:
            airborne = z - float(inp.ground_z_T) > self._airborne_height_m
        else:
            airborne = z - self._z_lowest > self._airborne_height_m
        c = math.nan if self._last_thrust_normalized is None else self._last_thrust_normalized
        speed = None if inp.v_W is None else float(np.linalg.norm(inp.v_W))
        f_B = inp.f_B_imu
        if f_B is not None and inp.accel_bias_B is not None:
            f_B = np.asarray(f_B, dtype=float) - np.asarray(inp.accel_bias_B, dtype=float)
        theta = self._hover_thrust.update(inp.t, c, f_B, inp.q_TB, airborne, speed, f_B_t=inp.t_f_B_imu)
        m_eff = theta * self._thrust_max_N / GRAVITY_MPS2
        self._nmpc.set_mass(m_eff)
        if self._observer is not None:
            self._observer.set_mass(m_eff)

    def _warn_once(self, what: str, message: str) -> None:
        self.saturation_ticks[what] += 1
        if what not in self._warned:
            self._warned.add(what)
            _log.warning(message + " (logged once per flight; control.saturation, docs/control.md)")

    def _cap_thrust(self, thrust_N: float, thrust_normalized: float) -> tuple[float, float]:
        """Attitude before thrust: the collective sent is at most thrust_max_fraction of full thrust."""
        cap = self._saturation.thrust_max_fraction
        if cap >= 1.0 or thrust_normalized <= cap:
            return thrust_N, thrust_normalized
        self._warn_once("thrust_capped", f"thrust command saturated: {thrust_normalized:.2f} of full thrust asked, "
                                         f"{cap:.2f} sent, the rest left to the attitude")
        return thrust_N * cap / thrust_normalized, cap

    def _guard_tilt(self, q_TB: np.ndarray, rates: np.ndarray) -> np.ndarray:
        """Attitude before the plan: above the tilt limit, the roll/pitch rate command is corrected so that the
        tilt returns to the limit, d(R₂₂)/dt ≥ k (cos tilt_max − R₂₂), with d(R₂₂)/dt = ω · (e_z × Rᵀe_z).
        The limit: control.nmpc.tilt_max_deg with tilt_guard, control.saturation.flip_guard_deg, the smaller."""
        if self._tilt_cos_max is None:
            return rates
        q = np.asarray(q_TB, dtype=float)
        up_B = rotation_matrix(q / np.linalg.norm(q))[2]  # world up in B
        if up_B[2] >= self._tilt_cos_max:
            return rates
        n = np.array([-up_B[1], up_B[0], 0.0])  # e_z × up_B
        n2 = float(n @ n)
        if n2 < 1e-6:  # upside down: any horizontal axis turns it back
            n, n2 = np.array([1.0, 0.0, 0.0]), 1.0
        want = self._saturation.tilt_return_rate * (self._tilt_cos_max - float(up_B[2]))
        have = float(rates @ n)
        self._warn_once("tilt_guard", f"tilt {math.degrees(math.acos(max(-1.0, min(1.0, float(up_B[2]))))):.0f}° "
                                      f"above the limit {math.degrees(math.acos(self._tilt_cos_max)):.0f}°: the "
                                      f"rate command brings it back")
        if have >= want:
            return rates
        return np.asarray(rates, dtype=float) + (want - have) * n / n2

    def _air_velocity(self, inp: ControlInput) -> tuple[Optional[np.ndarray], Optional[np.ndarray]]:
        """With rotor drag in the model: the NMPC's air velocity c = v_W − v_T (T's origin over the ground, still
        air; 0 while v_W is unknown, so the model's drag then acts on v_T) and the model's drag acceleration now,
        −(d_xy w + (d_z − d_xy) r (rᵀ w)) with w = v_T + c (for the observer); (None, None) without drag."""
        if not self._has_drag:
            return None, None
        v_T = np.asarray(inp.v_T, dtype=float)
        c = np.zeros(3)
        if inp.v_W is not None:
            v_W = np.asarray(inp.v_W, dtype=float)
            if v_W.shape == (3,) and np.all(np.isfinite(v_W)):
                c = v_W - v_T
        if not np.all(np.isfinite(c)):
            c = np.zeros(3)
        w = v_T + c
        q = np.asarray(inp.q_TB, dtype=float)
        r = rotation_matrix(q / np.linalg.norm(q))[:, 2]
        a_drag = -(self._drag_xy * w + (self._drag_z - self._drag_xy) * float(r @ w) * r)
        return c, (a_drag if np.all(np.isfinite(a_drag)) else None)

    def _update_disturbance(self, inp: ControlInput, a_drag_T: Optional[np.ndarray] = None) -> np.ndarray:
        """Observer step → d̂ (returned, for the climb) and the part fed forward, :attr:`a_dist_T`. `a_drag_T` is
        the model's own drag acceleration now (None: no drag in the model), which the observer's drone part
        leaves out."""
        d_hat = np.zeros(3)
        if self._observer is not None:
            d_hat = self._observer.update(inp.t, inp.v_T, inp.q_TB, inp.f_B_imu, a_model_T=a_drag_T).copy()
        mode = self._rc.disturbance_feedforward
        self.a_dist_T = np.zeros(3)
        self._target_feedforward_T = np.zeros(3)  # the target's part of a_dist_T (−its acceleration)
        if inp.t_last_update is None or inp.t - inp.t_last_update > self._feedforward_max_age_s:
            # Coasting without measurements, v_T is the UKF's prediction and the observer's target part is not
            # information (rendered urban-maze: it ran to 43 m/s² a few frames after the detector lost the target).
            mode = "off"
        if mode == "all":
            self.a_dist_T = d_hat
            self._target_feedforward_T = self._observer.d_target_clipped()
        elif mode == "target":
            self.a_dist_T = self._target_feedforward_T = self._observer.d_target_clipped()
        elif mode == "drone":
            self.a_dist_T = self._observer.d_drone_clipped()
        elif mode == "closing":
            self.a_dist_T = self._target_feedforward_T = self._closing_part(inp.p_T)
        elif mode == "drone+closing":
            self._target_feedforward_T = self._closing_part(inp.p_T)
            self.a_dist_T = self._observer.clipped(self._observer.d_drone + self._target_feedforward_T)
        return d_hat

    def _closing_part(self, p_T: np.ndarray) -> np.ndarray:
        """Only the target's part that pushes the drone toward it (braking, turning toward the drone), along the
        horizontal line of sight: its lag then errs on the side of a larger distance."""
        r = math.hypot(p_T[0], p_T[1])
        if not r > 1e-6:
            return np.zeros(3)
        u = -np.array([p_T[0], p_T[1], 0.0]) / r
        # bounded like the observer's other outputs: a glitch in the target part (seen: 43 m/s² while the estimate
        # coasted without measurements) must not become a 19 rad/s roll command
        push = min(max(0.0, float(self._observer.d_target @ u)), self._observer.max_mps2)
        return push * u

    def _climb_for_the_view(self, p_T: np.ndarray, d_hat: np.ndarray, dt: float) -> None:
        """The field-of-view climb :attr:`extra_height_m`, rate-limited to fov_climb_rate_mps."""
        rc = self._rc
        if rc.fov_max_extra_height_m > 0:
            want = fov_extra_height(p_T, d_hat, self._optical_axis_B, self._vertical_offset_m,
                                    self._d_safe_m, rc.fov_margin_deg, rc.fov_max_extra_height_m)
            step = rc.fov_climb_rate_mps * dt
            self.extra_height_m = float(np.clip(want, self.extra_height_m - step, self.extra_height_m + step))

    def _update_floor(self, p_T: np.ndarray, ground_z_T: Optional[float], dt: float) -> None:
        """The NMPC's floor in T: the ground under the target + floor_clearance_m, but never above the highest
        height (above that ground) reached since tracking (re)started minus 0.1 m, so a take-off from the ground is
        not a violation; it rises by at most floor_rise_mps · dt per tick (a jump of the ground estimate must not
        become a sudden climb) and falls at once."""
        if not self._has_floor or ground_z_T is None:
            return
        ground = float(ground_z_T)
        h = float(p_T[2]) - ground
        self._height_max_m = max(self._height_max_m, h)
        want = ground + min(self._rc.floor_clearance_m, self._height_max_m - 0.1)
        if math.isfinite(self.floor_z_T):
            want = min(want, self.floor_z_T + self._rc.floor_rise_mps * dt)
        self.floor_z_T = want
        self._nmpc.set_floor(self.floor_z_T)

    @property
    def yaw_offset_rad(self) -> float:
        """The look-ahead's yaw offset on the last tick (rad; control.reference.look_ahead_max_deg)."""
        return self._look_ahead.offset_rad

    def _look_ahead_offset(self, inp: ControlInput) -> float:
        """The yaw offset toward the velocity over the ground (0 when the look-ahead is off)."""
        if not self._look_ahead.enabled:
            return 0.0
        psi = target_yaw(inp.p_T, yaw(inp.q_TB), inp.pixel_x, self._fx, self._cx)
        v, k = inp.v_W, self._look_ahead_nodes
        res = self.last_result
        fresh = self._t_plan is not None and inp.t - self._t_plan <= 2.0 * self._dt  # not a plan from before a hold
        if v is not None and k > 0 and res is not None and fresh:
            # The plan's velocity change in T over k nodes is its velocity change over the ground (T moves with
            # the target, whose own motion the NMPC does not predict).
            X = np.asarray(res.X, dtype=float)
            v = np.asarray(v, dtype=float) + X[k, 3:6] - X[0, 3:6]
        return self._look_ahead.update(inp.t, psi, v)

    def _fade_orbit(self, goal_bearing_T: Optional[np.ndarray], goal_angle_rad: float) -> None:
        """The orbit cost fights a goal that moves the drone across the line of sight: faded out with its angle."""
        angle = abs(float(goal_angle_rad)) if goal_bearing_T is not None else 0.0
        q_orbit = self._orbit_weight * max(0.0, 1.0 - angle / math.radians(self._rc.trail_orbit_fade_deg))
        if q_orbit != self._nmpc.orbit_weight:
            self._nmpc.set_orbit_weight(q_orbit)

    def _solve(self, inp: ControlInput, ref: np.ndarray) -> Any:
        x0 = np.concatenate([inp.p_T, inp.v_T, inp.q_TB, inp.w_B])
        pts = inp.obstacles_T
        vel = None if inp.obstacle_velocities_T is None else np.asarray(inp.obstacle_velocities_T, dtype=float)
        if self._plan_gate_m is not None and len(pts):
            keep = self._gate(x0, ref, np.asarray(pts, dtype=float), vel)
            pts = pts[keep]
            vel = None if vel is None else vel[keep]
        self.gated_points = len(inp.obstacles_T) - len(pts)
        obs = pts[: self.max_obstacles] if len(pts) and self.max_obstacles > 0 else None
        if obs is not None and vel is not None and self.takes_velocities:
            return self._nmpc.solve(x0, ref, obs, obstacle_velocities_T=vel[: len(obs)])
        return self._nmpc.solve(x0, ref, obs)

    def _gate(self, x0: np.ndarray, ref: np.ndarray, pts: np.ndarray, vel: Optional[np.ndarray]) -> np.ndarray:
        """Which points come closer than cbf_radius + plan_gate_m (control.nmpc.plan_gate_m) to the reference's path
        or to x0's straight-line motion over the horizon, each point moved at its velocity w in T. Neither path
        depends on the avoidance itself (the last plan would: a point it clears is left out, the plan returns,
        the point comes back, 50 times a second)."""
        t = self._dt * np.arange(self._horizon + 1)
        w = np.zeros_like(pts) if vel is None else vel
        moved = pts[:, None, :] + w[:, None, :] * t[None, :, None]  # (K, N + 1, 3)
        ref_p = np.asarray(ref, dtype=float)[:, 0:3]
        if ref_p.shape[0] != t.size:
            ref_p = np.broadcast_to(ref_p[-1], (t.size, 3))
        closest = np.full(len(pts), np.inf)
        for path in (ref_p, x0[0:3] + np.outer(t, x0[3:6])):
            rel = path[None, :, :] - moved
            # Closest approach on each segment between nodes (3 m apart at 15 m/s): the relative motion is linear
            # there.
            a, ab = rel[:, :-1], np.diff(rel, axis=1)
            s = np.clip(-np.einsum("knj,knj->kn", a, ab) / np.maximum(np.einsum("knj,knj->kn", ab, ab), 1e-12),
                        0.0, 1.0)
            closest = np.minimum(closest, np.linalg.norm(a + s[:, :, None] * ab, axis=2).min(axis=1))
        return closest < self._gate_radius_m

    def _rates_ahead(self, res: Any, w_B: np.ndarray) -> np.ndarray:
        """ω of the plan `rate_command_lead_s` ahead: node f = lead/dt of X (node 0 = the measured ω_B), linear
        between nodes; exactly the NMPC's own command (node 1) when the lead is one dt."""
        f = self._rate_lead_nodes
        if not res.ok or abs(f - 1.0) < 1e-9:
            return np.asarray(res.body_rates, dtype=float)
        X = np.asarray(res.X)
        k = min(int(f), X.shape[0] - 2)
        a = min(f - k, 1.0)
        return (1.0 - a) * X[k, 10:13] + a * X[k + 1, 10:13]
