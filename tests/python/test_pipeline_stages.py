"""The pipeline's stages alone, through their own typed inputs (no Pipeline, no fakes of other stages)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest

from nova.config import NovaConfig
from nova.pipeline.association import Association, resolve_parts
from nova.pipeline.camera import CameraGeometry
from nova.pipeline.hold import Hold
from nova.pipeline.messages import TrackStatus
from nova.pipeline.obstacles import Obstacles
from nova.pipeline.track import Track

CFG = NovaConfig()
CAM = CameraGeometry(CFG)
LEVEL = np.array([1.0, 0.0, 0.0, 0.0])


@dataclass(frozen=True)
class Det:
    box: tuple
    confidence: float


def _box_at(p_T, q_TB=LEVEL, size=(0.6, 1.8)):
    """The box (px) of a target of metric size `size` seen from p_T (the target at T's origin)."""
    x, y, z = CAM.pixel_of_target(np.asarray(p_T, dtype=float), q_TB)
    return (x, y, size[0] * CAM.fx / z, size[1] * CAM.fy / z), z


def test_camera_geometry_round_trips_the_target():
    p_T = np.array([-7.0, 1.5, 0.8])
    q = np.array([math.cos(0.15), 0.0, 0.0, math.sin(0.15)])
    box, z = _box_at(p_T, q)
    np.testing.assert_allclose(CAM.drone_in_T(box, z, q), p_T, atol=1e-9)
    assert CAM.metric_size(box, z) == pytest.approx((0.6, 1.8))


def test_association_seeds_by_confidence_then_gates_around_the_prediction():
    a = Association(CFG.pipeline, CAM)
    target, decoy = _box_at([-8.0, 0.0, 0.0]), _box_at([-8.0, 3.0, 0.0])
    ranged = [(Det(decoy[0], 0.6), decoy[1]), (Det(target[0], 0.9), target[1])]
    seeding = TrackStatus(acquired=False, stale=True, age_s=0.0)
    assert a.associate(ranged, CAM.full_frame(), LEVEL, seeding).chosen.detection.confidence == 0.9
    # Tracking: the nearest inside the gate wins, whatever its confidence.
    near_decoy = TrackStatus(acquired=True, stale=False, age_s=0.0, p_T_predicted=np.array([-8.0, 2.8, 0.0]))
    assert a.associate(ranged, CAM.full_frame(), LEVEL, near_decoy).chosen.detection.confidence == 0.6
    # Nothing within the 2 m gate of a fresh track; the gate grows with the time since the last update.
    far = TrackStatus(acquired=True, stale=False, age_s=0.0, p_T_predicted=np.array([-8.0, -2.5, 0.0]))
    assert a.associate(ranged, CAM.full_frame(), LEVEL, far).miss == "gated out"
    assert a.gate_m(0.2) == pytest.approx(2.6) and a.gate_m(100.0) == CFG.pipeline.gate_max_m
    older = TrackStatus(acquired=True, stale=False, age_s=0.2, p_T_predicted=np.array([-8.0, -2.5, 0.0]))
    assert a.associate(ranged, CAM.full_frame(), LEVEL, older).chosen.detection.confidence == 0.9
    # Stale: the stale gate around the last accepted position, not the drifted prediction.
    stale = TrackStatus(acquired=True, stale=True, age_s=5.0, p_T_predicted=np.array([40.0, 0.0, 0.0]),
                        p_T_last_update=np.array([-8.0, -4.0, 0.0]))
    assert a.associate(ranged, CAM.full_frame(), LEVEL, stale).chosen.detection.confidence == 0.9
    assert a.associate([], CAM.full_frame(), LEVEL, stale).miss == "no detection"
    assert a.associate([(Det(target[0], 0.9), None)], CAM.full_frame(), LEVEL, stale).miss == "no depth"


def test_seeding_needs_consistent_positions_and_the_size_is_learned():
    a = Association(CFG.pipeline, CAM)  # seed_frames 2, consistency 1.5 m
    assert not a.seed(np.array([-8.0, 0.0, 0.0]))
    assert not a.seed(np.array([-8.0, 2.0, 0.0]))  # 2 m apart
    assert a.seed(np.array([-8.0, 2.5, 0.0]))
    box, z = _box_at([-8.0, 0.0, 0.0])
    a.learn_size(box, z)
    np.testing.assert_allclose(a.target_size_m, [0.6, 1.8])
    a.learn_size((box[0], box[1], 2 * box[2], box[3]), z)
    np.testing.assert_allclose(a.target_size_m, [0.6 * 1.2, 1.8])  # smoothed (size_alpha 0.2)
    # A sliver (both sides below 0.35 × the size) is no candidate while tracking.
    sliver = (box[0], box[1], 0.3 * box[2], 0.3 * box[3])
    tracking = TrackStatus(acquired=True, stale=False, age_s=0.0, p_T_predicted=np.array([-8.0, 0.0, 0.0]))
    assert a.associate([(Det(sliver, 0.9), z)], CAM.full_frame(), LEVEL, tracking).miss == \
        "too small for the target"


def test_track_freshness():
    tr = Track(stale_after_s=0.5)
    assert not tr.acquired and tr.is_stale(0.0) and tr.recent_box(0.0) is None
    tr.acquire(1.0, (1.0, 2.0, 3.0, 4.0), np.array([-8.0, 0.0, 0.0]))
    assert tr.locked(1.4) and tr.recent_box(1.1) == (1.0, 2.0, 3.0, 4.0) and tr.recent_box(1.25) is None
    tr.accept(0.9, (5.0, 6.0, 7.0, 8.0), np.zeros(3))  # an older frame's measurement arrives late
    assert tr.t_last_update == 1.0 and tr.is_stale(1.6) and not tr.locked(1.6)
    status = tr.status(1.3, np.ones(3))
    assert status.acquired and not status.stale and status.age_s == pytest.approx(0.3)


def test_obstacles_drop_the_ground_and_the_target_and_move_at_w():
    obs = Obstacles(CFG.pipeline, CAM, min_speed_mps=0.3, max_points=10)
    pts = np.array([[-4.0, 0.0, -1.4], [-4.0, 1.0, 0.5], [-1.0, 0.5, 0.5]])  # ground, a post, the target itself
    v_W = np.array([2.0, 0.0, 0.0])
    kept = obs.frame_points(pts, ground_z_T=-1.5, v_W=v_W, latency_s=0.05)
    np.testing.assert_allclose(kept, [[-4.1, 1.0, 0.5]])
    obs.update(kept, 10.0, np.array([-6.0, 0.0, 0.0]), -v_W, v_W)
    np.testing.assert_allclose(obs.at(10.5, -v_W), [[-5.1, 1.0, 0.5]])
    assert np.array_equal(obs.ttc_velocity_C(np.zeros(3), np.array([0.1, 0.0, 0.0]), LEVEL), np.zeros(3))
    np.testing.assert_allclose(obs.ttc_velocity_C(np.zeros(3), v_W, LEVEL), [0.0, 0.0, 2.0], atol=1e-12)


def test_hold_levels_the_vehicle_within_the_thrust_band():
    hold = Hold(CFG.pipeline, CFG.control.vehicle)
    rolled = np.array([math.cos(0.1), math.sin(0.1), 0.0, 0.0])
    cmd = hold.command(3.0, np.zeros(3), rolled, "hold", None)
    assert cmd.mode == "hold" and cmd.armed and cmd.body_rates[0] < 0 and abs(cmd.body_rates[2]) < 1e-9
    band = CFG.pipeline.hold_thrust_band
    for vz in (-50.0, 50.0):
        thrust = hold.command(3.0, np.array([0.0, 0.0, vz]), LEVEL, "hold", None).thrust_N
        assert (1 - band) * hold.hover_N - 1e-9 <= thrust <= (1 + band) * hold.hover_N + 1e-9
    # "hold" turns toward the last accepted bearing (rate-limited); "fallback" keeps the yaw.
    behind_left = np.array([-8.0, -8.0, 0.0])
    assert hold.command(3.0, np.zeros(3), LEVEL, "hold", behind_left).body_rates[2] == pytest.approx(
        CFG.pipeline.hold_max_yaw_rate)
    assert abs(hold.command(3.0, np.zeros(3), LEVEL, "fallback", behind_left).body_rates[2]) < 1e-12


@pytest.mark.parametrize("v", [[0.5, 0.0, 0.0], [30.0, -20.0, 0.0], [0.0, -3.0, 0.0]])
def test_hold_brake_is_opposite_the_velocity_and_bounded(v):
    """The brake's attitude: the thrust axis tilted against the velocity over the ground, by atan(a/g) with
    a = min(k |v|, hold_brake_accel_mps2); the command is k_att times the rotation to it."""
    s = CFG.pipeline
    hold = Hold(s, CFG.control.vehicle)
    v = np.array(v)
    rates = hold.command(3.0, v, LEVEL, "fallback", None, v_W_horizontal_std=0.1).body_rates
    tilt = np.linalg.norm(rates[:2]) / s.hold_attitude_gain
    a = min(s.hold_brake_gain * np.linalg.norm(v[:2]), s.hold_brake_accel_mps2)
    assert tilt == pytest.approx(math.atan2(a, 9.81), rel=1e-9)
    # The body-rate vector ω (B = T when level) turns e_z by ω × e_z = (ω_y, −ω_x, 0): against v.
    turn = np.array([rates[1], -rates[0]])
    assert turn @ v[:2] < 0 and abs(turn[0] * v[1] - turn[1] * v[0]) < 1e-9 * np.linalg.norm(v)
    off = Hold(s.model_copy(update={"hold_brake_accel_mps2": 0.0}), CFG.control.vehicle)
    assert np.allclose(off.command(3.0, v, LEVEL, "fallback", None, v_W_horizontal_std=0.1).body_rates, 0.0)


MERGING = CFG.pipeline.model_copy(update={"merge_overlap": 0.5})
"""The association with boxes of one object resolved (pipeline.merge_overlap, 0.5 by default since the untouched-seed
campaigns of docs/simulation.md "Step 2")."""


def _tracking_association(size=(0.6, 1.8)):
    a = Association(MERGING, CAM)
    box, z = _box_at([-8.0, 0.0, 0.0], size=size)
    a.learn_size(box, z)
    return a, TrackStatus(acquired=True, stale=False, age_s=0.0, p_T_predicted=np.array([-8.0, 0.0, -0.3]))


def test_a_split_part_over_the_whole_target_is_not_the_measurement():
    """Two boxes of the target, the whole one and its upper half (a split left over by the non-maximum
    suppression, more confident and nearer the prediction): the measurement is the whole target's."""
    a, tracking = _tracking_association()
    p_true = np.array([-8.0, 0.0, 0.0])
    (x, y, w, h), z = _box_at(p_true)
    half = (x, y - h / 4, w, h / 2)
    ranged = [(Det(half, 0.9), z), (Det((x, y, w, h), 0.7), z)]
    # Without the merging the half box is taken: its centre a quarter of the height off (0.45 m here).
    plain = Association(CFG.pipeline.model_copy(update={"merge_overlap": None}), CAM)  # no merging
    plain.target_size_m = a.target_size_m
    off = plain.associate(ranged, CAM.full_frame(), LEVEL, tracking).chosen
    assert off.detection.box == half and np.linalg.norm(off.p_T - p_true) > 0.4
    c = a.associate(ranged, CAM.full_frame(), LEVEL, tracking).chosen
    assert c.detection.box == (x, y, w, h)
    np.testing.assert_allclose(c.p_T, p_true, atol=1e-9)


def test_two_stacked_parts_are_measured_as_their_union_and_a_duplicate_as_the_confident_box():
    a, tracking = _tracking_association()
    p_true = np.array([-8.0, 0.0, 0.0])
    (x, y, w, h), z = _box_at(p_true)
    top, bottom = (x, y - h * 0.3, w, h * 0.4), (x, y + h * 0.2, w, h * 0.6)  # the cut at 40 % of the height
    c = a.associate([(Det(bottom, 0.6), z), (Det(top, 0.8), z + 0.2)], CAM.full_frame(), LEVEL, tracking).chosen
    assert c.detection.parts == 2 and c.detection.confidence == 0.8
    np.testing.assert_allclose(c.detection.box, (x, y, w, h), atol=1e-9)
    np.testing.assert_allclose(c.p_T, p_true, atol=1e-9)  # at the larger part's depth
    dup = (x + 0.1 * w, y - 0.1 * h, 0.95 * w, 0.95 * h)
    c = a.associate([(Det(dup, 0.5), z), (Det((x, y, w, h), 0.75), z)], CAM.full_frame(), LEVEL, tracking).chosen
    assert c.detection.box == (x, y, w, h)


def test_overlapping_boxes_of_other_objects_are_not_merged():
    """A box far in front of the target (another object at another depth) and a target-sized box beside it stay
    candidates of their own; nothing is merged before the size is learnt."""
    a, tracking = _tracking_association()
    (x, y, w, h), z = _box_at([-8.0, 0.0, 0.0])
    front = (x + 0.3 * w, y, w, h)
    out = resolve_parts([(Det((x, y, w, h), 0.7), z), (Det(front, 0.9), z - 3.0), (Det(front, 0.2), None)],
                        a.target_size_m, CAM.fx, CAM.fy, 0.5, 1.0, 0.15)
    assert [d.confidence for d, _ in out] == [0.7, 0.9, 0.2]
    seeding = Association(CFG.pipeline, CAM)
    half = (x, y - h / 4, w, h / 2)
    c = seeding.associate([(Det(half, 0.9), z), (Det((x, y, w, h), 0.7), z)], CAM.full_frame(), LEVEL,
                          TrackStatus(acquired=False, stale=True, age_s=0.0)).chosen
    assert c.detection.box == half  # seeding: the most confident, no size to compare with
    with pytest.raises(ValueError, match="target_size_m"):
        resolve_parts([], np.array([0.0, 1.8]), CAM.fx, CAM.fy, 0.5, 1.0, 0.15)
