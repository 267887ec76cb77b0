"""The collision post-mortem (nova.sim.postmortem): episodes, the obstacle's track among the NMPC's points, the
classification, the CBF rows, the files; a closed-loop run into a pole and a clean one."""

from __future__ import annotations

import json
import math
from types import SimpleNamespace

import numpy as np
import pytest
from test_pipeline import CFG, FakeDetector, FakeMono, FakeWorld, fake_pipeline

pytest.importorskip("nova.sim.world")

from nova.rotations import rotation_matrix  # noqa: E402
from nova.sim.config import SimConfig  # noqa: E402
from nova.sim.postmortem import FlightRecorder, analyse, cbf_rows, find_episodes, write_postmortem  # noqa: E402
from nova.sim.runner import run_mission  # noqa: E402
from nova.sim.world.primitives import PrimitiveBuilder  # noqa: E402

SIM = SimConfig()
HOVER_U = math.sqrt(CFG.control.vehicle.mass_kg * 9.81 / (4 * CFG.control.vehicle.k_tau))


def _poles(cylinders):
    b = PrimitiveBuilder()
    for x, y, r, h in cylinders:
        b.cylinder(x, y, r, 0.0, h, (0.5, 0.5, 0.5, 1.0), category="pole")
    return b.build()


class PoleWorld(FakeWorld):
    """FakeWorld with what the post-mortem reads of a world: its obstacles as primitives, the camera and its pose.
    ``hidden`` poles are in the true geometry (clearance, obstacles) but not drawn: they hide neither the target
    nor anything else."""

    def __init__(self, hidden=(), **kw):
        super().__init__(**kw)
        self.hidden = [tuple(c) for c in hidden]
        self.obstacles = _poles(self.cylinders + self.hidden)
        self.decoy_parts = []
        self.camera = self.cam

    def clearance(self, p_W, t=None):
        drawn, self.cylinders = self.cylinders, self.cylinders + self.hidden
        try:
            return super().clearance(p_W, t)
        finally:
            self.cylinders = drawn

    def camera_pose(self, p_WB, q_WB):
        R = rotation_matrix(np.asarray(q_WB, dtype=float))
        return np.asarray(p_WB, dtype=float) + R @ self.t_BC, R @ self.R_BC


class PlanController:
    """Stands in for NmpcController: its last_result carries a constant-velocity plan (X, U at hover)."""

    max_obstacles = 10

    def __init__(self):
        self.last_result = None

    def command(self, t, p_T, v_T, q_TB, w_B, pixel_x, obstacles_T, obstacle_velocities_T=None):
        dt, n = CFG.control.nmpc.dt, CFG.control.nmpc.horizon
        X = np.zeros((n + 1, 13))
        for k in range(n + 1):
            X[k, :3] = p_T + v_T * k * dt
            X[k, 3:6] = v_T
            X[k, 6:10] = q_TB
        U = np.full((n, 4), HOVER_U)
        self.last_result = SimpleNamespace(ok=True, status="success", X=X, U=U, max_slack=0.0)
        return {"status": "success"}


def _fly(points_from_m=None, points_until_m=0.0, speed=10.0, yaw_after_m=None, estimate_bias=(0.0, 0.0, 0.0),
         lateral_m=0.0, t_end=3.0, pole_r=0.2):
    """A synthetic recording: the drone flies along +x at 1 m height into a pole (centre at the origin) and ends
    0.1 m inside the 0.2 m body (clearance −0.1 m), or passes it lateral_m to the side. The pipeline's points sit
    on the pole's face toward the drone while its distance is within [points_until_m, points_from_m], placed around
    an estimate that is off by estimate_bias (the recorder must use the measured offsets). After yaw_after_m the
    drone flies with its camera turned 90° to the left."""
    world = PoleWorld(cylinders=[(0.0, 0.0, pole_r, 4.0)])
    rec = FlightRecorder()
    ctl = PlanController()
    pipeline = SimpleNamespace(controller=ctl)
    rec.attach(pipeline, world, CFG, SIM)
    target_W = np.array([40.0, 0.0, 0.9])
    x_end = -(pole_r + 0.1)
    dt_c, dt_r = 0.005, 0.02
    bias = np.asarray(estimate_bias, dtype=float)
    for i in range(int(round(t_end / dt_c)) + 1):
        t = i * dt_c
        p = np.array([x_end - speed * (t_end - t), lateral_m, 1.0])
        v = np.array([speed, 0.0, 0.0])
        dist = math.hypot(p[0], p[1]) - pole_r
        yaw = math.pi / 2 if yaw_after_m is not None and dist < yaw_after_m else 0.0
        q = np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])
        state = SimpleNamespace(p_W=p, v_W=v, q_WB=q, on_ground=False)
        if i % 4 == 0:
            p_T_est = p - target_W + bias
            pts = np.zeros((0, 3))
            if points_from_m is not None and points_until_m <= dist <= points_from_m:
                face = np.array([[-pole_r, 0.0, 1.0], [-pole_r, 0.05, 1.1]])
                pts = (face - p) + p_T_est  # the measured offsets, around the estimate
            # the target stands still, so T does not move in W: a pole static in W is static in T (w = 0)
            pipeline.controller.command(t, p_T_est, v, q, np.zeros(3), None, pts,
                                        obstacle_velocities_T=np.zeros((len(pts), 3)))
            rec.on_control(t, state, SimpleNamespace(mode="track"))
        clearance = float(world.clearance(p)) - SIM.plant.drone_radius_m
        rec.on_clearance(t, clearance, state)
    return rec


