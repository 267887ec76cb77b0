"""The pipeline's frame / state split (``Pipeline.perceive`` then ``Pipeline.integrate``), which lets the onboard
runtime run the frame part without the pipeline's lock while IMU samples, attitudes and control ticks go on.

The property the runtime relies on: moving a frame's perceive before the IMU samples, attitudes and control ticks
that arrive while it runs changes nothing. A shadow pipeline (the same configuration and identically seeded
sensors) is fed a whole native mission's calls with every perceive moved as early as the runtime can run it (right
after the previous frame's integrate); its reports and commands must equal the mission pipeline's bit for bit."""

from __future__ import annotations

import copy
from collections import deque

import numpy as np
import pytest

from nova.config import NovaConfig
from nova.pipeline import Pipeline, PipelineSettings
from nova.sim.runner import make_mission_world, run_mission
from test_pipeline import Det, FakeDetector, FakeMono, FakeWorld, fake_pipeline

CFG = NovaConfig()


def _same(a, b) -> bool:
    """Exact equality of two reports' or commands' fields (arrays elementwise, NaN equal to NaN) but the solve's
    wall time."""
    for name in a.__dataclass_fields__:
        if name == "solve_us":
            continue
        x, y = getattr(a, name), getattr(b, name)
        if isinstance(x, np.ndarray) or isinstance(y, np.ndarray):
            if x is None or y is None or not np.array_equal(np.asarray(x), np.asarray(y), equal_nan=True):
                return False
        elif name == "detections":
            if [(d.box, d.confidence) for d in x] != [(d.box, d.confidence) for d in y]:
                return False
        elif x != y:
            return False
    return True


class EarlyPerceiveTwin(Pipeline):
    """The mission's pipeline, and beside it a shadow whose calls are held back until the next frame arrives; then
    the shadow perceives that frame first and gets the held calls after it, as the runtime's perception worker may
    see them."""

    def __init__(self, config, detector, mono, settings):
        shadow_sensors = copy.deepcopy(detector), copy.deepcopy(mono)  # the same seeded draws, frame by frame
        super().__init__(config, detector, mono, settings)
        self.shadow = Pipeline(config, *shadow_sensors, settings)
        self.held = deque()
        self.compared = {"frames": 0, "commands": 0, "moved_calls": 0}
        self.mismatches = []

    def on_imu(self, sample):
        super().on_imu(sample)
        self.held.append(("imu", sample))

    def on_attitude(self, t, q):
        super().on_attitude(t, q)
        self.held.append(("attitude", (t, np.array(q, dtype=float))))

    def control(self, t):
        cmd = super().control(t)
        self.held.append(("control", (t, cmd)))
        return cmd

    def on_frame(self, frame):
        rep = super().on_frame(frame)
        seen = self.shadow.perceive(frame)  # before the calls that came in since the last frame
        while self.held:
            kind, arg = self.held.popleft()
            self.compared["moved_calls"] += 1
            if kind == "imu":
                self.shadow.on_imu(arg)
            elif kind == "attitude":
                self.shadow.on_attitude(*arg)
            else:
                t, cmd = arg
                self.compared["commands"] += 1
                if not _same(self.shadow.control(t), cmd):
                    self.mismatches.append(("command", t))
        self.compared["frames"] += 1
        if not _same(self.shadow.integrate(seen), rep):
            self.mismatches.append(("frame", frame.t))
        return rep


@pytest.mark.parametrize("name", ["urban-maze", "forest-trail"])
def test_perceive_moved_before_the_imu_and_control_calls_changes_nothing(name):
    pytest.importorskip("nova.sim.world")
    world, config = make_mission_world(name, seed=3, render=False)
    twins = []

    def factory(c, det, mono, s):
        twins.append(EarlyPerceiveTwin(c, det, mono, s))
        return twins[0]

    r = run_mission(world, seed=3, duration_s=4.0, config=config, pipeline_factory=factory)
    twin = twins[0]
    assert twin.acquired and r.metrics["detection_rate"] > 0.8  # it followed: the states compared are real ones
    assert twin.compared["frames"] >= 100 and twin.compared["commands"] >= 150
    assert twin.compared["moved_calls"] >= 5 * twin.compared["frames"]  # IMU samples between frames, every frame
    assert twin.mismatches == []


