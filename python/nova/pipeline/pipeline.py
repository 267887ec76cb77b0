"""The onboard loop, wired from its stages; shared verbatim by the simulator (``nova sim``) and the onboard runtime
(``nova run``).

* camera frame → zoom crop → detector (on the crop) → depth completion → histogram depth in each box →
  association (back-projection C → B → T at the frame's *capture* time) → estimate (UKF position update; the UKF
  re-propagates over the perception latency) → depth odometry → obstacle points;
* IMU sample → UKF predict, world-velocity predict; flight-controller attitude → UKF attitude update;
* control tick → goal bearing → NMPC with the obstacle points moved to the tick → command (or the hold).
"""

from __future__ import annotations

import logging
from dataclasses import replace
from typing import Any, Optional, Sequence, Tuple

import numpy as np

from nova.config import NovaConfig, PipelineConfig
from nova.control import ControlInput, NmpcController
from nova.estimation.world_velocity import WorldVelocityFilter
from nova.pipeline.ground_plane import GroundPlaneTilt
from nova.pipeline.association import Association, AssociationResult, occlusion_aware_ranges
from nova.pipeline.attitude import AttitudeHistory
from nova.pipeline.camera import CameraGeometry
from nova.pipeline.ground import GroundEstimate
from nova.pipeline.hold import Hold
from nova.pipeline.messages import Box, Command, FramePerception, FrameReport, PlannedPath
from nova.pipeline.native import NativeKernels, UkfEstimator, default_odometry
from nova.pipeline.obstacles import Obstacles
from nova.pipeline.odometry_schedule import DepthOdometry, OdometrySchedule
from nova.pipeline.ports import Controller, Detector, Estimator, Kernels, RelativeDisparity
from nova.pipeline.track import Track
from nova.pipeline.trail_goal import TrailGoal

_log = logging.getLogger(__name__)

__all__ = ["Pipeline", "PipelineSettings"]

PipelineSettings = PipelineConfig
"""The pipeline's orchestration settings: the typed configuration section ``pipeline`` (nova.config.pipeline);
``Pipeline`` uses ``config.pipeline`` unless given its own."""

_NO_POINTS = np.zeros((0, 3))