def test_episodes_are_contiguous_below_the_threshold_and_merged_across_short_gaps():
    t = np.arange(0, 10, 0.005)
    c = np.full_like(t, 3.0)
    c[(t > 2) & (t < 2.4)] = 0.5
    c[(t > 2.6) & (t < 2.8)] = -0.1  # 0.2 s after the first: the same event
    c[(t > 6) & (t < 6.1)] = 0.9
    eps = find_episodes(t, c, 1.0, merge_gap_s=0.5)
    assert len(eps) == 2
    assert t[eps[0][2]] == pytest.approx(2.6, abs=0.01) and c[eps[0][2]] == -0.1
    assert t[eps[1][0]] > 6 and t[eps[1][1]] < 6.1
    only_contact = find_episodes(t, c, 0.0)
    assert len(only_contact) == 1 and t[only_contact[0][0]] > 2.6 and t[only_contact[0][1]] < 2.8


def test_a_pole_never_among_the_points_is_not_seen_and_its_reason_is_told():
    events = analyse(_fly(points_from_m=None))
    assert len(events) == 1
    e = events[0]
    assert e["kind"] == "collision" and e["clearance_m"] == pytest.approx(-0.1, abs=0.01)
    assert e["obstacle"]["label"] == "pole #0" and e["obstacle"]["contact_height_m"] == pytest.approx(1.0)
    assert e["obstacle"]["angle_from_velocity_at_entry_deg"] == pytest.approx(0.0, abs=1.0)  # head on
    assert e["obstacle"]["contact_azimuth_B_deg"] == pytest.approx(0.0, abs=1.0)  # ahead of the nose
    assert e["classification"] == "not seen"
    assert e["track"]["first_seen"] is None
    # straight ahead, in range, in the corridor: the points were simply not there
    assert e["track"]["fraction_in_corridor"] > 0.5
    assert max(e["track"]["missing_reasons_ticks"], key=e["track"]["missing_reasons_ticks"].get) == \
        "in the corridor, not selected"


def test_points_only_inside_the_braking_distance_are_seen_too_late():
    # 15 m/s: braking distance ≈ 3.1 m at the thrust limit; the pole appears at 2 m.
    events = analyse(_fly(points_from_m=2.0, speed=15.0, estimate_bias=(0.7, -0.4, 0.3)))
    e = events[0]
    f = e["track"]["first_seen"]
    assert e["classification"] == "seen too late"
    assert f["distance_m"] == pytest.approx(2.0, abs=0.35)
    assert f["braking_distance_m"] == pytest.approx(15.0 ** 2 / (2 * e["braking"]["a_max_mps2"]), rel=1e-3)
    assert f["distance_m"] < f["braking_distance_m"]
    assert f["rank"] == 0 and e["track"]["last_seen"]["t_s"] == pytest.approx(e["t_s"], abs=0.03)


def test_points_lost_when_the_camera_turns_away_are_dropped_out_of_view():
    e = analyse(_fly(points_from_m=15.0, points_until_m=6.0, yaw_after_m=6.0))[0]
    assert e["classification"] == "dropped"
    assert e["track"]["first_seen"]["distance_m"] > e["track"]["first_seen"]["braking_distance_m"]
    assert e["dropped_reason"] == "out of view"
    assert e["track"]["last_seen"]["distance_m"] == pytest.approx(6.0, abs=0.3)
    ticks = e["track"]["per_tick"]
    turned = [r for r in ticks if r["distance_m"] < 5.9]
    ahead = [r for r in ticks if 7.0 < r["distance_m"] < 15.0]
    assert turned and all(not r["in_fov"] and r["missing_reason"] == "out of view" for r in turned)
    assert ahead and all(r["in_fov"] and r["in_range"] and r["ranks"] == [0, 1] for r in ahead)


def test_points_kept_to_the_end_with_slack_mean_the_constraint_gave_way():
    e = analyse(_fly(points_from_m=15.0))[0]
    assert e["classification"] == "constraint gave way"
    assert e["cbf"]["obstacle_max_slack_last_0.5s"] > 0
    late = [r for r in e["cbf"]["ticks"] if r["t"] >= e["t_s"] - 0.5]
    assert all(r["obstacle_ranks"] == [0, 1] for r in late)
    assert max(r["obstacle_max_slack"] for r in late) == pytest.approx(e["cbf"]["obstacle_max_slack_last_0.5s"])
    assert len(e["cbf"]["ticks"]) == pytest.approx(2.0 / 0.02, abs=2)  # the last 2 s of control ticks


