"""The onboard orchestration of NOVA, shared verbatim by the simulator and the (future) onboard runner.

Only the sources (camera, IMU, flight-controller attitude) and the sink (the thrust + body-rate command) differ
between the two; everything between them is here:

* camera frame → adaptive zoom crop → detector (on the crop) → depth completion (stereo + relative disparity)
  → histogram depth in the box → back-projection C → B → T → data association → UKF position update at the
  frame's *capture* time (the UKF re-propagates over the perception latency);
* IMU sample → UKF predict; flight-controller attitude → UKF attitude update;
* control tick → reference generation → NMPC with the TTC obstacle points of the last frame → command.

Safe behaviour (see docs/simulation.md): before the first acquisition the vehicle stays disarmed on the ground
(``mode="idle"``); with an estimate older than ``stale_after_s`` it holds level attitude and damps its vertical
speed (``mode="hold"``) while the zoom window grows back to the full frame to re-acquire.

Frames: W world ENU; T the target frame (gravity aligned, at the target); B body FLU; C camera optical.
Quaternions [w, x, y, z].
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import Any, List, Optional, Protocol, Sequence, Tuple

import numpy as np

from nova.config import NovaConfig, PipelineConfig
from nova.estimation.trail import TargetTrail
from nova.estimation.world_velocity import WorldVelocityFilter
from nova.perception import depth_completion_from_config
from nova.rotations import quat_mul as _quat_mul, rotation_matrix as _R

__all__ = [
    "Command",
    "FrameReport",
    "Pipeline",
    "PipelineSettings",
]

GRAVITY_MPS2 = 9.81
Box = Tuple[float, float, float, float]
Crop = Tuple[int, int, int, int]


class _DetectorLike(Protocol):
    input_size: Tuple[int, int]

    def detect(self, frame: Any, crop: Crop) -> list: ...


class _RelativeDisparityLike(Protocol):
    def relative_disparity(self, frame: Any) -> np.ndarray: ...


PipelineSettings = PipelineConfig
"""The pipeline's orchestration settings: the typed configuration section ``pipeline`` (nova.config.pipeline);
``Pipeline`` uses ``config.pipeline`` unless given its own."""


@dataclass
class FrameReport:
    """What one camera frame did in the pipeline (for logs, plots and the metrics)."""

    t: float
    crop: Crop
    detections: list
    chosen: Optional[Any] = None
    depth_m: Optional[float] = None
    p_T_measured: Optional[np.ndarray] = None
    accepted: bool = False
    reason: str = ""
    obstacles_T: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    v_W_est: Optional[np.ndarray] = None
    """The drone's world-velocity estimate after this frame (m/s, T axes)."""
    odometry: str = ""
    """Depth odometry of this frame pair: "" (not run), its status, and the filter outcome, e.g. "ok/applied"."""
    cut: Tuple[bool, bool, bool, bool] = (False, False, False, False)
    """Sides (left, top, right, bottom) of the chosen box cut by the crop's border (completed before use)."""


@dataclass
class Command:
    """The command sent to the flight controller: collective thrust and body rates."""

    t: float
    thrust_N: float
    thrust_normalized: float
    body_rates: np.ndarray
    armed: bool
    mode: str
    """"idle" (disarmed, target never acquired), "track" (NMPC), "hold" (stale estimate: level hover)."""
    nmpc_status: str = ""
    solve_us: float = 0.0


# --------------------------------------------------------------------------------------------------------------
# Small quaternion helpers (numpy, [w, x, y, z]); the native ones are used on hot paths where they exist.


def _yaw(q: np.ndarray) -> float:
    w, x, y, z = q
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