def test_integrate_refuses_a_perception_that_another_frame_made_stale():
    world = FakeWorld()
    pl = fake_pipeline(CFG, FakeDetector(), FakeMono(), PipelineSettings(seed_frames=1))
    q = np.array([1.0, 0, 0, 0])
    p_W = np.array([-8.0, 0.0, 1.0])
    pl.on_attitude(0.0, q)
    first = pl.perceive(world.observe(0.0, p_W, q))
    second = pl.perceive(world.observe(1 / 30, p_W, q))
    assert pl.integrate(first).reason == "acquired"
    # second was made with the full frame, before the acquisition moved the zoom window
    with pytest.raises(ValueError, match="perceive and integrate each frame in turn"):
        pl.integrate(second)
    with pytest.raises(TypeError, match="FramePerception"):
        pl.integrate(world.observe(2 / 30, p_W, q))
    assert pl.integrate(pl.perceive(world.observe(2 / 30, p_W, q))).accepted  # the pipeline goes on


def test_a_detector_failure_is_counted_when_the_frame_is_integrated():
    """perceive touches no counter (it may run beside the control tick); the failure is counted by integrate."""

    class Raising(FakeDetector):
        def detect(self, frame, crop):
            raise RuntimeError("the execution provider failed")

    world = FakeWorld()
    pl = fake_pipeline(CFG, Raising(), FakeMono(), PipelineSettings())
    q = np.array([1.0, 0, 0, 0])
    pl.on_attitude(0.0, q)
    seen = pl.perceive(world.observe(0.0, np.array([-8.0, 0.0, 1.0]), q))
    assert seen.detector_error == "detector failed: RuntimeError: the execution provider failed"
    assert pl.counters["detector_errors"] == 0 and pl.counters["frames"] == 0
    rep = pl.integrate(seen)
    assert pl.counters["detector_errors"] == 1 and pl.counters["frames"] == 1
    assert rep.reason == seen.detector_error and not rep.accepted


# ------------------------------------------------------------------------------ occlusion-aware ranging (perceive)

def test_a_decoy_in_front_of_the_target_box_does_not_lend_it_its_depth():
    """The target's box (8 m) half covered by a nearer decoy's box (3 m): the histogram mode of the target's box is
    the decoy's depth; ranged again on its own pixels it is the target's. A duplicate box keeps its depth, a box
    all but covered by a nearer one has none."""
    from nova.pipeline.association import occlusion_aware_ranges
    from nova.pipeline.native import NativeKernels

    k = NativeKernels(CFG)
    depth = np.full((480, 640), 30.0, np.float32)
    depth[100:300, 300:360] = 8.0  # the target
    depth[60:400, 270:345] = 3.0  # the decoy in front, covering 3/4 of the target's columns
    target, decoy = Det((330.0, 200.0, 60.0, 200.0), 0.9), Det((307.5, 230.0, 75.0, 340.0), 0.8)
    ranged = [(target, k.target_depth(depth, depth, target.box)), (decoy, k.target_depth(depth, depth, decoy.box))]
    assert ranged[0][1] == pytest.approx(3.0, abs=0.15)  # the mode is the decoy's
    fixed = occlusion_aware_ranges(ranged, depth, depth, k.target_depth, 0.5)
    assert fixed[0][1] == pytest.approx(8.0, abs=0.15) and fixed[1] == ranged[1]
    duplicate = Det((331.0, 201.0, 58.0, 196.0), 0.7)
    ranged_dup = [(target, 8.0), (duplicate, 8.0)]
    assert occlusion_aware_ranges(ranged_dup, depth, depth, k.target_depth, 0.5) == ranged_dup
    depth[100:300, 300:360] = 3.0  # the decoy now covers the target's box entirely
    hidden = [(Det((330.0, 200.0, 60.0, 200.0), 0.6), 3.0), (Det((330.0, 230.0, 90.0, 340.0), 0.8), 3.0)]
    assert occlusion_aware_ranges(hidden, depth, depth, k.target_depth, 0.5)[0][1] is None
    assert occlusion_aware_ranges(ranged, depth, depth, k.target_depth, 0.5)[1] == ranged[1]


