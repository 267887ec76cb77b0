"""Pipeline orchestration with small fakes: seeding, association against decoys, latency, safe behaviour.

The fakes here (an analytic world, a segmentation detector, a median depth, an alpha-beta estimator and a
geometric controller) are also used by test_sim_runner.py to exercise the runner without the native modules.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass

import numpy as np
import pytest

from nova.config import ConfigError, NovaConfig
from nova.control import ControlInput, ControlOutput
from nova.pipeline import Pipeline, PipelineSettings
from nova.pipeline.association import complete_box
from nova.pipeline.trail_goal import TrailGoal
from nova.rotations import rotation_matrix as _R
from nova.sensors import CameraFrame, ImuSample, SimTruth

CFG = NovaConfig()


# ------------------------------------------------------------------------------------------------------ fakes


@dataclass
class TargetState:
    p_W: np.ndarray
    v_W: np.ndarray
    a_W: np.ndarray
    yaw: float


@dataclass(frozen=True)
class Det:
    box: tuple
    confidence: float
    label: str = "person"


class FakeWorld:
    """A box target (0.6 × 0.6 × 1.8 m, reference point at its centre) driving along +x, optional decoy boxes and
    vertical cylinder obstacles; analytic projection for depth and segmentation (no rendering)."""

    name = "fake"
    d_safe_m = 6.0
    vertical_offset_m = 0.0
    default_duration_s = 5.0

    def __init__(self, speed=2.0, stop_at=None, decoys=(), cylinders=(), start_gap=8.0, accel_time=2.0,
                 target_half_m=(0.3, 0.3, 0.9), decoy_half_m=(0.3, 0.3, 0.9)):
        self.speed, self.stop_at, self.accel_time = speed, stop_at, accel_time
        self.decoys = [np.asarray(d, dtype=float) for d in decoys]  # fixed W positions of decoy centres
        self.target_half_m, self.decoy_half_m = target_half_m, decoy_half_m  # half extents (x, y, z) of the boxes
        self.cylinders = [tuple(c) if len(c) == 4 else (*c, 4.0) for c in cylinders]  # (x, y, r, height)
        self.start_gap = start_gap
        self.render_stats = {"frames": 0}
        cam, ext = CFG.camera, CFG.extrinsics
        self.cam = cam
        self.R_BC = _R(np.asarray(ext.q_BC))
        self.t_BC = np.asarray(ext.t_BC)

    def _x(self, t):
        # Smooth start (accelerates over accel_time), optional stop at stop_at (decelerates over accel_time).
        def s(tau):
            a = self.speed / self.accel_time
            if tau <= 0:
                return 0.0
            if tau < self.accel_time:
                return 0.5 * a * tau * tau
            return 0.5 * a * self.accel_time ** 2 + self.speed * (tau - self.accel_time)

        x = s(t)
        if self.stop_at is not None and t > self.stop_at:
            x = s(self.stop_at) + self.speed * min(t - self.stop_at, self.accel_time) \
                - 0.5 * self.speed / self.accel_time * min(t - self.stop_at, self.accel_time) ** 2
        return x

    def target_state(self, t):
        h = 1e-3
        x = self._x(t)
        v = (self._x(t + h) - self._x(max(0.0, t - h))) / (h + min(h, t))
        return TargetState(np.array([x, 0.0, 0.9]), np.array([v, 0.0, 0.0]), np.zeros(3), 0.0)

    def drone_start(self):
        return np.array([-self.start_gap, 0.0, 0.0]), 0.0

    def clearance(self, p_W, t=None):
        if not self.cylinders:
            return 100.0
        out = []
        for x, y, r, h in self.cylinders:
            radial = math.hypot(p_W[0] - x, p_W[1] - y) - r
            out.append(radial if p_W[2] <= h else math.hypot(max(radial, 0.0), p_W[2] - h))
        return min(out)

    def plot_obstacles(self, ax):
        for x, y, r, _ in self.cylinders:
            ax.add_patch(__import__("matplotlib").patches.Circle((x, y), r, color="grey"))

    def _paint(self, depth, seg, centre_W, label, p_WB, R_WB, half=(0.3, 0.3, 0.9)):
        hx, hy, hz = half
        corners = np.array([[sx * hx, sy * hy, sz * hz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
        p_B = (R_WB.T @ (centre_W + corners - p_WB).T).T
        p_C = (self.R_BC.T @ (p_B - self.t_BC).T).T
        if np.any(p_C[:, 2] < 0.3):
            return
        u = self.cam.fx * p_C[:, 0] / p_C[:, 2] + self.cam.cx
        v = self.cam.fy * p_C[:, 1] / p_C[:, 2] + self.cam.cy
        x0, x1 = int(max(0, np.floor(u.min()))), int(min(self.cam.width, np.ceil(u.max())))
        y0, y1 = int(max(0, np.floor(v.min()))), int(min(self.cam.height, np.ceil(v.max())))
        if x1 <= x0 or y1 <= y0:
            return
        z = float(np.mean(p_C[:, 2]))
        region = depth[y0:y1, x0:x1]
        closer = ~(region < z)
        region[closer] = z
        seg[y0:y1, x0:x1][closer] = label

    STEP = 4  # cylinders are ray cast on a 4× coarser grid and upsampled (fast enough for tests)

    def _rays_C(self):
        if not hasattr(self, "_dC"):
            s = self.STEP
            u, v = np.meshgrid(np.arange(0, self.cam.width, s) + s / 2, np.arange(0, self.cam.height, s) + s / 2)
            self._dC = np.stack([(u - self.cam.cx) / self.cam.fx, (v - self.cam.cy) / self.cam.fy,
                                 np.ones_like(u)], axis=-1).reshape(-1, 3)
        return self._dC

    def _cast_cylinders(self, depth, p_WB, R_WB):
        """z-depth of vertical cylinders (x, y, r, height) standing on z = 0, by ray casting (side surface)."""
        R_WC = R_WB @ self.R_BC
        o = p_WB + R_WB @ self.t_BC
        d = self._rays_C() @ R_WC.T  # (N, 3) W directions with unit optical-axis component
        best = np.full(len(d), np.inf)
        a = d[:, 0] ** 2 + d[:, 1] ** 2
        for cx, cy, r, height in self.cylinders:
            ox, oy = o[0] - cx, o[1] - cy
            b = 2 * (ox * d[:, 0] + oy * d[:, 1])
            c = ox * ox + oy * oy - r * r
            disc = b * b - 4 * a * c
            with np.errstate(invalid="ignore", divide="ignore"):
                tt = (-b - np.sqrt(disc)) / (2 * a)
            z = o[2] + tt * d[:, 2]
            ok = (disc >= 0) & (tt > 0.05) & (z >= 0.0) & (z <= height)
            best = np.where(ok & (tt < best), tt, best)
        s = self.STEP
        h, w = self.cam.height // s, self.cam.width // s
        up = np.repeat(np.repeat(best.reshape(h, w), s, axis=0), s, axis=1)
        np.minimum(depth, up.astype(np.float32), out=depth)

    def observe(self, t, p_WB, q_WB):
        self.render_stats["frames"] += 1
        H, W = self.cam.height, self.cam.width
        depth = np.full((H, W), np.inf, dtype=np.float32)
        seg = np.zeros((H, W), dtype=np.int32)
        R_WB = _R(np.asarray(q_WB))
        if self.cylinders:
            self._cast_cylinders(depth, np.asarray(p_WB, dtype=float), R_WB)
        for k, d in enumerate(self.decoys):
            self._paint(depth, seg, d, 2 + k, np.asarray(p_WB), R_WB, self.decoy_half_m)
        self._paint(depth, seg, self.target_state(t).p_W, 1, np.asarray(p_WB), R_WB, self.target_half_m)
        stereo = np.where(np.isfinite(depth) & (depth < 20.0), depth, 0.0).astype(np.float32)
        return CameraFrame(t=t, rgb=None, depth_m=stereo, sim_truth=SimTruth(depth_m=depth, seg=seg))


class FakeDetector:
    """Boxes of every labelled segment inside the crop (decoys look like the target)."""

    input_size = (320, 256)

    def __init__(self, miss_every=0):
        self.calls = []
        self.miss_every = miss_every

    def detect(self, frame, crop):
        self.calls.append(tuple(crop))
        if self.miss_every and len(self.calls) % self.miss_every == 0:
            return []
        x0, y0, w, h = crop
        seg = frame.sim_truth.seg[y0:y0 + h, x0:x0 + w]
        out = []
        for label in np.unique(seg[seg > 0]):
            ys, xs = np.nonzero(seg == label)
            bx0, bx1, by0, by1 = xs.min() + x0, xs.max() + x0 + 1, ys.min() + y0, ys.max() + y0 + 1
            out.append(Det(((bx0 + bx1) / 2, (by0 + by1) / 2, bx1 - bx0, by1 - by0), 0.9))
        return out


class FakeMono:
    def relative_disparity(self, frame):
        d = frame.sim_truth.depth_m
        return np.where(np.isfinite(d), 1.0 / np.maximum(d, 0.1), 0.0).astype(np.float32)


class FakeKernels:
    """Full-frame crop, stereo depth as the completed depth, median box depth, no obstacle points."""

    def __init__(self):
        self.zoom_boxes = []

    def crop(self):
        return (0, 0, CFG.camera.width, CFG.camera.height)

    def zoom_update(self, box):
        self.zoom_boxes.append(box)

    def complete_depth(self, depth, rel):
        return depth

    def target_depth(self, stereo, depth, box):
        cx, cy, w, h = box
        x0, x1 = int(max(0, cx - w / 2)), int(min(depth.shape[1], cx + w / 2))
        y0, y1 = int(max(0, cy - h / 2)), int(min(depth.shape[0], cy + h / 2))
        vals = depth[y0:y1, x0:x1]
        vals = vals[vals > 0]
        return float(np.median(vals)) if vals.size else None

    def obstacle_points(self, depth, v_C, p_T, q_TB, scope=None):
        return np.zeros((0, 3))

    def interpolated_depth(self, stereo, completed, rel):
        return completed

    def geometry_points(self, depth, p_T, q_TB, scope):
        return np.zeros((0, 3))


class FakeEstimator:
    """Alpha-beta filter on p_T measurements at their capture time; attitude and rates from the sources."""

    def __init__(self):
        self.p = np.zeros(3)
        self.v = np.zeros(3)
        self.q = np.array([1.0, 0, 0, 0])
        self.w = np.zeros(3)
        self.t = 0.0
        self.updates = []

    def initialize(self, t, p_T, q_TB):
        self.p, self.v, self.q, self.t = np.array(p_T, dtype=float), np.zeros(3), np.array(q_TB), t

    def predict(self, s):
        self.w = np.asarray(s.gyro_B)

    def update_attitude(self, t, q):
        self.q = np.asarray(q)

    def update_position(self, t, p_T, depth):
        dt = max(1e-3, t - self.t)
        pred = self.p + self.v * dt
        r = np.asarray(p_T) - pred
        self.p = pred + 0.5 * r
        self.v = self.v + 0.3 * r / dt
        self.t = t
        self.updates.append(t)
        return True

    def state(self):
        return self.p.copy(), self.v.copy(), self.q.copy(), self.w.copy()

    def biases(self):
        return np.zeros(3), np.zeros(3)


class FakeController:
    """Geometric position controller (stand-in for the NMPC): goal at d_safe on the horizontal line of sight."""

    def __init__(self, d_safe_m, vertical_offset_m):
        self.d_safe_m, self.vertical_offset_m = d_safe_m, vertical_offset_m
        self.restarts = []

    def restart(self, t):
        self.restarts.append(t)

    def note_command(self, thrust_N):
        pass

    hover_thrust_N = None

    def command(self, inp: ControlInput) -> ControlOutput:
        veh = CFG.control.vehicle
        p_T, v_T = inp.p_T, inp.v_T
        h = np.array([p_T[0], p_T[1], 0.0])
        n = np.linalg.norm(h)
        goal = h / n * self.d_safe_m if n > 1e-6 else h
        goal[2] = self.vertical_offset_m
        a = 1.5 * (goal - p_T) - 2.0 * v_T + np.array([0, 0, 9.81])
        a[2] = max(a[2], 2.0)
        zb = a / np.linalg.norm(a)
        yaw = math.atan2(-p_T[1], -p_T[0])
        xc = np.array([math.cos(yaw), math.sin(yaw), 0.0])
        yb = np.cross(zb, xc)
        yb /= np.linalg.norm(yb)
        xb = np.cross(yb, zb)
        Rd = np.column_stack([xb, yb, zb])
        R = _R(inp.q_TB)
        # at most the model's full thrust, as a real controller's command (unclipped, issue 22 saw 55 N of 51 N)
        thrust = min(float(veh.mass_kg * a @ R[:, 2]), veh.thrust_max_N)
        E = 0.5 * (Rd.T @ R - R.T @ Rd)
        e = np.array([E[2, 1], E[0, 2], E[1, 0]])
        return ControlOutput(thrust, thrust / (4 * veh.k_tau * veh.u_max ** 2), -6.0 * e, "success")


def fake_pipeline(config, detector, mono, settings, prompt_detector=None):
    ref = config.control.reference
    d_safe = ref.d_safe_m if settings.d_safe_m is None else settings.d_safe_m
    offset = ref.vertical_offset_m if settings.vertical_offset_m is None else settings.vertical_offset_m
    return Pipeline(config, detector, mono, settings, kernels=FakeKernels(), estimator=FakeEstimator(),
                    controller=FakeController(d_safe, offset), prompt_detector=prompt_detector)


# ------------------------------------------------------------------------------------------------------ tests


def _frame_from(world, t, p_W, yaw=0.0):
    q = np.array([math.cos(yaw / 2), 0, 0, math.sin(yaw / 2)])
    return world.observe(t, np.asarray(p_W, dtype=float), q), q


def test_measured_p_T_matches_geometry():
    world = FakeWorld()
    pl = fake_pipeline(CFG, FakeDetector(), FakeMono(), PipelineSettings())
    p_W = np.array([-8.0, 0.5, 1.2])
    frame, q = _frame_from(world, 0.0, p_W, yaw=0.1)
    det = FakeDetector().detect(frame, pl.camera.full_frame())
    assert len(det) == 1
    z = pl.kernels.target_depth(frame.depth_m, frame.depth_m, det[0].box)
    p_T = pl.camera.drone_in_T(det[0].box, z, q)
    truth = p_W - world.target_state(0.0).p_W
    # Box-centre back-projection of an analytic 0.6 m box: within a few cm.
    assert np.linalg.norm(p_T - truth) < 0.15


def test_seeding_needs_consistent_full_frame_detections():
    world = FakeWorld()
    det = FakeDetector()
    pl = fake_pipeline(CFG, det, FakeMono(), PipelineSettings(seed_frames=3))
    p_W = np.array([-8.0, 0.0, 1.0])
    q = np.array([1.0, 0, 0, 0])
    assert pl.control(0.0).mode == "idle" and not pl.control(0.0).armed
    reports = []
    for k in range(3):
        pl.on_attitude(k * 0.033, q)
        frame = world.observe(k * 0.033, p_W, q)
        reports.append(pl.on_frame(frame))
    assert all(c == (0, 0, 640, 480) for c in det.calls)  # the seed detector runs on the full frame
    assert [r.reason for r in reports] == ["seeding", "seeding", "acquired"]
    assert pl.acquired and pl.t_acquired == pytest.approx(2 * 0.033)
    assert pl.control(0.1).mode == "track"


def test_decoy_does_not_take_identity():
    """A decoy (same label, same look) 4 m beside the target: association keeps the target, always."""
    world = FakeWorld(decoys=[(0.0, -4.0, 0.9)])
    pl = fake_pipeline(CFG, FakeDetector(), FakeMono(), PipelineSettings())
    q = np.array([1.0, 0, 0, 0])
    p_W = np.array([-9.0, -1.0, 1.0])
    chosen = []
    for k in range(30):
        t = k / 30
        pl.on_attitude(t, q)
        frame = world.observe(t, p_W, q)
        rep = pl.on_frame(frame)
        assert len(rep.detections) == 2
        if rep.chosen is not None:
            from nova.sim.runner import frame_identity

            chosen.append(frame_identity(frame, rep.chosen.box))
    # Seeding picks by confidence (ties → the first); after that only the gated one is chosen.
    assert pl.acquired
    ids_after = chosen[2:]
    assert len(set(ids_after)) == 1


def test_decoy_far_from_prediction_is_gated_out():
    world = FakeWorld()
    pl = fake_pipeline(CFG, FakeDetector(), FakeMono(), PipelineSettings(seed_frames=1))
    q = np.array([1.0, 0, 0, 0])
    p_W = np.array([-8.0, 0.0, 1.0])
    pl.on_attitude(0.0, q)
    pl.on_frame(world.observe(0.0, p_W, q))
    assert pl.acquired
    # Now only a decoy 5 m to the side is visible: it must be rejected, not used.
    world2 = FakeWorld(decoys=[(1.0, 5.0, 0.9)])
    world2.target_state = lambda t: TargetState(np.array([100.0, 100.0, 0.9]), np.zeros(3), np.zeros(3), 0.0)
    n_updates = len(pl.estimator.updates)
    rep = pl.on_frame(world2.observe(0.033, p_W, q))
    assert rep.reason == "gated out" and not rep.accepted
    assert len(pl.estimator.updates) == n_updates
    assert pl.kernels.zoom_boxes[-1] is None  # a miss grows the zoom window


def test_a_sliver_beside_the_target_is_not_the_target():
    """A decoy mostly hidden behind the target shows as a sliver whose depth comes from the target's pixels, so it
    lands inside the 3-D gate: while tracking, a box far smaller than the target's tracked size in both width and
    height at its depth (size_consistency_ratio) is not a candidate."""

    class SliverDetector(FakeDetector):
        sliver = False

        def detect(self, frame, crop):
            out = super().detect(frame, crop)
            if not self.sliver:
                return out
            (cx, cy, w, h), conf = out[0].box, out[0].confidence
            return [Det((cx + 0.2 * w, cy, 0.32 * w, 0.27 * h), conf)]  # 0.2 × 0.5 m: above min_box_size_m

    world = FakeWorld()
    q = np.array([1.0, 0, 0, 0])
    p_W = np.array([-8.0, 0.0, 1.0])
    for ratio, accepted in ((0.35, False), (None, True)):
        det = SliverDetector()
        pl = fake_pipeline(CFG, det, FakeMono(), PipelineSettings(seed_frames=1, size_consistency_ratio=ratio))
        for k in range(3):
            pl.on_attitude(k / 30, q)
            pl.on_frame(world.observe(k / 30, p_W, q))
        assert pl.acquired and pl.association.target_size_m is not None
        det.sliver = True
        rep = pl.on_frame(world.observe(0.1, p_W, q))
        assert rep.accepted is accepted
        if not accepted:
            assert rep.reason == "too small for the target"


def test_stale_estimate_holds_level():
    world = FakeWorld()
    pl = fake_pipeline(CFG, FakeDetector(), FakeMono(), PipelineSettings(seed_frames=1))
    q = np.array([math.cos(0.1), math.sin(0.1), 0, 0])  # 11.5° roll
    pl.on_attitude(0.0, q)
    pl.on_frame(world.observe(0.0, np.array([-8.0, 0.0, 1.0]), np.array([1.0, 0, 0, 0])))
    assert pl.control(0.5).mode == "track"
    cmd = pl.control(0.0 + CFG.estimation.ukf.stale_after_s + 0.1)
    assert cmd.mode == "hold" and cmd.armed
    assert cmd.body_rates[0] < 0  # rolls back to level
    # Yaws toward the target's last accepted bearing (straight ahead here: at most a few mrad of roll coupling);
    # with that disabled it keeps its yaw exactly.
    assert abs(cmd.body_rates[2]) < 0.05
    keep_yaw = fake_pipeline(CFG, FakeDetector(), FakeMono(), PipelineSettings(seed_frames=1,
                                                                               hold_yaw_to_last_bearing=False))
    keep_yaw.on_attitude(0.0, q)
    keep_yaw.on_frame(world.observe(0.0, np.array([-8.0, 0.0, 1.0]), np.array([1.0, 0, 0, 0])))
    assert abs(keep_yaw.control(0.0 + CFG.estimation.ukf.stale_after_s + 0.1).body_rates[2]) < 1e-9
    hover = CFG.control.vehicle.mass_kg * 9.81
    assert hover < cmd.thrust_N < 1.2 * hover  # tilt-compensated hover thrust


def _acquired_then_stale(p_W, yaw=0.0):
    world = FakeWorld()
    pl = fake_pipeline(CFG, FakeDetector(), FakeMono(), PipelineSettings(seed_frames=1))
    frame, q = _frame_from(world, 0.0, p_W, yaw)
    pl.on_attitude(0.0, q)
    pl.on_frame(frame)
    assert pl.acquired and pl.track.p_T_last_update is not None
    return world, pl, q, CFG.estimation.ukf.stale_after_s + 0.1


def test_hold_yaws_toward_last_accepted_bearing_with_bounded_rate():
    # Target at the origin, drone 8 m behind and 4 m to the right: bearing +26.6°.
    _, pl, q, t_stale = _acquired_then_stale(np.array([-8.0, -4.0, 1.0]))
    # The estimate's prediction drifts away while blind; the hold must not follow it.
    pl.estimator.p = pl.estimator.p + np.array([0.0, 30.0, 0.0])
    pl.on_attitude(t_stale, np.array([math.cos(-0.35), 0, 0, math.sin(-0.35)]))  # now yawed −40°
    cmd = pl.control(t_stale)
    assert cmd.mode == "hold"
    assert cmd.body_rates[2] == pytest.approx(pl.settings.hold_max_yaw_rate)  # turn left, rate-limited
    # Facing the last accepted bearing: (almost) no yaw rate, still level.
    bearing = math.atan2(4.0, 8.0)
    pl.on_attitude(t_stale, np.array([math.cos(bearing / 2), 0, 0, math.sin(bearing / 2)]))
    cmd = pl.control(t_stale)
    assert abs(cmd.body_rates[2]) < 0.05 and np.allclose(cmd.body_rates[:2], 0.0, atol=1e-9)


def test_hold_thrust_is_bounded_when_the_velocity_estimate_diverges():
    _, pl, q, t_stale = _acquired_then_stale(np.array([-8.0, 0.0, 1.0]))
    hover = CFG.control.vehicle.mass_kg * 9.81
    band = pl.settings.hold_thrust_band
    for vz in (-40.0, 40.0):
        pl.world_velocity.v = np.array([0.0, 0.0, vz])
        cmd = pl.control(t_stale)
        assert cmd.mode == "hold"
        assert (1 - band) * hover - 1e-6 <= cmd.thrust_N <= (1 + band) * hover + 1e-6
    pl.world_velocity.v = np.array([0.0, 0.0, 0.2])
    assert pl.control(t_stale).thrust_N < hover  # damping still acts inside the band


def test_hold_damps_the_drones_own_velocity_not_the_target_relative_one():
    """Without vision the UKF's target-relative velocity is unobserved and drifts (forest-trail seed 44 under
    realistic sensing: it read a 4.5 m/s descent while the drone climbed at 4.3 m/s, and the hold damped on it
    climbed to 184 m). The hold damps the world-velocity filter's v_W,z, the drone's own motion over the ground."""
    _, pl, q, t_stale = _acquired_then_stale(np.array([-8.0, 0.0, 1.0]))
    hover = CFG.control.vehicle.mass_kg * 9.81
    pl.world_velocity.v = np.array([0.0, 0.0, 2.0])  # climbing
    pl.estimator.v = np.array([0.0, 0.0, -5.0])       # a drifted UKF: "descending"
    assert pl.control(t_stale).thrust_N < hover


def test_hold_brakes_on_the_velocity_over_the_ground_late_and_only_while_it_is_known():
    _, pl, q, t_stale = _acquired_then_stale(np.array([-8.0, 0.0, 1.0]))
    pl.world_velocity.v = np.array([10.0, 0.0, 0.0])  # flying forward (+x) when the target was lost
    pl.world_velocity.P[:3, :3] = np.eye(3) * 0.1 ** 2
    # Early in the hold: level, the drone keeps its way (a short loss is re-acquired ahead).
    assert np.allclose(pl.control(t_stale).body_rates[:2], 0.0, atol=1e-3)
    t_brake = t_stale + pl.settings.hold_brake_after_s
    cmd = pl.control(t_brake)
    assert cmd.mode == "hold"
    # Level now: the brake pitches the nose up (negative pitch rate about body y), thrust axis toward −x.
    assert cmd.body_rates[1] < -0.1 and abs(cmd.body_rates[0]) < 1e-3
    # Not known well enough (the filter's horizontal std above hold_brake_std_max_mps): level, no brake.
    pl.world_velocity.P[:3, :3] = np.eye(3) * (2 * pl.settings.hold_brake_std_max_mps) ** 2
    assert np.allclose(pl.control(t_brake).body_rates[:2], 0.0, atol=1e-9)


def test_stale_track_reacquires_around_the_last_accepted_position():
    world, pl, q, t_stale = _acquired_then_stale(np.array([-8.0, 0.0, 1.0]))
    p_last = pl.track.p_T_last_update.copy()
    # Blind for > stale_after_s; meanwhile the prediction drifted 20 m (unobserved velocity).
    pl.estimator.p = pl.estimator.p + np.array([0.0, 20.0, 0.0])
    assert pl.is_stale(t_stale)
    # The target is 3 m further away than when it was lost: far outside the gate around the drifted prediction,
    # inside the stale gate around the last accepted position.
    rep = pl.on_frame(world.observe(t_stale, np.array([-11.0, 0.0, 1.0]), q))
    assert rep.accepted and rep.reason == "updated"
    assert np.linalg.norm(rep.p_T_measured - p_last) < pl.settings.gate_stale_m
    # A fresh track still gates against the prediction: the same drift gates a detection out.
    pl.estimator.p = pl.estimator.p + np.array([0.0, 20.0, 0.0])
    rep = pl.on_frame(world.observe(t_stale + 0.033, np.array([-11.0, 0.0, 1.0]), q))
    assert rep.reason == "gated out"


def test_box_cut_by_the_image_top_is_completed_from_the_target_size():
    """Pitched down 28°, the 1.8 m target 8 m ahead leaves the image at the top: the clipped box's centre puts the
    drone ≈ 0.4 m too high; completed from the size learned on uncut boxes, the back-projection is right again."""
    world = FakeWorld()
    pl = fake_pipeline(CFG, FakeDetector(), FakeMono(), PipelineSettings())
    p_W = np.array([-8.0, 0.0, 0.9])
    level = np.array([1.0, 0.0, 0.0, 0.0])
    for k in range(3):
        pl.on_attitude(k * 0.033, level)
        rep = pl.on_frame(world.observe(k * 0.033, p_W, level))
        assert not any(rep.cut)
    assert pl.acquired and pl.association.target_size_m[1] == pytest.approx(1.8, abs=0.1)
    a = math.radians(28.0)
    q = np.array([math.cos(a / 2), 0.0, math.sin(a / 2), 0.0])  # nose down about body y (FLU)
    frame = world.observe(0.1, p_W, q)
    crop = pl.camera.full_frame()
    (det,) = FakeDetector().detect(frame, crop)
    z = pl.kernels.target_depth(frame.depth_m, frame.depth_m, det.box)
    truth = p_W - world.target_state(0.1).p_W
    raw = pl.camera.drone_in_T(det.box, z, q)

    def complete(box):
        return complete_box(box, z, crop, pl.association.target_size_m, CFG.camera.fx, CFG.camera.fy,
                            pl.settings.truncation_tol)

    box, cut = complete(det.box)
    assert cut == (False, True, False, False)
    assert box[3] > det.box[3] and box[1] + box[3] / 2 == pytest.approx(det.box[1] + det.box[3] / 2)
    fixed = pl.camera.drone_in_T(box, z, q)
    assert raw[2] - truth[2] > 0.3
    assert abs(fixed[2] - truth[2]) < 0.15
    # an uncut box, or a box cut on both sides, keeps its centre
    level_frame = world.observe(0.1, p_W, level)
    (det2,) = FakeDetector().detect(level_frame, crop)
    assert complete(det2.box)[0] == pytest.approx(det2.box)
    tall = (320.0, 240.0, 100.0, 480.0)
    assert complete(tall) == ((320.0, 240.0, 100.0, 480.0), (False, True, False, True))
    # without a learned size (no uncut box seen yet) a cut box keeps its centre
    assert complete_box(det.box, z, crop, None, CFG.camera.fx, CFG.camera.fy, (2.0, 0.05)) == (
        tuple(float(c) for c in det.box), (False, True, False, False))


def test_obstacle_points_on_the_target_itself_are_dropped():
    """Depth pixels of the target (and the ATV under it) are in the TTC corridor while the drone chases it; they
    move with the target, so they are no static obstacle to remember and move at w."""

    class PointKernels(FakeKernels):
        def obstacle_points(self, depth, v_C, p_T, q_TB, scope=None):
            return np.array([[-1.0, 0.3, -1.0], [0.2, 0.0, 0.5], [-3.0, 1.0, 0.0], [-4.0, -2.0, 0.5]])

    world = FakeWorld()
    keep = []
    for excl in (2.5, 0.0):
        pl = Pipeline(CFG, FakeDetector(), FakeMono(), PipelineSettings(target_exclusion_m=excl, ground_margin_m=None,
                                                                         obstacle_memory_s=0.0),
                      kernels=PointKernels(), estimator=FakeEstimator(), controller=FakeController(6.0, 0.0))
        p_W, q = np.array([-8.0, 0.0, 1.0]), np.array([1.0, 0, 0, 0])
        for k in range(3):
            pl.on_attitude(k * 0.033, q)
            rep = pl.on_frame(world.observe(k * 0.033, p_W, q))
        assert pl.acquired
        keep.append(rep.obstacles_T)
    assert len(keep[0]) == 2 and np.all(np.linalg.norm(keep[0], axis=1) >= 2.5)
    assert len(keep[1]) == 4


def test_image_corridor_exclusions_hand_the_selector_the_interpolated_depth_and_the_exclusions():
    """pipeline.image_corridor_exclusions: in the seed's optical-axis corridor the selector gets the scope's
    exclusions (the ground, the target's sphere and box; no path) and the depth where the completion interpolates;
    off, the seed's call (no scope, the completed depth)."""

    class ScopeKernels(FakeKernels):
        def __init__(self):
            super().__init__()
            self.calls = []

        def complete_depth(self, depth, rel):
            return depth + 1.0  # "completed": distinguishable from what interpolated_depth returns

        def interpolated_depth(self, stereo, completed, rel):
            return completed + 2.0

        def obstacle_points(self, depth, v_C, p_T, q_TB, scope=None):
            self.calls.append((float(np.max(depth)), scope))
            return np.zeros((0, 3))

    world = FakeWorld()
    seen = {}
    for flag in (False, True):
        kern = ScopeKernels()
        pl = Pipeline(CFG, FakeDetector(), FakeMono(), PipelineSettings(image_corridor_exclusions=flag),
                      kernels=kern, estimator=FakeEstimator(), controller=FakeController(6.0, 0.0))
        p_W, q = np.array([-8.0, 0.0, 1.0]), np.array([1.0, 0, 0, 0])
        for k in range(4):
            pl.on_attitude(k * 0.033, q)
            frame = world.observe(k * 0.033, p_W, q)
            pl.on_frame(frame)
        assert pl.acquired and kern.calls
        seen[flag] = (kern.calls[-1], float(np.max(frame.depth_m)))
    (d_off, scope_off), top = seen[False]
    assert scope_off is None and d_off == pytest.approx(top + 1.0)  # the completed depth, no scope
    (d_on, scope_on), top = seen[True]
    assert d_on == pytest.approx(top + 3.0)  # the interpolated depth
    assert scope_on.path_T is None and scope_on.exclude_radius_m == CFG.pipeline.target_exclusion_m
    assert scope_on.exclude_box is not None


def test_pipeline_settings_come_from_the_typed_configuration():
    """`pipeline:` in the YAML configuration reaches the pipeline (no settings argument), and is checked."""
    from nova.config import ConfigError, NovaConfig

    cfg = NovaConfig.from_dict({"pipeline": {"seed_frames": 1, "world_velocity": {"gate_chi2": 9.0}}})
    pl = Pipeline(cfg, FakeDetector(), FakeMono(), kernels=FakeKernels(), estimator=FakeEstimator(),
                  controller=FakeController(6.0, 0.0))
    assert pl.settings.seed_frames == 1 and pl.world_velocity.settings.gate_chi2 == 9.0
    world, q = FakeWorld(), np.array([1.0, 0, 0, 0])
    pl.on_attitude(0.0, q)
    assert pl.on_frame(world.observe(0.0, np.array([-8.0, 0.0, 1.0]), q)).reason == "acquired"  # one frame
    for bad in ({"gate_m": 0.0}, {"min_box_size_m": [0.1]}, {"gate_m": 9.0}, {"world_velocity": {"gate_chi2": -1.0}},
                {"no_such_key": 1}):
        with pytest.raises(ConfigError):
            NovaConfig.from_dict({"pipeline": bad})


class _OdometryResult:
    status, usable = "ok", True
    information_T = np.eye(3) * 1e7

    def __init__(self, dp):
        self.delta_p_T = dp


class RecordingOdometry:
    """Depth odometry that returns its guess and records every call."""

    def __init__(self):
        self.calls, self.seeds = [], 0

    def estimate_next(self, depth1, q0, q1, guess, ex0, ex1):
        self.calls.append(np.asarray(guess, dtype=float))
        return _OdometryResult(np.asarray(guess, dtype=float))

    def set_last(self, depth):
        self.seeds += 1


def test_depth_odometry_pairs_span_the_window():
    """The depth odometry runs between frames odometry_window_s apart (the pair's second frame is the next pair's
    first), not on consecutive frames: here 0.5 s of motion against the same per-frame stereo noise."""

    world, q = FakeWorld(), np.array([1.0, 0, 0, 0])
    counts = {}
    for window in (0.5, 0.0):
        odo = RecordingOdometry()
        cfg = NovaConfig.from_dict({"pipeline": {"odometry_window_s": window}})
        pl = Pipeline(cfg, FakeDetector(), FakeMono(), kernels=FakeKernels(), estimator=FakeEstimator(),
                      controller=FakeController(6.0, 0.0), odometry=odo)
        statuses = []
        for k in range(61):  # 2 s of 30 Hz frames, IMU at 200 Hz in between
            t = k / 30.0
            for j in range(7):
                pl.on_imu(ImuSample(t - (6 - j) * 0.005, np.array([0.0, 0.0, 9.81]), np.zeros(3)))
            pl.on_attitude(t, q)
            statuses.append(pl.on_frame(world.observe(t, np.array([-8.0, 0.0, 1.0]), q)).odometry)
        counts[window] = len(odo.calls)
        assert odo.seeds == 1  # only the first frame seeds frame 0
        if window == 0.5:
            assert [k for k, s in enumerate(statuses) if s] == [15, 30, 45, 60]
            assert all(s.startswith("ok/") for s in statuses if s)
    assert counts == {0.5: 4, 0.0: 60}
    from nova.config import ConfigError

    with pytest.raises(ConfigError, match="odometry_window_s"):
        NovaConfig.from_dict({"pipeline": {"odometry_window_s": 1.5}})


def test_depth_odometry_pair_ends_once_the_drone_has_moved_far_enough():
    """At speed a 0.7 s pair moves farther than a corridor's walls are deep (frame 0's points leave frame 1's view):
    the pair ends once ‖v_W‖·Δt reaches odometry_max_displacement_m, but not before odometry_min_window_s."""
    world, q = FakeWorld(), np.array([1.0, 0, 0, 0])

    def pair_frames(speed, max_disp):
        cfg = NovaConfig.from_dict({"pipeline": {"odometry_max_displacement_m": max_disp}})
        pl = Pipeline(cfg, FakeDetector(), FakeMono(), kernels=FakeKernels(), estimator=FakeEstimator(),
                      controller=FakeController(6.0, 0.0), odometry=RecordingOdometry())
        pl.world_velocity.x[:3] = [speed, 0.0, 0.0]  # the IMU below reads exactly gravity: v_W stays
        ends = []
        for k in range(43):
            t = k / 30.0
            for j in range(7):
                pl.on_imu(ImuSample(t - (6 - j) * 0.005, np.array([0.0, 0.0, 9.81]), np.zeros(3)))
            pl.on_attitude(t, q)
            if pl.on_frame(world.observe(t, np.array([-8.0, 0.0, 1.0]), q)).odometry:
                ends.append(k)
        return ends, pl.odometry.calls

    ends, calls = pair_frames(6.0, 1.25)  # 1.25 m / 6 m/s = 0.21 s → every 7th frame (0.233 s)
    assert ends == [7, 14, 21, 28, 35, 42]
    assert calls[1] == pytest.approx([6.0 * 7 / 30.0, 0.0, 0.0], abs=1e-3)
    assert pair_frames(30.0, 1.25)[0] == list(range(3, 43, 3))  # 0.04 s of motion, held to the 0.1 s minimum
    assert pair_frames(6.0, None)[0] == [21, 42]  # the window alone: 0.7 s
    assert pair_frames(0.5, 1.25)[0] == [21, 42]  # slow: the window ends it first


def _trail_goal(**reference):
    data = NovaConfig().model_dump(mode="json")
    data["control"]["reference"].update({"goal": "trail", **reference})
    return TrailGoal(NovaConfig.from_dict(data).control.reference, d_safe_m=6.0)


def test_trail_goal_turns_toward_the_trail_rate_limited_and_within_the_angle_of_the_line_of_sight():
    goal = _trail_goal(trail_max_angle_deg=30.0, trail_turn_rate_deg_s=45.0, trail_max_odometry_age_s=1.5)
    # The target came from the south (−y) and is now at T's origin; the drone is 6 m west of it (LOS bearing 180°).
    p_T = np.array([-6.0, 0.0, 0.0])
    for i, y in enumerate(np.arange(-10.0, 0.01, 0.1)):
        goal.observe(0.02 * i, p_T + np.array([0.0, -y, 0.0]), np.zeros(3), recent=True)  # target at (0, y) in W
    assert goal.trail.bearing(goal.d_safe_m) == pytest.approx(np.array([0.0, -1.0]), abs=1e-9)
    std = 0.5  # the world-velocity filter's initial horizontal std (m/s)

    def deg(b):
        return math.degrees(math.atan2(b.bearing_T[1], b.bearing_T[0])) % 360.0

    def at(g, t, v_std=std):
        return g.bearing(t, p_T, t - 0.5, v_std)  # the depth odometry corrected v_W 0.5 s ago

    assert deg(at(goal, 0.0)) == pytest.approx(180.0)  # first tick: no turn yet
    assert deg(at(goal, 0.4)) == pytest.approx(198.0)  # 0.4 s at 45°/s toward the trail
    b = at(goal, 2.0)
    assert deg(b) == pytest.approx(210.0) and b.angle_rad == pytest.approx(math.radians(30.0))  # clamped at 30°
    # No odometry correction for 2 s (> trail_max_odometry_age_s): the trail is IMU dead reckoning, back to the LOS.
    assert deg(goal.bearing(2.2, p_T, 0.2, std)) == pytest.approx(201.0)
    assert deg(goal.bearing(3.0, p_T, 0.2, std)) == pytest.approx(180.0)
    assert deg(goal.bearing(3.1, p_T, None, std)) == pytest.approx(180.0)  # never corrected
    assert deg(at(goal, 3.5)) == pytest.approx(198.0)  # corrected again: toward the trail
    wide = _trail_goal(trail_max_angle_deg=120.0, trail_max_odometry_age_s=1.5)
    wide.trail = copy.deepcopy(goal.trail)
    at(wide, 0.0)
    assert at(wide, 5.0).bearing_T == pytest.approx(np.array([0.0, -1.0]), abs=1e-9)
    # Without a trail beyond d_safe (it aged out: the target stopped) the goal turns back to the line of sight.
    goal.trail.reset()
    assert deg(at(goal, 3.7)) == pytest.approx(189.0)
    assert deg(at(goal, 5.0)) == pytest.approx(180.0)
    # A world-velocity filter that cannot place v_W horizontally (std above trail_max_velocity_std_mps, 1 m/s,
    # e.g. a ground plane seen from above): back to the line of sight although a pair was just applied.
    assert at(wide, 5.5).bearing_T == pytest.approx(np.array([0.0, -1.0]), abs=1e-9)  # the trail is still there
    assert deg(at(wide, 6.5, v_std=2.0)) == pytest.approx(225.0)  # 90° off the LOS → 45° in 1 s at 45°/s
    assert deg(at(wide, 7.5, v_std=2.0)) == pytest.approx(180.0)
    # With trail_max_horizontal_age_s set (opt-in, 5 s): pairs that corrected only the vertical (a ground plane seen
    # from above) for longer than that put the goal back on the line of sight, although a pair was just applied.
    h = _trail_goal(trail_max_angle_deg=120.0, trail_max_horizontal_age_s=5.0, trail_max_odometry_age_s=1.5)
    h.trail = copy.deepcopy(wide.trail)
    assert deg(h.bearing(8.5, p_T, 8.0, std, 7.0)) == pytest.approx(180.0)  # first tick
    assert deg(h.bearing(9.5, p_T, 9.0, std, 7.0)) == pytest.approx(225.0)  # placed 2.5 s ago: toward the trail
    assert deg(h.bearing(10.5, p_T, 10.0, std, 7.0)) == pytest.approx(270.0)  # 3.5 s ago: on it
    assert deg(h.bearing(11.5, p_T, 11.0, std, 4.0)) == pytest.approx(225.0)  # 7.5 s ago: turning back
    assert deg(h.bearing(12.5, p_T, 12.0, std, None)) == pytest.approx(180.0)  # never placed
    assert deg(wide.bearing(8.5, p_T, 8.0, std, None)) == pytest.approx(225.0)  # the default does not check it: toward the trail
    seed = _trail_goal(goal="line_of_sight")
    seed.trail = wide.trail
    assert at(seed, 0.0).bearing_T is None
    # The default is the trail: without a trail yet, its bearing is the line of sight (not None).
    default = Pipeline(NovaConfig(), detector=None, relative_disparity=None)
    assert NovaConfig().control.reference.goal == "trail"
    assert default.goal.bearing(0.0, p_T, None, std).bearing_T == pytest.approx(np.array([-1.0, 0.0]))


def test_trail_goal_gated_across_its_bearing_reads_the_std_that_turns_the_goal():
    """trail_std_direction "across" (the default): the std gate reads v_W's std across the trail's bearing from the
    target, the direction in which an error turns the goal; "largest" reads the larger eigenvalue.
    The trail leaves the d_safe circle due south of the target (bearing −y), so "across" is x."""
    reference = NovaConfig().control.reference
    assert reference.trail_std_direction == "across"
    assert reference.trail_max_velocity_std_mps == 1.0 and reference.trail_max_odometry_age_s == 3.0
    p_T = np.array([-6.0, 0.0, 0.0])

    def flown(**reference):
        g = _trail_goal(trail_max_angle_deg=120.0, **reference)
        for i, y in enumerate(np.arange(-10.0, 0.01, 0.1)):
            g.observe(0.02 * i, p_T + np.array([0.0, -y, 0.0]), np.zeros(3), recent=True)
        return g

    along_unknown = np.diag([0.3 ** 2, 2.0 ** 2])  # v_W placed across the bearing (x), not along it (y)
    across_unknown = np.diag([2.0 ** 2, 0.3 ** 2])
    largest = 2.0

    def deg(b):
        return math.degrees(math.atan2(b.bearing_T[1], b.bearing_T[0])) % 360.0

    for cov, want in ((along_unknown, 225.0), (across_unknown, 180.0)):
        g = flown()
        g.bearing(0.0, p_T, -0.5, largest, math.inf, cov)
        assert deg(g.bearing(1.0, p_T, 0.5, largest, math.inf, cov)) == pytest.approx(want)
        assert g.velocity_std_mps == pytest.approx(0.3 if want == 225.0 else 2.0)
    # 1.2 m/s across (the realistic filter read 1.35–1.45 m/s over open ground with v_W 10 m/s off): above the
    # 1 m/s gate, where a 1σ error would move the ≈ 1 s old crossing by more than the CBF radius.
    g = flown()
    overconfident = np.diag([1.2 ** 2, 0.3 ** 2])
    g.bearing(0.0, p_T, -0.5, 1.2, math.inf, overconfident)
    assert deg(g.bearing(1.0, p_T, 0.5, 1.2, math.inf, overconfident)) == pytest.approx(180.0)
    g = flown(trail_max_velocity_std_mps=1.5)  # the default threshold follows that trail
    g.bearing(0.0, p_T, -0.5, 1.2, math.inf, overconfident)
    assert deg(g.bearing(1.0, p_T, 0.5, 1.2, math.inf, overconfident)) == pytest.approx(225.0)
    g = flown(trail_std_direction="largest")  # the larger eigenvalue: off whatever the direction
    g.bearing(0.0, p_T, -0.5, largest, math.inf, along_unknown)
    assert deg(g.bearing(1.0, p_T, 0.5, largest, math.inf, along_unknown)) == pytest.approx(180.0)
    assert g.velocity_std_mps == largest
    g = flown()  # without the covariance: the largest std
    g.bearing(0.0, p_T, -0.5, largest)
    assert deg(g.bearing(1.0, p_T, 0.5, largest)) == pytest.approx(180.0)
    with pytest.raises(ConfigError, match="trail_std_direction"):
        NovaConfig.from_dict({"control": {"reference": {"trail_std_direction": "sideways"}}})


def test_trail_goal_follows_only_a_trail_the_velocity_error_cannot_explain():
    """trail_angle_sigmas = k: the trail's angle from the line of sight is followed only beyond atan(k σ_v a / d_safe),
    a the age of the d_safe crossing: what σ_v held since the target passed there moves the crossing across. A
    trail 5° off the line of sight (a straight road and a velocity error) leaves the goal on the line of sight; a
    corner's 90° is followed whole."""
    p_T = np.array([-6.0, 0.0, 0.0])  # the drone 6 m west of the target (LOS bearing 180°)

    def goal_after(direction_deg, k, v_std, t=2.0):
        goal = _trail_goal(trail_max_angle_deg=120.0, trail_turn_rate_deg_s=3600.0, trail_angle_sigmas=k)
        u = np.array([math.cos(math.radians(direction_deg)), math.sin(math.radians(direction_deg)), 0.0])
        for i, s in enumerate(np.arange(10.0, -0.01, -0.1)):  # 5 m/s toward T's origin: it passed 6 m at 0.8 s
            goal.observe(0.02 * i, p_T - s * u, np.zeros(3), recent=True)
        goal.bearing(t - 0.05, p_T, t - 0.5, v_std)  # the first tick holds the angle; the next may turn 180°
        b = goal.bearing(t, p_T, t - 0.5, v_std)
        assert goal.trail.crossing(6.0)[1] == pytest.approx(0.8, abs=1e-6)
        return math.degrees(b.angle_rad)

    # σ_v 0.5 m/s held over the crossing's 1.2 s: 0.6 m at 1 σ, atan(1.2 / 6) = 11.3° at k = 2.
    assert goal_after(185.0, 0.0, 0.5) == pytest.approx(5.0, abs=1e-6)  # off: the trail's angle
    assert goal_after(185.0, 2.0, 0.5) == 0.0  # 5° < 11.3°: on the line of sight
    assert goal_after(175.0, 2.0, 0.5) == 0.0  # either side
    assert goal_after(168.0, 2.0, 0.5) == pytest.approx(-12.0, abs=1e-6)  # 12° > 11.3°: followed
    assert goal_after(185.0, 2.0, 0.1) == pytest.approx(5.0, abs=1e-6)  # σ_v 0.1: 2.3°, followed
    assert goal_after(270.0, 2.0, 0.5) == pytest.approx(90.0, abs=1e-6)
    assert goal_after(90.0, 2.0, 0.5) == pytest.approx(-90.0, abs=1e-6)
    # An older crossing has drifted further: at 3 s (2.2 s old) the same σ_v moves it atan(2.2 / 6) = 20.1°.
    assert goal_after(165.0, 2.0, 0.5) == pytest.approx(-15.0, abs=1e-6)
    assert goal_after(165.0, 2.0, 0.5, t=3.0) == 0.0


def test_horizontal_velocity_std_of_the_world_velocity_filter():
    """What the pipeline passes to the trail goal: the larger std of v_W in the horizontal plane."""
    pl = Pipeline(NovaConfig(), detector=None, relative_disparity=None)
    wv = pl.world_velocity
    assert wv.horizontal_std() == pytest.approx(0.5)  # the initial std
    wv.P[0, 1] = wv.P[1, 0] = 0.2
    wv.P[1, 1] = 2.0 ** 2
    assert wv.horizontal_std() == pytest.approx(math.sqrt(0.5 * 4.25 + math.hypot(0.5 * 3.75, 0.2)))


class RaisingDetector(FakeDetector):
    """A detector that fails on some frames (an onnxruntime error, a driver fault)."""

    def __init__(self, fail_on):
        super().__init__()
        self.fail_on = set(fail_on)

    def detect(self, frame, crop):
        if len(self.calls) in self.fail_on:
            self.calls.append(tuple(crop))
            raise RuntimeError("the execution provider failed")
        return super().detect(frame, crop)


def test_a_detector_that_raises_is_a_missed_frame_counted_and_logged_once(caplog):
    world = FakeWorld()
    det = RaisingDetector(fail_on={5, 6, 7})
    pl = fake_pipeline(CFG, det, FakeMono(), PipelineSettings(seed_frames=3))
    q = np.array([1.0, 0, 0, 0])
    p_W = np.array([-8.0, 0.0, 1.0])
    reports = []
    with caplog.at_level("WARNING", logger="nova.pipeline.pipeline"):
        for k in range(12):
            pl.on_attitude(k / 30, q)
            reports.append(pl.on_frame(world.observe(k / 30, p_W, q)))
    assert pl.counters["detector_errors"] == 3
    assert [r.reason for r in reports[5:8]] == ["detector failed: RuntimeError: the execution provider failed"] * 3
    assert all(not r.accepted and not r.detections for r in reports[5:8])
    assert reports[8].accepted and reports[11].accepted  # the track resumes on the next good frame
    assert sum("detector failed" in r.message for r in caplog.records) == 1
    assert pl.control(12 / 30).mode == "track"


@pytest.mark.parametrize("fc_inputs", [True, False])
def test_the_world_velocity_inputs_see_the_scene_with_the_flight_controllers_attitude(fc_inputs):
    """The ground plane and the depth odometry measure the tilt error of the attitude they are given, and the
    world-velocity filter's tilt-bias state is that of the flight controller's attitude (the one it integrates the
    IMU with): a frame is therefore seen with the flight controller's latest attitude carried from its stamp to the
    frame's capture time with the gyro, not with the frame's own (the UKF's) attitude."""
    from nova.rotations import quat_mul
    from nova.sensors import ImuSample

    cfg = NovaConfig.from_dict({"pipeline": {"world_velocity": {"fc_attitude_inputs": fc_inputs}}})
    pl = Pipeline(cfg, FakeDetector(), FakeMono(), kernels=FakeKernels(), estimator=FakeEstimator(),
                  controller=FakeController(6.0, 0.0))
    rate = np.array([0.0, 0.0, 0.5])  # yawing at 0.5 rad/s
    for k in range(101):
        pl.on_imu(ImuSample(k * 0.005, np.array([0.0, 0.0, 9.81]), rate))
        if k == 60:
            q_fc = np.array([math.cos(0.15), 0.0, math.sin(0.15), 0.0])  # the FC's attitude stamped 0.3 s
            pl.on_attitude(0.3, q_fc)
    q_frame = np.array([1.0, 0.0, 0.0, 0.0])  # the frame's (UKF) attitude, deliberately different
    got = pl._world_velocity_attitude_at(0.45, q_frame)
    if not fc_inputs:
        assert np.array_equal(got, q_frame)
        return
    half = 0.5 * 0.5 * 0.15  # the gyro's yaw from 0.3 s to 0.45 s, halved
    expected = quat_mul(q_fc, np.array([math.cos(half), 0.0, 0.0, math.sin(half)]))
    assert np.allclose(got, expected, atol=1e-9) or np.allclose(got, -expected, atol=1e-9)
    assert np.array_equal(pl._world_velocity_attitude_at(5.0, q_frame), q_frame)  # outside the gyro history