class Pipeline:
    """The onboard loop. Feed it :meth:`on_imu`, :meth:`on_attitude`, :meth:`on_frame`; ask :meth:`control`.

    ``kernels``, ``estimator`` and ``controller`` default to NOVA's native implementations
    (:mod:`nova._core.perception`, :class:`nova._core.estimation.Ukf`, :class:`nova._core.control.Nmpc`); tests
    may inject fakes with the same small interfaces (see :class:`NativeKernels`, :class:`UkfEstimator`,
    :class:`NmpcController`).
    """

    def __init__(
        self,
        config: NovaConfig,
        detector: _DetectorLike,
        relative_disparity: Optional[_RelativeDisparityLike],
        settings: Optional[PipelineSettings] = None,
        *,
        kernels: Optional[Any] = None,
        estimator: Optional[Any] = None,
        controller: Optional[Any] = None,
        odometry: Optional[Any] = None,
    ) -> None:
        self.config = config
        settings = config.pipeline if settings is None else settings
        self.settings = settings
        self.detector = detector
        self.relative_disparity = relative_disparity
        ref = config.control.reference
        self.d_safe_m = ref.d_safe_m if settings.d_safe_m is None else float(settings.d_safe_m)
        self.vertical_offset_m = (
            ref.vertical_offset_m if settings.vertical_offset_m is None else float(settings.vertical_offset_m)
        )
        cam, ext = config.camera, config.extrinsics
        self.image_size = (cam.width, cam.height)
        self._R_BC = _R(np.asarray(ext.q_BC, dtype=float))
        self._t_BC = np.asarray(ext.t_BC, dtype=float)
        self.kernels = kernels if kernels is not None else NativeKernels(config)
        self.estimator = estimator if estimator is not None else UkfEstimator(config)
        self.controller = controller if controller is not None else NmpcController(config, self)
        self.odometry = odometry if odometry is not None else _default_odometry(config)
        self.world_velocity = WorldVelocityFilter(settings.world_velocity)
        self._prev_shape: Optional[Tuple[int, ...]] = None
        self._prev_t: Optional[float] = None
        self._prev_exclude: Optional[Box] = None
        self._obstacles_t: Optional[float] = None
        self._memory: List[Tuple[float, np.ndarray]] = []
        rc = config.control.reference
        self.trail = TargetTrail(rc.trail_spacing_m, rc.trail_max_age_s)
        self.goal_bearing_T: Optional[np.ndarray] = None  # the goal's bearing from the target (T), None: the LOS
        self.goal_angle_rad = 0.0  # its angle from the line of sight (rate-limited)
        self._goal_t: Optional[float] = None
        self.t_odometry_applied: Optional[float] = None  # the last frame pair the world-velocity filter took
        self._controller_takes_velocities = _accepts(getattr(self.controller, "command", None),
                                                     "obstacle_velocities_T")
        self.stale_after_s = config.estimation.ukf.stale_after_s
        self._q_TB_fc: Optional[np.ndarray] = None
        self._w_B_imu = np.zeros(3)
        self.f_B_imu: Optional[np.ndarray] = None  # latest accelerometer specific force (m/s², B)
        self.acquired = False
        self.t_acquired: Optional[float] = None
        self.t_last_update: Optional[float] = None
        self.last_box: Optional[Box] = None
        self.p_T_last_update: Optional[np.ndarray] = None
        self.obstacles_T = np.zeros((0, 3))
        self.ground_z_T: Optional[float] = None
        self.target_size_m: Optional[np.ndarray] = None  # (w, h) of the target's box at its depth (m)
        self._seed: List[np.ndarray] = []
        self._last_mode = "idle"
        self._att_hist: deque = deque(maxlen=400)  # (t, q_TB) at the IMU/attitude rate, ~1-2 s
        self.counters = {"frames": 0, "accepted": 0, "gated_out": 0, "rejected_by_ukf": 0, "no_depth": 0,
                         "misses": 0}

    # -- sources ---------------------------------------------------------------------------------------------

    def on_imu(self, sample: Any) -> None:
        """IMU sample (specific force, angular rate in B) → UKF predict (the estimator ignores samples before it
        is initialised, but keeps their time so that initialisation starts from the latest sample)."""
        self._w_B_imu = np.asarray(sample.gyro_B, dtype=float)
        self.f_B_imu = np.asarray(sample.accel_B, dtype=float)
        self.estimator.predict(sample)
        if self.acquired:
            self._att_hist.append((float(sample.t), self.estimator.state()[2]))
        # The flight controller's attitude (the UKF's is coupled to its accel-bias block, which also absorbs the
        # target's acceleration); the UKF's before the first attitude message.
        q = self._q_TB_fc if self._q_TB_fc is not None else (self.estimator.state()[2] if self.acquired else None)
        b_a, b_g = self._biases()
        self.world_velocity.predict(sample.t, sample.accel_B, sample.gyro_B,
                                    np.array([1.0, 0.0, 0.0, 0.0]) if q is None else q, b_a, b_g)

    def on_attitude(self, t: float, q_TB: Sequence[float]) -> None:
        """The flight controller's attitude estimate (T shares W's axes, so q_TB = q_WB) → UKF attitude update."""
        q = np.asarray(q_TB, dtype=float)
        self._q_TB_fc = q / np.linalg.norm(q)
        if self.acquired:
            self.estimator.update_attitude(t, self._q_TB_fc)
        else:
            self._att_hist.append((float(t), self._q_TB_fc))

    def on_frame(self, frame: Any) -> FrameReport:
        """Process one camera frame (called when it arrives; ``frame.t`` is its capture time)."""
        self.counters["frames"] += 1
        crop = self.kernels.crop() if self.acquired else self.full_frame_crop()
        report = FrameReport(t=frame.t, crop=crop, detections=[])
        dets = [d for d in self.detector.detect(frame, crop)
                if d.confidence >= self.config.perception.detector.min_confidence]
        report.detections = dets
        rel = self.relative_disparity.relative_disparity(frame) if self.relative_disparity is not None else None
        depth = self.kernels.complete_depth(frame.depth_m, rel)
        q_TB = self.attitude_at(frame.t)
        if q_TB is None:
            report.reason = "no attitude yet"
            return report
        candidates = []
        too_small = 0
        cam = self.config.camera
        wmin, hmin = self.settings.min_box_size_m
        for d in dets:
            z = self.kernels.target_depth(frame.depth_m, depth, d.box)
            if z is None:
                continue
            if d.box[2] * z / cam.fx < wmin or d.box[3] * z / cam.fy < hmin:
                continue
            if self._too_small_for_the_target(d.box, z):
                too_small += 1
                continue
            box, cut = self.complete_box(d.box, z, crop)
            candidates.append((d, z, self.measured_p_T(box, z, q_TB), cut))
        if dets and not candidates and not too_small:
            self.counters["no_depth"] += 1
        chosen = self._associate(frame.t, candidates)
        if chosen is None:
            report.reason = "no detection" if not dets else (
                ("too small for the target" if too_small else "no depth") if not candidates else "gated out")
            if dets and candidates:
                self.counters["gated_out"] += 1
            self.counters["misses"] += 1
            if self.acquired:
                self.kernels.zoom_update(None)
        else:
            d, z, p_T, cut = chosen
            report.chosen, report.depth_m, report.p_T_measured = d, z, p_T
            report.cut = cut
            if not self.acquired:
                self._seed.append(p_T)
                self._seed = self._seed[-self.settings.seed_frames:]
                report.reason = "seeding"
                if len(self._seed) >= self.settings.seed_frames and self._seed_consistent():
                    self.estimator.initialize(frame.t, p_T, q_TB)
                    self.acquired = True
                    self.t_acquired = frame.t
                    self.t_last_update = frame.t
                    self.last_box = d.box
                    self.p_T_last_update = np.array(p_T, dtype=float)
                    self.kernels.zoom_update(d.box)
                    report.accepted = True
                    report.reason = "acquired"
            else:
                ok = self.estimator.update_position(frame.t, p_T, z)
                if ok:
                    self.counters["accepted"] += 1
                    self.t_last_update = frame.t if self.t_last_update is None else max(self.t_last_update, frame.t)
                    self.last_box = d.box
                    self.p_T_last_update = np.array(self.estimator.state()[0], dtype=float)
                    self.kernels.zoom_update(d.box)
                    report.accepted = True
                    report.reason = "updated"
                else:
                    self.counters["rejected_by_ukf"] += 1
                    self.kernels.zoom_update(None)
                    report.reason = "rejected by the UKF"
        if report.accepted:
            cut = report.cut
            if not cut[3]:
                self._update_ground(report.chosen.box, report.depth_m, q_TB, report.p_T_measured)
            if not any(cut):
                b = report.chosen.box
                size = np.array([b[2] * report.depth_m / cam.fx, b[3] * report.depth_m / cam.fy])
                a = self.settings.size_alpha
                self.target_size_m = size if self.target_size_m is None else (1 - a) * self.target_size_m + a * size
        report.odometry = self._odometry_step(frame, q_TB, report.chosen.box if report.chosen is not None else None)
        if report.accepted and self.acquired:
            # The target walks or drives on the ground: its vertical speed is small, so the drone's own vertical
            # world velocity ≈ the UKF's v_T,z (a weak pseudo-measurement; it keeps the vertical bias observable
            # when no horizontal surface is in view).
            self.world_velocity.update_vertical(float(self.estimator.state()[1][2]))
        v_W = self.v_W_est
        report.v_W_est = v_W
        if self.acquired:
            p_T, v_T, q_est, _ = self.estimator.state()
            # TTC needs the closing speed on static obstacles: the drone's world velocity v_W, not the
            # target-relative v_T (≈ 0 while following). Below min_speed the selector ranks by depth; pass an exact
            # zero then, so the nearest points in the corridor always constrain the NMPC.
            v_C = self._v_C(v_W if self.settings.use_world_velocity else v_T, q_est)
            if float(np.linalg.norm(v_C)) < self.config.perception.obstacles.min_speed_mps:
                v_C = np.zeros(3)
            pts = self.kernels.obstacle_points(depth, v_C, p_T, q_est)
            if self.ground_z_T is not None and self.settings.ground_margin_m is not None and len(pts):
                pts = pts[pts[:, 2] > self.ground_z_T + self.settings.ground_margin_m]
            if self.settings.target_exclusion_m > 0 and len(pts):
                pts = pts[np.linalg.norm(pts, axis=1) >= self.settings.target_exclusion_m]
            # The points were seen at the capture time but placed around the current p_T (the UKF is ahead by the
            # latency): a static point has moved by w·latency = (v_T − v_W)·latency in T since, not by v_T·latency.
            t_now = self.world_velocity.t if self.world_velocity.t is not None else frame.t
            if len(pts) and self.settings.use_world_velocity:
                pts = pts - v_W * max(0.0, t_now - frame.t)
            report.obstacles_T = pts
            if self.settings.obstacle_memory_s > 0 and self.settings.use_world_velocity:
                pts = self._remember(pts, t_now, p_T)
            self.obstacles_T = pts
            self._obstacles_t = t_now
        return report

    @property
    def v_W_est(self) -> np.ndarray:
        """The drone's velocity relative to the static world (m/s, T axes), from the IMU and depth odometry."""
        return self.world_velocity.v.copy()

    def obstacle_velocity_T(self) -> np.ndarray:
        """Velocity in T of every static obstacle point, w = v_T − v_W (m/s)."""
        v_T = self.estimator.state()[1] if self.acquired else np.zeros(3)
        return np.asarray(v_T, dtype=float) - self.world_velocity.v

    def _odometry_step(self, frame: Any, q_TB1: np.ndarray, box: Optional[Box]) -> str:
        """Depth odometry between the pair's first frame and this one → world-velocity update. Returns its status.

        A pair spans ``odometry_window_s``: frames inside the window are skipped (status ""), and the pair's second
        frame becomes the next pair's first. The odometry keeps that frame itself (``estimate_next``); a frame with
        no usable pair only becomes the next pair's first frame (``set_last``)."""
        if self.odometry is None:
            return ""
        depth = np.asarray(frame.depth_m)
        t1 = float(frame.t)
        t0 = self._prev_t
        window = self.settings.odometry_window_s
        if t0 is not None and self._prev_shape == depth.shape and 0.0 <= t1 - t0 < window - 1e-6 \
                and not self._pair_moved_enough(t1 - t0):
            return ""  # inside the window: the pair's first frame (the odometry's last one) stays
        exclude = self._grown(box) if box is not None else None
        status = ""
        wv = self.world_velocity
        q0 = wv.relative_attitude(q_TB1, t0, t1) if t0 is not None else None
        if t0 is not None and q0 is not None and 0.0 < t1 - t0 <= wv.settings.max_pair_dt_s \
                and self._prev_shape == depth.shape:
            guess = wv.displacement_guess(t0, t1)
            res = self.odometry.estimate_next(depth, q0, q_TB1, guess, self._prev_exclude, exclude)
            status = str(res.status)
            if res.usable:
                status += "/" + wv.update_odometry(t0, t1, res.delta_p_T, res.information_T)
                if status.endswith("/applied"):
                    self.t_odometry_applied = t1
        else:
            self.odometry.set_last(depth)
        self._prev_t = t1
        self._prev_shape = depth.shape
        self._prev_exclude = exclude
        return status

    def _pair_moved_enough(self, dt: float) -> bool:
        """The pair's expected motion ‖v_W‖ dt reached odometry_max_displacement_m (after odometry_min_window_s)."""
        d = self.settings.odometry_max_displacement_m
        if d is None or dt < self.settings.odometry_min_window_s - 1e-6:
            return False
        v = self.world_velocity.v
        return math.sqrt(float(v[0]) ** 2 + float(v[1]) ** 2 + float(v[2]) ** 2) * dt >= d

    def _remember(self, pts: np.ndarray, t_now: float, p_T: np.ndarray) -> np.ndarray:
        """This frame's points plus those of the last obstacle_memory_s, each moved by w since it was seen (static
        in the world), the nearest max_obstacles to the drone first: a post that left the corridor once the drone
        started to sidestep it still constrains the NMPC until it is behind."""
        w = self.obstacle_velocity_T()
        if float(np.linalg.norm(self.v_W_est)) > self.settings.obstacle_memory_max_speed_mps:
            self._memory = []
            return pts
        keep = []
        for t_seen, old in self._memory:
            if t_now - t_seen <= self.settings.obstacle_memory_s and len(old):
                keep.append((t_seen, old))
        self._memory = keep
        if len(pts):
            self._memory.append((t_now, pts.copy()))
        if not self._memory:
            return pts
        allp = np.concatenate([old + w * (t_now - t_seen) for t_seen, old in self._memory])
        k = int(getattr(self.controller, "max_obstacles", 10) or 10)
        d = np.linalg.norm(allp - np.asarray(p_T, dtype=float), axis=1)
        # Drop points behind the drone's motion over the ground (passed) and far ones; nearest first.
        order = np.argsort(d, kind="stable")[:k]
        return allp[order]

    def _grown(self, box: Box) -> Box:
        g = 1.0 + 2.0 * self.settings.odometry_exclude_margin
        return (float(box[0]), float(box[1]), float(box[2]) * g, float(box[3]) * g)

    def _biases(self) -> Tuple[Optional[np.ndarray], Optional[np.ndarray]]:
        """(None, gyro bias): the UKF's accelerometer-bias block also absorbs the target's unknown acceleration
        (relative measurements cannot separate them, docs/estimation.md), so it is not a bias for v_W."""
        if self.acquired and hasattr(self.estimator, "biases"):
            return None, self.estimator.biases()[1]
        return None, None

    # -- sink ------------------------------------------------------------------------------------------------

    def control(self, t: float) -> Command:
        """The command for the control tick at time t (s)."""
        if not self.acquired:
            return Command(t, 0.0, 0.0, np.zeros(3), armed=False, mode="idle")
        p_T, v_T, q_TB, w_B = self.estimator.state()
        recent = self.last_box is not None and self.t_last_update is not None and t - self.t_last_update < 0.2
        if self.config.control.reference.goal == "trail":
            # Every tick (also while holding): the trail integrates v_W; it takes a point only on a fresh
            # measurement.
            self.trail.update(t, p_T, self.v_W_est, locked=recent)
        if self.is_stale(t):
            return self._hold(t, v_T, q_TB, "hold")
        if self._last_mode != "track" and hasattr(self.controller, "restart"):
            self.controller.restart(t)
        self._last_mode = "track"
        # ψ̄ = ψ − atan((x − cx)/fx) needs the pixel column of a recent box; otherwise line-of-sight yaw.
        pixel_x = float(self.last_box[0]) if recent else None
        self.goal_bearing_T = self._goal_bearing(t, p_T)
        obstacles = self.obstacles_T
        w = self.obstacle_velocity_T() if self.settings.use_world_velocity else np.zeros(3)
        if len(obstacles) and self._obstacles_t is not None and self.settings.use_world_velocity:
            obstacles = obstacles + w * (t - self._obstacles_t)  # static points move at w in T
        if self._controller_takes_velocities:
            out = self.controller.command(t, p_T, v_T, q_TB, w_B, pixel_x, obstacles,
                                          obstacle_velocities_T=np.tile(w, (len(obstacles), 1)))
        else:
            out = self.controller.command(t, p_T, v_T, q_TB, w_B, pixel_x, obstacles)
        status = str(out.get("status", ""))
        if status not in ("success", "fake", ""):
            # The NMPC returned its fallback (level hover thrust, zero rates): hold level instead, so that a
            # tilted vehicle is brought back rather than kept at its tilt.
            cmd = self._hold(t, v_T, q_TB, "fallback")
            cmd.nmpc_status = status
            if hasattr(self.controller, "note_command"):
                self.controller.note_command(cmd.thrust_N)
            self._last_mode = "track"
            return cmd
        return Command(t, out["thrust_N"], out["thrust_normalized"], np.asarray(out["body_rates"], dtype=float),
                       armed=True, mode="track", nmpc_status=status, solve_us=float(out.get("solve_us", 0.0)))

    def _goal_bearing(self, t: float, p_T: np.ndarray) -> Optional[np.ndarray]:
        """The goal's horizontal bearing from the target (unit, T) with ``control.reference.goal = "trail"``: the
        line of sight turned by an angle that follows, at most ``trail_turn_rate_deg_s``, the angle to where the
        target's trail leaves the d_safe circle (clamped to ``trail_max_angle_deg``), or 0 while the trail is
        shorter than d_safe, the depth odometry has not corrected v_W for ``trail_max_odometry_age_s``, or the
        world-velocity filter's horizontal std exceeds ``trail_max_velocity_std_mps`` (the trail is then dead
        reckoning on the IMU alone). None (the line of sight) for the seed's goal."""
        rc = self.config.control.reference
        if rc.goal != "trail" or not self.settings.use_world_velocity or math.hypot(p_T[0], p_T[1]) < 1e-6:
            return None
        los = math.atan2(p_T[1], p_T[0])
        want = 0.0
        b = self.trail.bearing(self.d_safe_m)
        fresh = self.t_odometry_applied is not None and t - self.t_odometry_applied <= rc.trail_max_odometry_age_s \
            and self.world_velocity.horizontal_std() <= rc.trail_max_velocity_std_mps
        if b is not None and fresh:
            lim = math.radians(rc.trail_max_angle_deg)
            want = min(max(math.remainder(math.atan2(b[1], b[0]) - los, 2 * math.pi), -lim), lim)
        dt = 0.0 if self._goal_t is None else max(0.0, t - self._goal_t)
        step = math.radians(rc.trail_turn_rate_deg_s) * dt
        self.goal_angle_rad = min(max(want, self.goal_angle_rad - step), self.goal_angle_rad + step)
        self._goal_t = t
        return np.array([math.cos(los + self.goal_angle_rad), math.sin(los + self.goal_angle_rad)])

    def _hold(self, t: float, v_T: np.ndarray, q_TB: np.ndarray, mode: str) -> Command:
        """Level attitude, hover thrust with vertical-speed damping; yaw toward the target's bearing at the last
        accepted measurement (ψ = atan2(−p_y, −p_x) of that p_T), not the UKF's prediction, which drifts without
        vision (its velocity is unobserved then)."""
        veh = self.config.control.vehicle
        hover_N = veh.mass_kg * GRAVITY_MPS2
        max_N = 4 * veh.k_tau * veh.u_max ** 2
        q = q_TB if self._q_TB_fc is None else self._q_TB_fc
        tilt_cos = max(0.5, _R(q)[2, 2])
        thrust = veh.mass_kg * (GRAVITY_MPS2 - self.settings.hold_vz_gain * v_T[2]) / tilt_cos
        # Without vision the UKF's vertical velocity is unobserved and drifts (up to tens of m/s in long losses):
        # the damping may change the thrust by at most ±hold_thrust_band of hover, never drive a runaway climb.
        band = self.settings.hold_thrust_band
        thrust = float(np.clip(thrust, (1 - band) * hover_N / tilt_cos, (1 + band) * hover_N / tilt_cos))
        thrust = float(np.clip(thrust, 0.2 * hover_N, max_N))
        # Level attitude: rates = k · rotation vector (in B) from q to the yaw-only q_des (yaw toward the last
        # accepted bearing in "hold", rate-limited through the clipped yaw error; the current yaw otherwise).
        psi = _yaw(q)
        p = self.p_T_last_update
        if self.settings.hold_yaw_to_last_bearing and mode == "hold" and p is not None and math.hypot(p[0], p[1]) > 0.5:
            k = self.settings.hold_attitude_gain
            err = math.remainder(math.atan2(-p[1], -p[0]) - psi, 2 * math.pi)
            psi += float(np.clip(err, -self.settings.hold_max_yaw_rate / k, self.settings.hold_max_yaw_rate / k))
        q_des = np.array([math.cos(psi / 2), 0.0, 0.0, math.sin(psi / 2)])
        rates = self.settings.hold_attitude_gain * _rotvec_between(q, q_des)
        self._last_mode = mode
        return Command(t, thrust, thrust / max_N, rates, armed=True, mode=mode)

    # -- helpers ---------------------------------------------------------------------------------------------

    def full_frame_crop(self) -> Crop:
        return (0, 0, self.image_size[0], self.image_size[1])

    def attitude_at(self, t: float) -> Optional[np.ndarray]:
        """q_TB at time t (the frame's capture time): the latest stored attitude not after t, so the
        back-projection uses the attitude the camera had, not the one after the perception latency."""
        best = None
        for ts, q in reversed(self._att_hist):
            best = q
            if ts <= t + 1e-9:
                break
        if best is None:
            best = self.estimator.state()[2] if self.acquired else self._q_TB_fc
        return best

    def is_stale(self, t: float) -> bool:
        return self.t_last_update is None or (t - self.t_last_update) > self.stale_after_s

    def locked(self, t: float) -> bool:
        """Acquired and fresh: the NMPC is following the target."""
        return self.acquired and not self.is_stale(t)

    def measured_p_T(self, box: Box, depth_m: float, q_TB: np.ndarray) -> np.ndarray:
        """Robot position in T from the box centre + depth: p_C → p_B = R_BC p_C + t_BC → p_T = −R_TB p_B."""
        cam = self.config.camera
        x, y = box[0], box[1]
        p_C = np.array([(x - cam.cx) * depth_m / cam.fx, (y - cam.cy) * depth_m / cam.fy, depth_m])
        p_B = self._R_BC @ p_C + self._t_BC
        return -(_R(q_TB) @ p_B)

    def complete_box(self, box: Box, depth_m: float, crop: Crop) -> Tuple[Box, Tuple[bool, bool, bool, bool]]:
        """The box with a side cut by the crop's border restored from the target's metric size.

        A detector only sees the crop, so a target that leaves it (the camera pitches down to accelerate, and a
        tall target near the drone goes out at the top) comes back as a box clipped to the border, whose centre is
        biased toward the inside: back-projected, the drone seems higher (or further aside) than it is, and the
        loop follows the bias (urban-maze seed 1: a descent into the ground). Along an axis with one side cut, the
        box keeps its uncut side and takes the extent max(detected, size · f / z) from
        :attr:`target_size_m`; with both sides cut, or before any uncut box was seen, the centre is kept as is.
        Returns (box, cut flags (left, top, right, bottom))."""
        cx, cy, w, h = (float(c) for c in box)
        x0, y0, cw, ch = (float(c) for c in crop)
        px, frac = self.settings.truncation_tol
        l, r = cx - w / 2, cx + w / 2
        t, b = cy - h / 2, cy + h / 2
        cut = (l <= x0 + px + frac * w, t <= y0 + px + frac * h, r >= x0 + cw - px - frac * w,
               b >= y0 + ch - px - frac * h)
        if not any(cut) or self.target_size_m is None or not depth_m > 0:
            return (cx, cy, w, h), cut
        cam = self.config.camera
        want_w = max(w, float(self.target_size_m[0]) * cam.fx / depth_m)
        want_h = max(h, float(self.target_size_m[1]) * cam.fy / depth_m)
        if cut[0] != cut[2]:
            cx, w = (r - want_w / 2, want_w) if cut[0] else (l + want_w / 2, want_w)
        if cut[1] != cut[3]:
            cy, h = (b - want_h / 2, want_h) if cut[1] else (t + want_h / 2, want_h)
        return (cx, cy, w, h), cut

    def _update_ground(self, box: Box, depth_m: float, q_TB: np.ndarray, p_T: np.ndarray) -> None:
        """Ground height in T from the bottom edge of the target's box (the target stands on the ground):
        the bottom-centre pixel back-projected at the target depth, averaged over frames (α = 0.2)."""
        cam = self.config.camera
        x, y = box[0], box[1] + box[3] / 2
        p_C = np.array([(x - cam.cx) * depth_m / cam.fx, (y - cam.cy) * depth_m / cam.fy, depth_m])
        z = float(p_T[2] + (_R(q_TB) @ (self._R_BC @ p_C + self._t_BC))[2])
        self.ground_z_T = z if self.ground_z_T is None else 0.8 * self.ground_z_T + 0.2 * z

    def predicted_pixel(self) -> Optional[Tuple[float, float, float]]:
        """Predicted (x, y, z) of the target in the image from the estimate; None if behind the camera."""
        if not self.acquired:
            return None
        p_T, _, q_TB, _ = self.estimator.state()
        p_B = -(_R(q_TB).T @ p_T)
        p_C = self._R_BC.T @ (p_B - self._t_BC)
        if p_C[2] <= 0.1:
            return None
        cam = self.config.camera
        return (cam.fx * p_C[0] / p_C[2] + cam.cx, cam.fy * p_C[1] / p_C[2] + cam.cy, float(p_C[2]))

    def _v_C(self, v_T: np.ndarray, q_TB: np.ndarray) -> np.ndarray:
        return self._R_BC.T @ (_R(q_TB).T @ v_T)

    def _gate_m(self, t: float) -> float:
        s = self.settings
        age = 0.0 if self.t_last_update is None else max(0.0, t - self.t_last_update)
        return min(s.gate_max_m, s.gate_m + s.gate_growth_mps * age)

    def _too_small_for_the_target(self, box: Box, z: float) -> bool:
        """While tracking: both the box's metric width and height are below size_consistency_ratio × the target's
        tracked size (a decoy's sliver beside the target, whose depth came from the target's own pixels)."""
        r = self.settings.size_consistency_ratio
        if r is None or not self.acquired or self.target_size_m is None:
            return False
        cam = self.config.camera
        return (box[2] * z / cam.fx < r * float(self.target_size_m[0])
                and box[3] * z / cam.fy < r * float(self.target_size_m[1]))

    def _associate(self, t: float, candidates: list):
        """Seeding: the most confident detection. Tracking: the nearest to the prediction inside the 3-D gate,
        so a decoy (same label, same look) elsewhere in the image never takes over the identity."""
        if not candidates:
            return None
        if not self.acquired:
            return max(candidates, key=lambda c: c[0].confidence)
        # Once stale, the UKF's prediction has integrated an unobserved velocity for > stale_after_s and drifts
        # (metres per second); the last accepted relative position is the better reference to re-acquire around.
        p_pred = self.estimator.state()[0]
        gate = self._gate_m(t)
        if self.is_stale(t) and self.p_T_last_update is not None:
            p_pred = self.p_T_last_update
            gate = self.settings.gate_stale_m
        best, best_d = None, math.inf
        for c in candidates:
            dist = float(np.linalg.norm(c[2] - p_pred))
            if dist < gate and dist < best_d:
                best, best_d = c, dist
        return best

    def _seed_consistent(self) -> bool:
        s = self._seed
        return all(np.linalg.norm(s[i] - s[i - 1]) < self.settings.seed_consistency_m for i in range(1, len(s)))