def test_passing_beside_a_pole_is_no_event():
    assert analyse(_fly(points_from_m=15.0, lateral_m=3.0)) == []
    rec = _fly(lateral_m=1.1)  # it ends 0.3 m before the pole, 1.1 m beside its axis: inside the 1 m CBF radius
    e = analyse(rec)
    assert len(e) == 1 and e[0]["kind"] == "clearance below the CBF radius"
    assert e[0]["centre_distance_m"] == pytest.approx(math.hypot(0.3, 1.1) - 0.2, abs=0.005)
    assert e[0]["clearance_m"] == pytest.approx(e[0]["centre_distance_m"] - SIM.plant.drone_radius_m)
    # entering the radius 1.2 m from the pole's axis, 1.1 m beside it, so 0.48 m before it: atan(1.1 / 0.48) = 66°
    # off the velocity; at the end the pole is to the right (the drone flies +x at y = +1.1)
    entry = math.degrees(math.atan2(1.1, math.sqrt(1.2 ** 2 - 1.1 ** 2)))
    assert e[0]["obstacle"]["angle_from_velocity_at_entry_deg"] == pytest.approx(entry, abs=2.0)
    assert e[0]["obstacle"]["contact_azimuth_B_deg"] == pytest.approx(-math.degrees(math.atan2(1.1, 0.3)), abs=1.0)


def test_recomputed_cbf_rows_give_the_nmpcs_max_slack():
    from nova.control import nmpc_from_config, quadrotor_params_from_config

    mpc = nmpc_from_config(CFG)
    n = CFG.control.nmpc
    x0 = np.zeros(13)
    x0[3] = 6.0
    x0[6] = 1.0
    ref = np.zeros(13)
    ref[0], ref[6] = 10.0, 1.0
    pts = np.array([[2.0, 0.0, 0.0], [2.5, 0.4, 0.2], [4.0, -0.3, 0.0]])
    w = np.tile([-1.0, 0.0, 0.0], (3, 1))
    res = mpc.solve(x0, ref, pts, obstacle_velocities_T=w)
    assert res.ok and res.max_slack > 0
    c = cbf_rows(np.asarray(res.X), np.asarray(res.U), pts, w, quadrotor_params_from_config(CFG), n.cbf_lambda,
                 n.cbf_radius_m, n.dt)
    assert c.shape == (n.horizon, 3)
    assert max(0.0, -float(c.min())) == pytest.approx(res.max_slack, rel=1e-9, abs=1e-12)


def _closed_loop(world, tmp_path, duration=7.0):
    rec = FlightRecorder()
    r = run_mission(world, seed=0, duration_s=duration, pipeline_factory=fake_pipeline, detector=FakeDetector(),
                    relative_disparity=FakeMono(), recorder=rec)
    r.write(tmp_path, plots=False)
    return r, write_postmortem(r.recording, tmp_path, plots=True)


def test_closed_loop_into_a_pole_writes_the_post_mortem(tmp_path):
    # The fake stack's controller ignores obstacles and its kernels give no points (withheld): a 0.3 m pole on the
    # follow line is hit.
    world = PoleWorld(speed=3.0, hidden=[(6.0, 0.0, 0.3, 3.0)])
    r, lines = _closed_loop(world, tmp_path)
    assert r.metrics["collisions"] >= 1
    assert len(lines) >= 1 and "not seen" in lines[0]
    doc = json.loads((tmp_path / "postmortem.json").read_text())
    e = doc["events"][0]
    assert doc["n_collisions"] >= 1 and e["kind"] == "collision"
    assert e["classification"] == "not seen" and e["obstacle"]["label"] == "pole #0"
    assert e["t_s"] == pytest.approx(float(r.log["t"][np.argmin(r.log["clearance"])]), abs=0.05)
    assert e["clearance_m"] == pytest.approx(r.metrics["min_clearance_m"], abs=1e-3)  # rounded to mm
    assert len(e["cbf"]["ticks"]) > 0  # the ticks are there, without rows (the fake controller has no plan)
    md = (tmp_path / "postmortem.md").read_text()
    assert "not seen" in md and "pole #0" in md
    assert (tmp_path / "postmortem.png").stat().st_size > 10000
    assert (tmp_path / "postmortem_1.png").exists()


def test_clean_closed_loop_writes_no_post_mortem_and_clears_an_old_one(tmp_path):
    (tmp_path / "postmortem.json").write_text("{}")  # left by an earlier run into the same DIR
    world = PoleWorld(speed=3.0, hidden=[(6.0, 3.0, 0.3, 3.0)])
    r, lines = _closed_loop(world, tmp_path, duration=5.0)
    assert r.metrics["collisions"] == 0 and r.metrics["min_clearance_m"] > 1.0
    assert lines == []
    assert not list(tmp_path.glob("postmortem*"))
    assert len(r.recording.control) == pytest.approx(5.0 * 50 + 1, abs=1)
    assert (tmp_path / "metrics.json").exists()