class Pipeline:
    """The onboard loop. Feed it :meth:`on_imu`, :meth:`on_attitude`, :meth:`on_frame` (or its two parts,
    :meth:`perceive` without the runtime's lock and :meth:`integrate` with it); ask :meth:`control`.

    ``kernels``, ``estimator``, ``controller`` and ``odometry`` default to NOVA's native implementations
    (:class:`~nova.pipeline.native.NativeKernels`, :class:`~nova.pipeline.native.UkfEstimator`,
    :class:`nova.control.NmpcController`, :class:`~nova.pipeline.native.NativeOdometry`); tests may inject fakes
    with the interfaces of :mod:`nova.pipeline.ports`.

    ``prompt_detector`` runs the prompt (:mod:`nova.pipeline.prompt`: the frames before the acquisition and the
    re-prompts, on the whole frame); None: the one ``perception.prompt`` names
    (:func:`nova.detection.factory.prompt_detector`), which is ``detector`` itself unless a separate whole-frame model
    is configured.
    """

    def __init__(self, config: NovaConfig, detector: Detector, relative_disparity: Optional[RelativeDisparity],
                 settings: Optional[PipelineSettings] = None, *, kernels: Optional[Kernels] = None,
                 estimator: Optional[Estimator] = None, controller: Optional[Controller] = None,
                 odometry: Optional[DepthOdometry] = None, prompt_detector: Optional[Detector] = None) -> None:
        self.config = config
        self.settings = settings = config.pipeline if settings is None else settings
        self.detector, self.relative_disparity = detector, relative_disparity
        if prompt_detector is None:
            from nova.detection.factory import prompt_detector as configured_prompt_detector

            prompt_detector = configured_prompt_detector(config)
        self.prompt_detector: Optional[Detector] = prompt_detector
        """The whole-frame detector of the prompt, or None: ``detector`` on the whole frame."""
        ref = config.control.reference
        self.d_safe_m = ref.d_safe_m if settings.d_safe_m is None else float(settings.d_safe_m)
        self.vertical_offset_m = ref.vertical_offset_m if settings.vertical_offset_m is None \
            else float(settings.vertical_offset_m)
        self.camera = CameraGeometry(config)
        self.kernels = kernels if kernels is not None else NativeKernels(config)
        self.estimator = estimator if estimator is not None else UkfEstimator(config)
        self.controller = controller if controller is not None else NmpcController(
            config, d_safe_m=self.d_safe_m, vertical_offset_m=self.vertical_offset_m,
            optical_axis_B=self.camera.optical_axis_B)
        self.odometry = odometry if odometry is not None else default_odometry(config)
        self.odometry_schedule = OdometrySchedule(settings, self.odometry)
        self.world_velocity = WorldVelocityFilter(settings.world_velocity)
        self.ground_plane = GroundPlaneTilt(self.camera, settings.world_velocity) \
            if settings.world_velocity.ground_plane else None
        self.attitude = AttitudeHistory()
        self.track = Track(config.estimation.ukf.stale_after_s)
        self.association = Association(settings, self.camera, config.perception.prompt)
        self.ground = GroundEstimate(self.camera)
        oc = config.perception.obstacles
        self.obstacles = Obstacles(settings, self.camera, oc.min_speed_mps, config.control.nmpc.max_obstacles,
                                   plan_radius_m=config.control.nmpc.cbf_radius_m + oc.plan_margin_m
                                   if oc.corridor == "plan" else None, ttc_points=oc.k,
                                   cbf_radius_m=config.control.nmpc.cbf_radius_m)
        self.goal = TrailGoal(ref, self.d_safe_m, settings.use_world_velocity)
        self.hold = Hold(settings, config.control.vehicle)
        self.f_B_imu: Optional[np.ndarray] = None  # latest accelerometer specific force (m/s², B)
        self.t_f_B_imu: Optional[float] = None  # its sample's time (s)
        self._last_mode = "idle"
        self.counters = {"frames": 0, "accepted": 0, "gated_out": 0, "rejected_by_ukf": 0, "no_depth": 0,
                         "misses": 0, "detector_errors": 0, "depth_network_errors": 0, "reprompts": 0}

    # -- sources ---------------------------------------------------------------------------------------------

    def on_imu(self, sample: Any) -> None:
        """IMU sample (specific force, angular rate in B) → UKF predict (the estimator ignores samples before it
        is initialised, but keeps their time so that initialisation starts from the latest sample) → the
        world-velocity filter, with the flight controller's attitude (the UKF's is coupled to its accel-bias
        block, which also absorbs the target's acceleration; the UKF's before the first attitude message)."""
        self.f_B_imu = np.asarray(sample.accel_B, dtype=float)
        self.t_f_B_imu = float(sample.t)
        self.estimator.predict(sample)
        q_est = self.estimator.state()[2] if self.acquired else None
        if q_est is not None:
            self.attitude.add(sample.t, q_est)
        q = self.attitude.q_TB_fc if self.attitude.q_TB_fc is not None else q_est
        # The UKF's accelerometer-bias block also absorbs the target's unknown acceleration (relative measurements
        # cannot separate them, docs/estimation.md): only its gyro bias is one for v_W.
        b_g = self.estimator.biases()[1] if self.acquired else None
        self.world_velocity.predict(sample.t, sample.accel_B, sample.gyro_B,
                                    np.array([1.0, 0.0, 0.0, 0.0]) if q is None else q, None, b_g)

    def on_attitude(self, t: float, q_TB: Sequence[float]) -> None:
        """The flight controller's attitude estimate (q_TB = q_WB) → UKF attitude update."""
        q = self.attitude.flight_controller(q_TB, t)
        if self.acquired:
            self.estimator.update_attitude(t, q)
        else:
            self.attitude.add(t, q)

    def on_frame(self, frame: Any) -> FrameReport:
        """Process one camera frame (called when it arrives; ``frame.t`` is its capture time): :meth:`perceive`
        then :meth:`integrate`."""
        return self.integrate(self.perceive(frame))

    def perceive(self, frame: Any) -> FramePerception:
        """The frame part of :meth:`on_frame`: zoom crop → detector → relative disparity → depth completion →
        histogram depth in each box. It reads the zoom window and whether the target is acquired, which only
        :meth:`integrate` changes, and touches no other state of the pipeline: a runtime may run it without the
        pipeline's lock while IMU samples, attitudes and control ticks go on (``nova.runtime.runner``), provided
        one thread calls perceive and integrate in turn (the kernels' buffers and the zoom are that thread's)."""
        acquired = self.acquired
        prompt = not acquired or self.association.prompter.wants_reprompt(
            self.track.is_stale(frame.t), self.track.status(frame.t, None).age_s)
        crop = self.camera.full_frame() if prompt else self.kernels.crop()
        min_confidence = self.config.perception.detector.min_confidence
        detector = self.prompt_detector if prompt and self.prompt_detector is not None else self.detector
        dets, failed = self._detect(detector, frame, crop)
        dets = [d for d in dets if d.confidence >= min_confidence]
        rel, depth_failed = self._relative_disparity(frame)
        depth = self.kernels.complete_depth(frame.depth_m, rel)
        interpolated = self.kernels.interpolated_depth(frame.depth_m, depth, rel) \
            if self.obstacles.excludes_pixels or self.obstacles.geometry is not None else None
        ranged = [(d, self.kernels.target_depth(frame.depth_m, depth, d.box)) for d in dets]
        tol = self.settings.occlusion_depth_m
        if tol is not None and len(ranged) > 1:
            ranged = occlusion_aware_ranges(ranged, frame.depth_m, depth, self.kernels.target_depth, tol)
        return FramePerception(frame=frame, crop=crop, acquired=acquired, detections=dets, detector_error=failed,
                               depth_network_error=depth_failed,
                               relative_disparity=rel, completed_depth_m=depth, interpolated_depth_m=interpolated,
                               ranged=ranged, epoch=self.counters["frames"], prompt=prompt)

    def integrate(self, seen: FramePerception) -> FrameReport:
        """The state part of :meth:`on_frame`: association at the frame's capture time → seeding / acquisition or
        the UKF's position update → the zoom → the ground and the target's size → depth odometry → obstacle
        points.
        ``seen`` is this pipeline's own :meth:`perceive` of the frame, with no other perceive or integrate between
        the two (the zoom it read is the one integrate moves)."""
        if not isinstance(seen, FramePerception):
            raise TypeError(f"integrate takes perceive's FramePerception, got {type(seen).__name__}")
        if seen.epoch != self.counters["frames"]:
            raise ValueError(f"integrate: this perception was made before frame {seen.epoch + 1}'s integrate and "
                             f"{self.counters['frames'] - seen.epoch} frame(s) were integrated since (its zoom window "
                             "is stale): perceive and integrate each frame in turn")
        frame, crop, dets, depth = seen.frame, seen.crop, seen.detections, seen.completed_depth_m
        self.counters["frames"] += 1
        failed = seen.detector_error
        if failed is not None:
            self.counters["detector_errors"] += 1
            if self.counters["detector_errors"] == 1:
                _log.warning("%s (counted as a missed frame; later failures are counted, not logged)", failed)
        if seen.depth_network_error is not None:
            self.counters["depth_network_errors"] += 1
            if self.counters["depth_network_errors"] == 1:
                _log.warning("%s (the frame's depth is the stereo alone; later failures are counted, not logged)",
                             seen.depth_network_error)
        t = frame.t
        q_TB = self._attitude_at(t)
        if q_TB is None:
            return FrameReport(t=t, crop=crop, detections=dets, reason="no attitude yet")
        state = self.estimator.state() if self.acquired else None
        p_pred = None if state is None else state[0]
        w_T = None  # the static world's velocity in T: the other objects' tracks (when on) move with it
        if self.association.others is not None and state is not None and self.settings.use_world_velocity:
            w_T = state[1] - self.world_velocity.v
        reprompt = seen.prompt and seen.acquired
        if reprompt:
            self.counters["reprompts"] += 1
        found = self.association.associate(seen.ranged, crop, q_TB, self.track.status(t, p_pred), t=t, w_T=w_T,
                                           reprompt=reprompt)
        accepted, reason = self._estimate(t, found, q_TB)
        if failed is not None:
            reason = failed
        c = found.chosen
        if accepted:
            self._learn_the_target(c.detection.box, c.depth_m, c.cut, q_TB, c.p_T)
        q_wv = self._world_velocity_attitude_at(t, q_TB)
        if self.ground_plane is not None and accepted and self.ground.z_T is not None:
            tilt = self.ground_plane.measure(frame.depth_m, q_wv, self.ground.z_T - float(c.p_T[2]),
                                             c.detection.box)
            if tilt is not None:
                self.world_velocity.update_tilt_bias(tilt.bias_T_mps2, tilt.covariance_T)
        odometry = self.odometry_schedule.step(frame.depth_m, t, q_wv, c.detection.box if c is not None else None,
                                               self.world_velocity)
        if accepted:
            # The target walks or drives on the ground: its vertical speed is small, so the drone's own vertical
            # world velocity ≈ the UKF's v_T,z (a weak pseudo-measurement; it keeps the vertical bias observable
            # when no horizontal surface is in view).
            self.world_velocity.update_vertical(float(self.estimator.state()[1][2]))
        v_W = self.v_W_est
        measured = depth if seen.interpolated_depth_m is None else seen.interpolated_depth_m
        if self.acquired and self.obstacles.excludes_pixels:
            depth = measured
        target_box = c.detection.box if accepted else self.track.recent_box(t)
        obstacles_T = self._obstacle_points(t, depth, v_W, target_box, measured) if self.acquired else _NO_POINTS
        if c is None:
            return FrameReport(t=t, crop=crop, detections=dets, reason=reason, obstacles_T=obstacles_T,
                               v_W_est=v_W, odometry=odometry.status)
        return FrameReport(t=t, crop=crop, detections=dets, chosen=c.detection, depth_m=c.depth_m,
                           p_T_measured=c.p_T, accepted=accepted, reason=reason, obstacles_T=obstacles_T,
                           v_W_est=v_W, odometry=odometry.status, cut=c.cut)

    def _relative_disparity(self, frame: Any) -> Tuple[Optional[np.ndarray], Optional[str]]:
        """The depth network's relative disparity and None; None and None without a network; or, when it raises or
        returns the wrong shape, None and why: the frame's depth is then the stereo alone (counted in
        ``counters["depth_network_errors"]``, logged once by :meth:`integrate`), never a crash."""
        if self.relative_disparity is None:
            return None, None
        try:
            rel = self.relative_disparity.relative_disparity(frame)
        except Exception as exc:  # noqa: BLE001 - any network failure (onnxruntime's own types included)
            return None, f"depth network failed: {type(exc).__name__}: {exc}"
        shape = np.shape(frame.depth_m)
        if np.shape(rel) != shape:
            return None, f"depth network failed: its disparity has shape {np.shape(rel)}, the depth {shape}"
        return rel, None

    @staticmethod
    def _detect(detector: Detector, frame: Any, crop) -> Tuple[list, Optional[str]]:
        """The detector's boxes in the crop, and None; or, when it raises, no boxes and why: in flight a detector
        failure is a missed frame (the track coasts, then the hold: docs/runtime.md), counted in
        ``counters["detector_errors"]`` and logged once (by :meth:`integrate`), never a crash."""
        try:
            return list(detector.detect(frame, crop)), None
        except Exception as exc:  # noqa: BLE001 - any detector failure (onnxruntime's own types included)
            return [], f"detector failed: {type(exc).__name__}: {exc}"

    def _estimate(self, t: float, found: AssociationResult, q_TB: np.ndarray) -> Tuple[bool, str]:
        """The chosen candidate → seeding / acquisition, or the UKF's position update; the zoom follows.
        Returns (accepted, reason)."""
        c = found.chosen
        if c is None:
            if found.miss == "no depth":
                self.counters["no_depth"] += 1
            elif found.miss == "gated out":
                self.counters["gated_out"] += 1
            self.counters["misses"] += 1
            if self.acquired:
                self.kernels.zoom_update(None)
            return False, found.miss
        box = c.detection.box
        if not self.acquired:
            if not self.association.seed(c.p_T):
                return False, "seeding"
            self.estimator.initialize(t, c.p_T, q_TB)
            self.track.acquire(t, box, c.p_T)
            if self.config.perception.prompt.reprompt_after_s is None:
                self.prompt_detector = None  # the seed's prompt: released once it has seeded the zoom
            self.kernels.zoom_update(box)
            return True, "acquired"
        if not self.estimator.update_position(t, c.p_T, c.depth_m):
            self.counters["rejected_by_ukf"] += 1
            self.kernels.zoom_update(None)
            return False, "rejected by the UKF"
        self.counters["accepted"] += 1
        self.track.accept(t, box, self.estimator.state()[0])
        self.kernels.zoom_update(box)
        return True, "updated"

    def _learn_the_target(self, box, depth_m: float, cut, q_TB: np.ndarray, p_T: np.ndarray) -> None:
        """An accepted box: the ground under it (bottom not cut) and the target's metric size (no side cut)."""
        if not cut[3]:
            self.ground.update(box, depth_m, q_TB, p_T)
        if not any(cut):
            self.association.learn_size(box, depth_m)

    def _obstacle_points(self, t_capture: float, depth: np.ndarray, v_W: np.ndarray,
                         target_box: Optional[Box] = None, measured: Optional[np.ndarray] = None) -> np.ndarray:
        """The frame's TTC obstacle points (filtered, moved to the latest IMU time); the stage keeps them, with
        the remembered ones and the remembered geometry along the plan (from ``measured``: the depth where it is a
        measurement or an interpolation), for the control ticks."""
        p_T, v_T, q_TB, _ = self.estimator.state()
        v_C = self.obstacles.ttc_velocity_C(v_T, v_W, q_TB)
        t_now = self.world_velocity.t if self.world_velocity.t is not None else t_capture
        latency_s = max(0.0, t_now - t_capture)
        w_T = v_T - self.world_velocity.v
        scope = self.obstacles.scope(t_now, w_T, v_W, latency_s, self.ground.z_T, target_box)
        pts = self.kernels.obstacle_points(depth, v_C, p_T, q_TB, scope) if scope is not None \
            else self.kernels.obstacle_points(depth, v_C, p_T, q_TB)
        pts = self.obstacles.frame_points(pts, self.ground.z_T, v_W, latency_s)
        if self.obstacles.geometry is not None:
            seen = depth if measured is None else measured
            cells = self.kernels.geometry_points(seen, p_T, q_TB,
                                                 self.obstacles.exclusion_scope(self.ground.z_T, target_box))
            v_std = max(self.world_velocity.horizontal_std(), float(self.world_velocity.std[2]))
            self.obstacles.remember_geometry(cells, seen, t_now, p_T, q_TB, w_T, v_W, v_std, latency_s,
                                             self.ground.z_T)
        self.obstacles.update(pts, t_now, p_T, w_T, v_W, self.ground.z_T)
        return pts

    # -- sink ------------------------------------------------------------------------------------------------

    def control(self, t: float) -> Command:
        """The command for the control tick at time t (s)."""
        if not self.acquired:
            return Command.idle(t)
        p_T, v_T, q_TB, w_B = self.estimator.state()
        box = self.track.recent_box(t)
        self.goal.observe(t, p_T, self.v_W_est, recent=box is not None)
        if self.track.is_stale(t):
            self.obstacles.plan(None)
            return self._hold(t, q_TB, "hold")
        if self._last_mode != "track":
            self.controller.restart(t)
        self._last_mode = "track"
        goal = self.goal.bearing(t, p_T, self.odometry_schedule.t_applied, self.world_velocity.horizontal_std(),
                                 self.odometry_schedule.t_applied_horizontal, self.world_velocity.P[:2, :2])
        w = v_T - self.world_velocity.v if self.settings.use_world_velocity else np.zeros(3)
        obstacles = self.obstacles.at(t, w)
        out = self.controller.command(ControlInput(
            t, p_T, v_T, q_TB, w_B, pixel_x=float(box[0]) if box is not None else None, obstacles_T=obstacles,
            obstacle_velocities_T=np.tile(w, (len(obstacles), 1)), f_B_imu=self.f_B_imu,
            t_f_B_imu=self.t_f_B_imu,
            t_last_update=self.track.t_last_update, ground_z_T=self.ground.z_T, goal_bearing_T=goal.bearing_T,
            goal_angle_rad=goal.angle_rad, v_W=self.v_W_est, accel_bias_B=self._accel_bias_B()))
        self.obstacles.plan(PlannedPath(t, out.plan_p_T, out.plan_dt_s) if out.plan_p_T is not None else None)
        if not out.ok:
            # The NMPC returned its fallback (level hover thrust, zero rates): hold level instead, so that a
            # tilted vehicle is brought back rather than kept at its tilt.
            cmd = replace(self._hold(t, q_TB, "fallback"), nmpc_status=out.status)
            self.controller.note_command(cmd.thrust_N)
            self._last_mode = "track"
            return cmd
        return Command(t, out.thrust_N, out.thrust_normalized, np.asarray(out.body_rates, dtype=float),
                       armed=True, mode="track", nmpc_status=out.status, solve_us=out.solve_us)

    def _accel_bias_B(self) -> Optional[np.ndarray]:
        """The velocity filter's accelerometer-bias estimate for the hover-thrust estimate, bounded by 3 × its own
        prior std (beyond that it is not trusted further); None when the filter is not used."""
        if not self.settings.use_world_velocity:
            return None
        bound = 3.0 * self.settings.world_velocity.init_bias_std
        return np.clip(self.world_velocity.accel_bias, -bound, bound)

    def _hold(self, t: float, q_TB: np.ndarray, mode: str) -> Command:
        """The hold on the flight controller's attitude (the estimate's before the first attitude message)."""
        q = q_TB if self.attitude.q_TB_fc is None else self.attitude.q_TB_fc
        self._last_mode = mode
        # The brake waits hold_brake_after_s into a hold: a short loss is re-acquired ahead (level, the drone
        # keeps its way), a long one is stopped. The NMPC's fallback holds level.
        t_last = self.track.t_last_update
        brake = mode == "hold" and t_last is not None and \
            t - t_last - self.track.stale_after_s >= self.settings.hold_brake_after_s
        return self.hold.command(t, self.world_velocity.v, q, mode, self.track.p_T_last_update,
                                 self.controller.hover_thrust_N, self.world_velocity.horizontal_std(), brake)

    # -- state -----------------------------------------------------------------------------------------------

    @property
    def acquired(self) -> bool:
        return self.track.acquired

    @property
    def t_acquired(self) -> Optional[float]:
        return self.track.t_acquired

    def is_stale(self, t: float) -> bool:
        return self.track.is_stale(t)

    def locked(self, t: float) -> bool:
        """Acquired and fresh: the NMPC is following the target."""
        return self.track.locked(t)

    @property
    def v_W_est(self) -> np.ndarray:
        """The drone's velocity relative to the static world (m/s, T axes), from the IMU and depth odometry."""
        return self.world_velocity.v.copy()

    def predicted_pixel(self) -> Optional[Tuple[float, float, float]]:
        """Predicted (x, y, z) of the target in the image from the estimate; None if behind the camera."""
        if not self.acquired:
            return None
        p_T, _, q_TB, _ = self.estimator.state()
        return self.camera.pixel_of_target(p_T, q_TB)

    def _world_velocity_attitude_at(self, t: float, q_TB: np.ndarray) -> np.ndarray:
        """The attitude the world-velocity filter integrates the IMU with (the flight controller's), carried from
        its stamp to t with the filter's gyro history: its tilt-bias state is that attitude's tilt error, so the
        ground plane and the odometry that measure it must see the scene with the same attitude. q_TB (the
        frame's) before the first stamped attitude message or outside the history."""
        a = self.attitude
        if not self.settings.world_velocity.fc_attitude_inputs or a.q_TB_fc is None or a.t_fc is None:
            return q_TB
        q = self.world_velocity.relative_attitude(a.q_TB_fc, t, a.t_fc)
        return q_TB if q is None else q

    def _attitude_at(self, t: float) -> Optional[np.ndarray]:
        """q_TB at time t (the frame's capture time): the stored attitude of then, else the current one."""
        q = self.attitude.at(t)
        if q is None:
            q = self.estimator.state()[2] if self.acquired else self.attitude.q_TB_fc
        return q