def _rotvec_between(q: np.ndarray, q_des: np.ndarray) -> np.ndarray:
    """Rotation vector (in B) of q⁻¹ ⊗ q_des, shortest way round (handles q ≡ −q)."""
    qc = np.array([q[0], -q[1], -q[2], -q[3]])
    e = _quat_mul(qc, q_des)
    if e[0] < 0:
        e = -e
    s = np.linalg.norm(e[1:])
    if s < 1e-12:
        return np.zeros(3)
    return 2.0 * math.atan2(s, e[0]) * e[1:] / s


# --------------------------------------------------------------------------------------------------------------
# Adapters to the native modules. They hold the module-specific calls so the loop above reads as the seed does.


class NativeKernels:
    """The perception kernels of :mod:`nova._core.perception` plus the adaptive zoom state machine."""

    def __init__(self, config: NovaConfig) -> None:
        from nova._core import geometry as G  # noqa: N812
        from nova._core import perception as P  # noqa: N812

        pc, cam, ext = config.perception, config.camera, config.extrinsics
        h, ob = pc.histogram, pc.obstacles
        self._hist = P.HistogramDepthEstimator(
            P.HistogramSettings(bin_m=h.bin_m, min_depth_m=h.min_depth_m, max_depth_m=h.max_depth_m,
                                estimate=h.estimate))
        # The completed depth is clamped to the camera's range: the clamped far value would pile every background
        # pixel into one bin and win the mode, so the histogram on completed depth stops just short of it.
        self._hist_completed = P.HistogramDepthEstimator(
            P.HistogramSettings(bin_m=h.bin_m, min_depth_m=h.min_depth_m,
                                max_depth_m=min(h.max_depth_m, cam.depth_max_m) - 1e-3, estimate=h.estimate))
        self.min_stereo_fraction = 0.2
        self._completion = depth_completion_from_config(pc, cam)
        K = G.PinholeIntrinsics(fx=cam.fx, fy=cam.fy, cx=cam.cx, cy=cam.cy, width=cam.width, height=cam.height)
        E = G.CameraExtrinsics(q_BC=ext.q_BC, t_BC=ext.t_BC)
        self._selector = P.CollisionPointSelector(
            K, E, P.CollisionSettings(grid_cols=ob.grid_cols, grid_rows=ob.grid_rows, k=ob.k,
                                      robot_qx_m=ob.robot_qx_m, robot_qy_m=ob.robot_qy_m, corridor=ob.corridor,
                                      min_speed_mps=ob.min_speed_mps, min_depth_m=cam.depth_min_m,
                                      max_depth_m=cam.depth_max_m))
        self._zoom = _make_zoom(config)
        self._out: Optional[np.ndarray] = None
        self.last_fit: Any = None

    def crop(self) -> Crop:
        return tuple(int(c) for c in self._zoom.window())  # type: ignore[return-value]

    def zoom_update(self, box: Optional[Box]) -> None:
        if box is None and self._zoom.full_frame:
            # Already searching the full frame: keep it there without counting misses (grow_factor ** misses
            # overflows after ~1750 consecutive misses).
            self._zoom.reset()
            return
        self._zoom.update(box)

    def complete_depth(self, depth_m: np.ndarray, rel: Optional[np.ndarray]) -> np.ndarray:
        if rel is None:
            return depth_m
        if self._out is None or self._out.shape != depth_m.shape:
            self._out = np.empty(depth_m.shape, dtype=np.float32)
        out, self.last_fit = self._completion.complete(depth_m, rel, out=self._out)
        return out

    def target_depth(self, stereo_m: np.ndarray, completed_m: np.ndarray, box: Box) -> Optional[float]:
        """Histogram-mode depth in the box: on the stereo depth when ≥ 20 % of the box has valid stereo (metric,
        unbiased), else on the completed depth (holes, low texture, beyond the stereo range)."""
        est = self._hist.estimate(stereo_m, box)
        area = max(1.0, float(box[2]) * float(box[3]))
        if est.valid and est.n_valid >= max(30.0, self.min_stereo_fraction * area):
            return float(est.depth_m)
        if completed_m is stereo_m:
            return float(est.depth_m) if est.valid else None
        est = self._hist_completed.estimate(completed_m, box)
        return float(est.depth_m) if est.valid else None

    def obstacle_points(self, depth_m: np.ndarray, v_C: np.ndarray, p_T: np.ndarray, q_TB: np.ndarray) -> np.ndarray:
        pts = self._selector.select(depth_m, v_C, q_TB, p_T)
        return np.asarray(pts.points_T, dtype=float).reshape(-1, 3)


