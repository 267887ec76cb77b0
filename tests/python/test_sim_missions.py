"""The whole onboard stack (native kernels, UKF, NMPC, simulated detector and mono depth) in closed loop.

* the four missions in fast mode: take off, acquire, follow 10 s without collision (10.5 s runs);
* determinism of the full stack for a seed;
* a target that stops: the drone holds d_safe;
* a pole between drone and target: the CBFs keep clearance.
Short durations; skipped only where a module of the stack is not installed.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_pipeline import FakeWorld

for _mod in ("nova.control", "nova.estimation", "nova.perception", "nova.detection", "nova.depth"):
    pytest.importorskip(_mod)

from nova.config import NovaConfig  # noqa: E402
from nova.sim.runner import make_mission_world, run_mission  # noqa: E402

FOLLOW_S = 10.0


def _locked_after(r, t0):
    sel = r.log["t"] >= t0
    return float(np.mean(r.log["locked"][sel]))


@pytest.mark.parametrize("name", ["urban-maze", "forest-trail", "building-transition", "elevated-tracking"])
def test_mission_takes_off_acquires_and_follows(name):
    pytest.importorskip("nova.sim.world")
    world, config = make_mission_world(name, seed=0, render=False)
    # Acquisition happens on the first frames, so 0.5 s + 10 s covers take-off and 10 s of following. (Longer runs
    # are in docs/simulation.md: the forest target leaves the top of the view at ~10 s when the drone pitches ~40°
    # to keep up with its 54 km/h.)
    r = run_mission(world, seed=0, duration_s=0.5 + FOLLOW_S, config=config)
    m = r.metrics
    log = r.log
    acquired = [f["t"] for f in r.frames if f["reason"] == "acquired"]
    assert acquired and acquired[0] < 1.0, "target not acquired within 1 s"
    ground = log["p_W"][0, 2]
    assert log["p_W"][:, 2].max() > ground + 1.0, "did not take off"
    assert m["collisions"] == 0
    assert m["identity_switches"] == 0
    assert _locked_after(r, acquired[0]) > 0.95
    assert m["detection_rate"] > 0.85
    # Following: after the approach the horizontal distance stays near d_safe.
    late = log["t"] > 5.0
    d = np.linalg.norm((log["p_W"] - log["target_p_W"])[late, :2], axis=1)
    assert d.min() > world.d_safe_m - 1.5 and d.max() < world.d_safe_m + 6.0


def test_full_stack_is_deterministic():
    a = run_mission(FakeWorld(speed=3.0), seed=5, duration_s=3.0)
    b = run_mission(FakeWorld(speed=3.0), seed=5, duration_s=3.0)
    assert np.array_equal(a.log["p_W"], b.log["p_W"])
    assert np.array_equal(a.log["thrust_N"], b.log["thrust_N"])
    assert [f["box"] for f in a.frames] == [f["box"] for f in b.frames]


def test_target_stops_and_drone_holds_d_safe():
    world = FakeWorld(speed=4.0, stop_at=5.0, accel_time=1.5)
    r = run_mission(world, seed=0, duration_s=14.0)
    log = r.log
    late = log["t"] > 11.0
    rel = (log["p_W"] - log["target_p_W"])[late]
    d = np.linalg.norm(rel[:, :2], axis=1)
    assert np.all(np.abs(d - world.d_safe_m) < 0.5), (d.min(), d.max())
    assert np.all(np.linalg.norm(log["v_W"][late], axis=1) < 0.5)
    assert r.metrics["collisions"] == 0
    # The follower learns the target's deceleration only through the UKF's v_T: it closes in by ~1.4 m before
    # settling back (2.3 m without the 'closing' feed-forward, see the next test).
    assert r.metrics["distance_m_min"] > world.d_safe_m - 2.0


def test_closing_feedforward_reduces_the_overshoot_when_the_target_stops():
    def dmin(mode):
        data = NovaConfig().model_dump(mode="json")
        data["control"]["reference"]["disturbance_feedforward"] = mode
        world = FakeWorld(speed=4.0, stop_at=5.0, accel_time=1.5)
        return run_mission(world, seed=0, duration_s=9.0, config=NovaConfig.from_dict(data)).metrics["distance_m_min"]

    # Measured: 4.58 m with the feed-forward, 3.71 m without (d_safe 6 m).
    assert dmin("closing") > dmin("off") + 0.5


def test_obstacle_between_drone_and_target_keeps_clearance():
    """A 1.2 m post (r = 0.1 m) right on the line the drone follows at 0.9 m behind the target (its top 0.3 m above
    the drone, the target still visible above it): without the CBFs the 0.2 m body hits it; with them it keeps
    clear (over or around). The post is static in the world, so in T it moves at w = v_T − v_W: the pipeline's
    world-velocity estimate (IMU + depth odometry) gives the TTC its closing speed and the NMPC the points' velocity
    (before, with the points held static in T, the drone clipped the post: clearance −0.12 m)."""
    world = FakeWorld(speed=3.0, cylinders=[(6.0, 0.0, 0.1, 1.2)])
    r = run_mission(world, seed=0, duration_s=9.0)
    assert any(f["n_obstacles"] > 0 and f["t"] > 3.0 for f in r.frames)  # the post became obstacle points
    assert r.metrics["collisions"] == 0
    assert r.log["p_W"][-1, 0] > 6.0 + 2.0  # it went past the post
    assert r.metrics["min_clearance_m"] > 0.1, r.metrics["min_clearance_m"]