# ------------------------------------------------------------------------------ other objects beside the target

class _MissesTheTarget(FakeDetector):
    """Boxes of every labelled segment, but none of the target (label 1) on the frames in ``miss``."""

    def __init__(self, miss):
        super().__init__()
        self.miss = set(miss)

    def detect(self, frame, crop):
        k = len(self.calls)
        self.calls.append(tuple(crop))
        seg = frame.sim_truth.seg
        out = []
        for label in np.unique(seg[seg > 0]):
            if label == 1 and k in self.miss:
                continue
            ys, xs = np.nonzero(seg == label)
            out.append(Det(((xs.min() + xs.max() + 1) / 2, (ys.min() + ys.max() + 1) / 2, xs.max() + 1 - xs.min(),
                            ys.max() + 1 - ys.min()), 0.9))
        return out


@pytest.mark.parametrize("other_objects_s", [None, 0.5])
def test_a_bystander_beside_a_missed_target_is_another_object(other_objects_s):
    """A mannequin 1.2 m beside the parked target, both in view: on the frames where the detector misses the
    target, the bystander is inside the 2 m gate. Without the other objects' tracks it is taken (the identity
    switches); with them it is the other object it was on the frames before, and the target is kept."""
    from nova.sim.runner import frame_identity

    world = FakeWorld(speed=0.0, decoys=[(0.0, 1.2, 0.9)])
    settings = PipelineSettings(seed_frames=2, other_objects_s=other_objects_s)
    pl = fake_pipeline(CFG, _MissesTheTarget(miss={20, 21, 22}), FakeMono(), settings)
    q = np.array([1.0, 0, 0, 0])
    p_W = np.array([-9.0, 0.0, 1.0])
    ids, reasons = [], []
    for k in range(30):
        pl.on_attitude(k / 30, q)
        frame = world.observe(k / 30, p_W, q)
        rep = pl.on_frame(frame)
        reasons.append(rep.reason)
        ids.append(frame_identity(frame, rep.chosen.box) if rep.accepted else None)
    assert set(ids[2:20]) == {1}  # tracking the target, the bystander beside it
    if other_objects_s is None:
        assert 2 in ids[20:23]  # the bystander taken while the target is missed
    else:
        assert reasons[20:23] == ["another object"] * 3 and ids[20:23] == [None] * 3
        assert set(ids[23:]) == {1}  # the target again once it is detected


def test_other_object_tracks_continue_move_with_the_world_and_expire():
    from nova.pipeline.association import OtherObjects

    o = OtherObjects(max_age_s=0.5)
    w = np.array([-2.0, 0.0, 0.0])  # the static world moves at −2 m/s in T (the target drives at 2 m/s)
    o.update(0.0, w, [np.array([1.0, 1.0, 0.0])])
    assert np.allclose(o.predicted(0.25, w)[0], [0.5, 1.0, 0.0])
    o.update(0.25, w, [np.array([0.55, 1.0, 0.0]), np.array([5.0, 0.0, 0.0])])  # continued, and a new one
    assert len(o.tracks) == 2 and np.allclose(o.tracks[0][0], [0.55, 1.0, 0.0]) and o.tracks[0][1] == 0.25
    assert len(o.predicted(0.7, w)) == 2 and o.predicted(0.8, w) == []  # 0.5 s after their last sighting
    o.update(0.9, w, [])
    assert o.tracks == []