class NativeOdometry:
    """:class:`nova._core.estimation.DepthOdometry` for the configured camera."""

    def __init__(self, config: NovaConfig, settings: Any = None) -> None:
        from nova._core import estimation as E  # noqa: N812
        from nova._core import geometry as G  # noqa: N812

        cam, ext = config.camera, config.extrinsics
        K = G.PinholeIntrinsics(fx=cam.fx, fy=cam.fy, cx=cam.cx, cy=cam.cy, width=cam.width, height=cam.height)
        X = G.CameraExtrinsics(q_BC=ext.q_BC, t_BC=ext.t_BC)
        if settings is None:
            # 8-px blocks: 4800 samples, stereo noise / 8; they also coincide with the simulator's fast-mode ray
            # grid (one ray per 8 × 8 block, nearest-upsampled), whose image-fixed staircase biased 4-px blocks
            # toward "no lateral motion" (docs/estimation.md).
            settings = E.DepthOdometrySettings(stride_px=8, min_depth_m=max(cam.depth_min_m, 0.3),
                                               max_depth_m=min(12.0, cam.depth_max_m))
        self._odo = E.DepthOdometry(K, X, settings)

    def estimate_next(self, depth1: np.ndarray, q_TB0: np.ndarray, q_TB1: np.ndarray, guess: np.ndarray,
                      exclude0: Optional[Box], exclude1: Optional[Box]) -> Any:
        """Frame 0 = the previous call's (or set_last's) depth."""
        return self._odo.estimate_next(depth1, q_TB0, q_TB1, guess, exclude0, exclude1)

    def set_last(self, depth: np.ndarray) -> None:
        self._odo.set_last(depth)


def _default_odometry(config: NovaConfig) -> Optional[Any]:
    try:
        return NativeOdometry(config)
    except ImportError:  # the pure-Python fakes run without the native module: IMU-only world velocity
        return None


def _accepts(fn: Any, name: str) -> bool:
    import inspect

    if fn is None:
        return False
    try:
        return name in inspect.signature(fn).parameters
    except (TypeError, ValueError):
        return False


def _make_zoom(config: NovaConfig) -> Any:
    from nova.perception import AdaptiveZoom

    return AdaptiveZoom.from_config(config.perception, config.camera)


class UkfEstimator:
    """:class:`nova._core.estimation.Ukf` behind the pipeline's estimator interface."""

    def __init__(self, config: NovaConfig) -> None:
        from nova.estimation import Ukf, UkfStatus, settings_from_config

        self._ukf = Ukf(settings_from_config(config))
        self._ok = (UkfStatus.applied, UkfStatus.reinitialized)
        self._t_imu: Optional[float] = None
        self.last_status: Any = None

    @property
    def ukf(self) -> Any:
        return self._ukf

    def initialize(self, t: float, p_T: np.ndarray, q_TB: np.ndarray) -> None:
        # Start at the latest IMU time so the following IMU samples predict forward from there.
        t0 = t if self._t_imu is None else max(t, self._t_imu)
        self._ukf.initialize(t0, p_T, q_TB=q_TB)

    def predict(self, sample: Any) -> None:
        self._t_imu = float(sample.t)
        if self._ukf.initialized:
            self.last_status = self._ukf.predict(sample.t, sample.accel_B, sample.gyro_B)

    def update_attitude(self, t: float, q_TB: np.ndarray) -> None:
        if self._ukf.initialized:
            self._ukf.update_attitude(t, q_TB)

    def update_position(self, t: float, p_T: np.ndarray, depth_m: float) -> bool:
        self.last_status = self._ukf.update_position(t, p_T, range=float(depth_m))
        return self.last_status in self._ok

    def state(self) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        f = self._ukf
        return f.p_T, f.v_T, f.q_TB, f.omega_B

    def biases(self) -> Tuple[np.ndarray, np.ndarray]:
        """(accelerometer bias, gyroscope bias) in B."""
        return self._ukf.accel_bias, self._ukf.gyro_bias


class NmpcController:
    """:class:`nova._core.control.Nmpc` + the reference generator behind the pipeline's controller interface.

    The reference ramp restarts (t_since_start = 0) whenever tracking (re)starts. With
    ``control.reference.disturbance_feedforward`` a :class:`nova.control.DisturbanceObserver` estimates the
    relative acceleration the NMPC's model lacks (target acceleration, drag, wind, mass error) and the reference
    feeds it forward over the horizon; :func:`nova.control.fov_extra_height` raises the goal when the tilt that
    acceleration needs would put the target above the camera's view (docs/control.md). Both restart with tracking.
    """

    def __init__(self, config: NovaConfig, pipeline: "Pipeline") -> None:
        from nova.control import DisturbanceObserver, ReferenceGenerator, ReferenceSettings, nmpc_from_config, \
            reference_settings_from_config

        self._nmpc = nmpc_from_config(config)
        r = reference_settings_from_config(config)
        self._ref = ReferenceGenerator(ReferenceSettings(
            d_safe=pipeline.d_safe_m, ramp_s=r.ramp_s, vertical_offset=pipeline.vertical_offset_m, fx=r.fx, cx=r.cx,
            horizon=r.horizon, dt=r.dt))
        rc = config.control.reference
        self._rc = rc
        self._d_safe_m = pipeline.d_safe_m
        self._vertical_offset_m = pipeline.vertical_offset_m
        self._optical_axis_B = pipeline._R_BC[:, 2].copy()
        self._pipeline = pipeline
        self._observer = DisturbanceObserver(config.control.vehicle.mass_kg, rc.disturbance_bandwidth_rad_s,
                                             rc.disturbance_max_mps2, rc.disturbance_imu_bandwidth_rad_s) \
            if rc.disturbance_feedforward != "off" or rc.fov_max_extra_height_m > 0 else None
        self.max_obstacles = int(config.control.nmpc.max_obstacles)
        self._orbit_weight = float(config.control.nmpc.Q_orbit)
        self._can_set_orbit = hasattr(self._nmpc, "set_orbit_weight")
        self.takes_velocities = "obstacle_velocities_T" in (self._nmpc.solve.__doc__ or "")
        """Whether this build's Nmpc.solve takes obstacle_velocities_T (the moving-point CBF)."""
        self._rate_lead_nodes = config.control.rate_command_lead_s / config.control.nmpc.dt
        self._feedforward_max_age_s = 0.1  # feed the disturbance forward only on a fresh estimate (3 frames)
        self._t_start: Optional[float] = None
        self._t_last: Optional[float] = None
        self.extra_height_m = 0.0
        self.a_dist_T = np.zeros(3)
        self.last_result: Any = None
        self._has_floor = hasattr(self._nmpc, "set_floor") and rc.floor_clearance_m > 0
        self._height_max_m = -math.inf  # highest estimated height above the ground since tracking (re)started
        self.floor_z_T = -math.inf

    @property
    def nmpc(self) -> Any:
        return self._nmpc

    def restart(self, t: float) -> None:
        self._t_start = t
        self._t_last = None
        self.extra_height_m = 0.0
        self._height_max_m = -math.inf
        self.floor_z_T = -math.inf
        self.a_dist_T = np.zeros(3)
        if self._observer is not None:
            self._observer.reset()

    def note_command(self, thrust_N: float) -> None:
        """The thrust actually sent this tick when the pipeline overrides the NMPC (its fallback hold)."""
        if self._observer is not None:
            self._observer.set_thrust(thrust_N)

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

    def _update_floor(self, p_T: np.ndarray, dt: float) -> None:
        """The NMPC's floor in T: the ground under the target (the pipeline's estimate from the box's bottom
        edge) + floor_clearance_m, but never above the highest height (above that ground) reached since tracking
        (re)started minus 0.1 m, so a take-off from the ground is not a violation; it rises by at most
        floor_rise_mps · dt per tick (a jump of the ground estimate must not become a sudden climb) and falls at
        once."""
        ground = getattr(self._pipeline, "ground_z_T", None)
        if not self._has_floor or ground is None:
            return
        h = float(p_T[2]) - float(ground)
        self._height_max_m = max(self._height_max_m, h)
        want = float(ground) + min(self._rc.floor_clearance_m, self._height_max_m - 0.1)
        if math.isfinite(self.floor_z_T):
            want = min(want, self.floor_z_T + self._rc.floor_rise_mps * dt)
        self.floor_z_T = want
        self._nmpc.set_floor(self.floor_z_T)

    def command(self, t: float, p_T: np.ndarray, v_T: np.ndarray, q_TB: np.ndarray, w_B: np.ndarray,
                pixel_x: Optional[float], obstacles_T: np.ndarray,
                obstacle_velocities_T: Optional[np.ndarray] = None) -> dict:
        """One NMPC step. obstacle_velocities_T (K, 3): each point's velocity in T (passed on when the NMPC takes
        them; otherwise the points are held static over the horizon)."""
        from nova.control import fov_extra_height

        if self._t_start is None:
            self._t_start = t
        rc = self._rc
        d_hat = np.zeros(3)
        if self._observer is not None:
            d_hat = self._observer.update(t, v_T, q_TB, getattr(self._pipeline, "f_B_imu", None)).copy()
        mode = rc.disturbance_feedforward
        self.a_dist_T = np.zeros(3)
        t_upd = getattr(self._pipeline, "t_last_update", None)
        if t_upd is None or t - t_upd > self._feedforward_max_age_s:
            # Coasting without measurements, v_T is the UKF's prediction and the observer's target part is not
            # information (rendered urban-maze: it ran to 43 m/s² a few frames after the detector lost the target).
            mode = "off"
        if mode == "all":
            self.a_dist_T = d_hat
        elif mode == "drone":
            self.a_dist_T = self._observer.d_drone_clipped()
        elif mode == "closing":
            # Only the target's part that pushes the drone toward it (braking, turning toward the drone), along the
            # horizontal line of sight: its lag then errs on the side of a larger distance.
            r = math.hypot(p_T[0], p_T[1])
            if r > 1e-6:
                u = -np.array([p_T[0], p_T[1], 0.0]) / r
                # bounded like the observer's other outputs: a glitch in the target part (seen: 43 m/s² while the
                # estimate coasted without measurements) must not become a 19 rad/s roll command
                push = min(max(0.0, float(self._observer.d_target @ u)), self._observer.max_mps2)
                self.a_dist_T = push * u
        dt = 0.0 if self._t_last is None else max(0.0, t - self._t_last)
        if rc.fov_max_extra_height_m > 0:
            want = fov_extra_height(p_T, d_hat, self._optical_axis_B, self._vertical_offset_m,
                                    self._d_safe_m, rc.fov_margin_deg, rc.fov_max_extra_height_m)
            step = rc.fov_climb_rate_mps * dt
            self.extra_height_m = float(np.clip(want, self.extra_height_m - step, self.extra_height_m + step))
        self._t_last = t
        self._update_floor(p_T, dt)
        bearing = getattr(self._pipeline, "goal_bearing_T", None)
        if self._can_set_orbit:
            # The orbit cost fights a goal that moves the drone across the line of sight: faded out with its angle.
            angle = abs(float(getattr(self._pipeline, "goal_angle_rad", 0.0))) if bearing is not None else 0.0
            q_orbit = self._orbit_weight * max(0.0, 1.0 - angle / math.radians(rc.trail_orbit_fade_deg))
            if q_orbit != self._nmpc.orbit_weight:
                self._nmpc.set_orbit_weight(q_orbit)
        ref = self._ref.generate(p_T, q_TB, t - self._t_start, pixel_x=pixel_x, a_dist_T=self.a_dist_T,
                                 extra_height=self.extra_height_m, goal_direction=bearing)
        x0 = np.concatenate([p_T, v_T, q_TB, w_B])
        obs = obstacles_T[: self.max_obstacles] if len(obstacles_T) and self.max_obstacles > 0 else None
        if obs is not None and obstacle_velocities_T is not None and self.takes_velocities:
            res = self._nmpc.solve(x0, ref, obs, obstacle_velocities_T=np.asarray(obstacle_velocities_T,
                                                                                 dtype=float)[: len(obs)])
        else:
            res = self._nmpc.solve(x0, ref, obs)
        self.last_result = res
        if self._observer is not None:
            self._observer.set_thrust(float(res.thrust_N))
        return {"thrust_N": float(res.thrust_N), "thrust_normalized": float(res.thrust_normalized),
                "body_rates": self._rates_ahead(res, w_B), "status": res.status,
                "solve_us": float(res.solve_time_us), "max_slack": float(res.max_slack)}
