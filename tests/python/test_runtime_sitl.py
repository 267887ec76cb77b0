"""nova run against nova sitl on loopback (ephemeral ports, real MAVLink datagrams, the TCP camera stream, wall-clock
time): the offboard handshake, no arming without --arm, each failsafe end to end (camera server killed, heartbeat
stopped, target hidden, NaN state) ending in its documented safe command, and a short mission.

The deadlines asserted are the configured ones plus a margin of a few control ticks and a camera frame (stated in
each test); the numbers (latency, jitter) are measured by `nova run`'s summary and reported in docs/runtime.md,
not asserted here."""

from __future__ import annotations

import math
import threading
import time
from collections import Counter

import numpy as np
import pytest

pytest.importorskip("pymavlink")
pytest.importorskip("mujoco")

from nova.cli import main  # noqa: E402
from nova.config import NovaConfig  # noqa: E402
from nova.runtime import OffboardSettings, Px4Offboard, ThrustModel  # noqa: E402
from nova.runtime.camera_stream import CameraStreamClient  # noqa: E402
from nova.runtime.cli import StreamRequests, build_pipeline  # noqa: E402
from nova.runtime.px4_protocol import TYPE_MASK_ATTITUDE, mavlink  # noqa: E402
from nova.runtime.px4_standin import StandInSettings  # noqa: E402
from nova.runtime.runner import Runtime  # noqa: E402
from nova.sitl import Sitl, SitlFaults  # noqa: E402

MARGIN_S = 0.5
"""Detection margin over a configured deadline: a 20 ms control tick, a 33 ms camera frame, the perception time and
the scheduling of a loaded 2-core machine (with a detector training and two simulations beside it, `nova bench
runtime` measured perception p99 ≈ 60 ms and single control-tick delays up to 280 ms, docs/runtime.md). The lower
bounds are the supervisor's logic, not timing: they are exact up to the 50 ms allowed."""


class Flight:
    """A SITL vehicle in a thread and the runtime wired as `nova run --camera sitl --fc udpout:` wires it."""

    def __init__(self, duration_s, faults=SitlFaults(), changes=None, arm=True, on_pipeline=None, listen=False,
                 standin=StandInSettings(local_position=False)):
        """``listen``: the link listens (``--fc udp:``) and the SITL sends to it, as PX4 SITL sends to the
        companion's port 14540; otherwise the link sends to the SITL's port (``--fc udpout:``)."""
        fs = NovaConfig().updated(changes or {}).runtime.failsafe
        settings = OffboardSettings(heartbeat_timeout_s=fs.heartbeat_timeout_s)
        thrust = ThrustModel.from_vehicle(NovaConfig().control.vehicle)
        self.link = Px4Offboard("udp:127.0.0.1:0", thrust, settings).start() if listen else None
        companion = self.link.local_address if listen else None
        self.sitl = Sitl("urban-maze", seed=0, fast=True, duration_s=duration_s, faults=faults, companion=companion,
                         standin=standin)
        self.result = None
        self.thread = threading.Thread(target=self._fly, daemon=True)
        self.thread.start()
        host, port = self.sitl.camera_address
        self.camera = CameraStreamClient(f"{host}:{port}").connect()
        config = NovaConfig().updated(self.camera.hello["config_updates"]).updated(changes or {})
        self.config = config
        pipeline = build_pipeline(config, self.camera.hello)
        if on_pipeline is not None:
            on_pipeline(pipeline)
        if self.link is None:
            fh, fp = self.sitl.fc_address
            self.link = Px4Offboard(f"udpout:{fh}:{fp}", thrust, settings).start()
        self.runtime = Runtime(config, pipeline, self.camera, self.link,
                               fc_time_is_sensor_clock=self.camera.hello.get("fc_time") == "sensor_clock").start()
        self.streams = StreamRequests(self.link, config).start()  # as nova run asks for its streams
        fc_imu = config.runtime.imu_source == "flight_controller"
        self.arm_error = None
        if arm:
            end = time.monotonic() + 10
            while time.monotonic() < end:
                st = self.link.status()
                if not st.heartbeat_lost and st.stream_s >= 1.25 and st.landed_state == "on_ground" and (
                        not fc_imu or self.runtime.imu_counts["fed"] > 0):
                    break
                time.sleep(0.02)
            self.runtime.arm(lambda prompt: True)

    def _fly(self):
        self.result = self.sitl.run(realtime=True, wait_for_client_s=10.0)

    def finish(self):
        self.thread.join(timeout=120)
        self.streams.stop()
        self.runtime.stop()
        self.link.close()
        self.camera.close()
        return self.result

    def injected_at(self, what):
        return next(w for _, w, name in self.sitl.injected if name == what)

    def decisions(self):
        """(monotonic time, action, reason) of each change of the supervisor's action."""
        return [(e.t_s, e.action, e.reason) for e in self.runtime.supervisor.events]

    def standin_event(self, text):
        return next((e.t_s for e in self.sitl.standin.events if text in e.text), None)


def first_after(events, t0, action):
    return next(((t, a, r) for t, a, r in events if t >= t0 and a == action), None)


class FrameReasons:
    """Each frame's (arrival wall time, capture time, accepted, reason) as the pipeline reported it: what a failing
    mission test prints, so that a rejection is told from a frame that never came."""

    def __init__(self) -> None:
        self.rows = []
        self.pipeline = None

    def __call__(self, pipeline) -> None:
        self.pipeline = pipeline
        on_frame = pipeline.on_frame

        def recorded(frame):
            rep = on_frame(frame)
            self.rows.append((time.monotonic(), float(frame.t), bool(rep.accepted), rep.reason))
            return rep

        pipeline.on_frame = recorded

    def summary(self, t_ref: float, bin_s: float = 0.5) -> str:
        """Counts of the reasons per ``bin_s`` of wall time (s relative to ``t_ref``), and the pipeline's and the UKF's
        counters."""
        bins = {}
        for wall, _, _, why in self.rows:
            bins.setdefault(math.floor((wall - t_ref) / bin_s) * bin_s, Counter())[why] += 1
        lines = [f"{b:+6.1f} s: {dict(c)}" for b, c in sorted(bins.items())]
        p = self.pipeline
        if p is not None:
            lines.append(f"pipeline counters {p.counters}; UKF counters {dict(p.estimator.ukf.counters)}")
        return "\n".join(lines)


@pytest.fixture(scope="module")
def mission():
    """A short mission (8 s of simulation, fast mode), armed with the confirmation; the link listens as for PX4
    SITL (``--fc udp:``)."""
    reasons = FrameReasons()
    f = Flight(8.0, listen=True, on_pipeline=reasons)
    f.reasons = reasons
    t_arm = time.monotonic()
    while time.monotonic() - t_arm < 5.0:  # sample the stand-in's view of the stream while in OFFBOARD
        time.sleep(0.1)
    offboard_stream_ok = f.sitl.standin.mode == "OFFBOARD"
    altitude_mid = float(f.sitl.plant.state.p_W[2])
    res = f.finish()
    return f, res, offboard_stream_ok, altitude_mid


def test_offboard_handshake_streams_setpoints_before_the_switch(mission):
    f, res, _, _ = mission
    t_first = f.sitl.standin.first_setpoint_t
    t_offboard = f.standin_event("-> OFFBOARD")
    assert t_first is not None and t_offboard is not None
    assert t_offboard - t_first >= 1.0  # PX4: more than a second of setpoints before OFFBOARD
    assert f.link.address.kind == "udp"  # the listening link heard the flight controller first
    cmds = [c for c in f.sitl.standin.commands if c[0] != mavlink.MAV_CMD_SET_MESSAGE_INTERVAL]  # stream rates
    assert cmds[:2] == [(mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_RESULT_ACCEPTED),
                        (mavlink.MAV_CMD_COMPONENT_ARM_DISARM, mavlink.MAV_RESULT_ACCEPTED)]
    assert f.standin_event("armed") >= t_offboard


def test_short_mission_flies_end_to_end(mission):
    f, res, offboard_stream_ok, altitude_mid = mission
    m = res.metrics
    assert offboard_stream_ok  # 5 s after arming PX4 is still in OFFBOARD: no setpoint gap > COM_OF_LOSS_T
    assert altitude_mid > 1.0  # it took off
    assert m["collisions"] == 0
    assert res.extra["t_acquired"] is not None
    # 0.94-1.0 measured on this seed on a quiet machine, 0.30 with a load of 4 on 2 cores (the wall-clock loop drops
    # frames then); a broken frame path gives ≈ 0.
    assert m["detection_rate"] >= 0.1
    assert m["distance_m_min"] >= m["d_safe_m"] - 1.0
    # The failsafe's hold hovers on the controller's hover-thrust estimate (on by default), not on the model's m·g.
    est = f.runtime.pipeline.controller.hover_thrust_N
    assert est is not None and f.link.hover_thrust_N == pytest.approx(est)
    s = f.runtime.summary()
    assert s["frames_processed"] >= 0.6 * 30 * 6  # most of the ≈ 7 s of frames after connecting
    # runtime.tick_on_frame (default): processed frames start ticks (each that finds the last tick at least half a
    # period old, the others half a period after it), and the timer ticks between them.
    assert 1 <= s["control_ticks"]["frame"] <= s["frames_processed"] and s["control_ticks"]["timer"] >= 1
    # No land or hand-back while the mission streamed. Once the SITL's 8 s end, its camera stream stops, and landing
    # on that stall is the failsafe doing its job (under load the SITL's wrap-up can outlast fault_land_s before
    # finish() stops the runtime).
    t_stream_end = f.camera.last_frame_wall_s
    assert t_stream_end is not None
    ended = [(round(t - t_stream_end, 2), a, why) for t, a, why in f.decisions()
             if a in ("land", "handback") and t <= t_stream_end]
    assert ended == [], f"{ended}\n{f.reasons.summary(t_stream_end)}"


def test_a_short_mission_on_the_flight_controllers_imu():
    """runtime.imu_source: flight_controller: the pipeline runs on PX4's HIGHRES_IMU (asked for at imu.rate_hz),
    the camera stream's own samples are left out, and the mission flies as on the camera's."""
    f = Flight(8.0, listen=True, changes={"runtime": {"imu_source": "flight_controller"}})
    res = f.finish()
    s = f.runtime.summary()
    assert f.streams.results == {"ATTITUDE_QUATERNION": "accepted", "HIGHRES_IMU": "accepted"}
    n = s["imu_samples"]
    # ≈ 200 Hz for the ≈ 8 s flown; the camera's samples all left out, none fed twice
    assert n["fed"] >= 0.5 * 200 * 6 and n["camera_ignored"] >= 0.5 * 200 * 6 and n["fc_out_of_order"] == 0
    assert n["fed"] <= f.link.imu_received
    m = res.metrics
    assert m["collisions"] == 0 and res.extra["t_acquired"] is not None
    assert float(np.max(res.trace["p_W"][:, 2])) > 1.0  # it took off
    assert m["distance_m_min"] >= m["d_safe_m"] - 1.0


def test_no_arming_without_arm():
    f = Flight(3.0, arm=False, changes={"runtime": {"tick_on_frame": False}})
    time.sleep(2.5)
    st = f.link.status()
    sp = f.sitl.standin.latest_setpoint
    res = f.finish()
    s = f.runtime.summary()
    assert s["frames_processed"] >= 1 and s["control_ticks"]["frame"] == 0  # runtime.tick_on_frame off: the timer
    # no DO_SET_MODE, no ARM: nothing but setpoints, heartbeats and the attitude stream's rate
    assert f.sitl.standin.commands == [(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAV_RESULT_ACCEPTED)]
    assert not f.sitl.standin.armed and f.sitl.standin.mode == "LOITER"
    assert st.setpoint == "idle" and sp is not None and sp.thrust == 0.0
    assert res.metrics["speed_kmh_max"] < 1.0  # it never left the ground


def test_nova_run_cli_refuses_yes_without_arm(capsys):
    assert main(["run", "--camera", "sitl:127.0.0.1:1", "--fc", "udp:127.0.0.1:0", "--yes"]) == 2
    assert "--yes answers the arming confirmation: it needs --arm" in capsys.readouterr().err
    assert main(["run", "--camera", "realsense", "--fc", "udp:127.0.0.1:0"]) == 2  # no device here, or no pyrealsense2
    err = capsys.readouterr().err
    assert "RealSense: 0 devices connected" in err or "needs pyrealsense2" in err
    assert main(["run", "--camera", "sitl:127.0.0.1:1", "--fc", "tcp:1.2.3.4:5"]) == 2
    assert "fc address" in capsys.readouterr().err


def test_nova_run_cli_without_arm_against_sitl(capsys):
    sitl = Sitl("urban-maze", seed=0, fast=True, duration_s=3.0)
    th = threading.Thread(target=lambda: sitl.run(realtime=True, wait_for_client_s=10.0), daemon=True)
    th.start()
    (ch, cp), (fh, fp) = sitl.camera_address, sitl.fc_address
    assert main(["run", "--camera", f"sitl:{ch}:{cp}", "--fc", f"udpout:{fh}:{fp}", "--duration", "2"]) == 0
    th.join(timeout=30)
    out = capsys.readouterr().out
    assert "not arming (no --arm)" in out and '"armed_by_nova": false' in out
    # nothing but setpoints, heartbeats and the attitude stream's rate (runtime.attitude_rate_hz): no mode, no arm
    assert sitl.standin.commands == [(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAV_RESULT_ACCEPTED)]
    assert not sitl.standin.armed


def test_nova_run_cli_on_the_flight_controllers_imu_against_sitl(capsys):
    import json

    sitl = Sitl("urban-maze", seed=0, fast=True, duration_s=3.0)
    th = threading.Thread(target=lambda: sitl.run(realtime=True, wait_for_client_s=10.0), daemon=True)
    th.start()
    (ch, cp), (fh, fp) = sitl.camera_address, sitl.fc_address
    assert main(["run", "--camera", f"sitl:{ch}:{cp}", "--fc", f"udpout:{fh}:{fp}", "--duration", "2",
                 "--imu", "fc"]) == 0
    th.join(timeout=30)
    out = capsys.readouterr().out
    summary = json.loads(out[out.index("{"):])
    assert summary["imu_source"] == "flight_controller"
    assert summary["fc_streams"] == {"ATTITUDE_QUATERNION": "accepted", "HIGHRES_IMU": "accepted"}
    assert summary["imu_samples"]["fed"] > 100 and summary["imu_samples"]["camera_ignored"] > 100
    assert main(["run", "--camera", "replay:nowhere", "--fc", "replay", "--imu", "fc"]) == 2
    assert "leave --imu fc out" in capsys.readouterr().err


def test_arming_is_refused_without_the_flight_controllers_imu(capsys):
    """runtime.imu_source: flight_controller and no HIGHRES_IMU fed within arm_wait_s: nova run does not arm."""
    from types import SimpleNamespace

    from nova.runtime.cli import _arm

    config = NovaConfig().updated({"runtime": {"imu_source": "flight_controller", "arm_wait_s": 0.2}})
    st = SimpleNamespace(heartbeat_lost=False, stream_s=5.0, landed_state="on_ground")
    link = SimpleNamespace(status=lambda: st, settings=OffboardSettings(), imu_received=0)
    armed = []
    runtime = SimpleNamespace(imu_counts={"fed": 0, "fc_before_clock": 0}, arm=armed.append)
    streams = SimpleNamespace(fc_imu=True, results={"HIGHRES_IMU": "MAV_CMD_SET_MESSAGE_INTERVAL refused: DENIED"})
    assert _arm(runtime, link, config, True, streams) == 3 and armed == []
    err = capsys.readouterr().err
    assert "no IMU sample from the flight controller" in err and "DENIED" in err and "nothing was sent" in err


FAST = {"runtime": {"failsafe": {"fault_land_s": 1.5, "heartbeat_timeout_s": 1.0}}}


def test_camera_server_killed_holds_then_lands():
    """The SITL's flight controller, as NOVA's drone, has no local position estimate and refuses Land: NOVA
    descends itself on PX4's barometric climb rate, idles on the ground and disarms."""
    f = Flight(12.0, SitlFaults(camera_stop_s=4.0), changes=FAST)  # disarmed ≈ 9.2 s measured
    res = f.finish()
    cfg = f.config.runtime.failsafe
    t_kill = f.injected_at("camera-stop")
    # the stream carried both; a hold already in effect at the kill (the target lost under load) changes its cause
    hold = next((d for d in f.decisions() if d[0] >= t_kill and d[1] == "hold" and ("camera" in d[2] or "imu" in d[2])),
                None)
    assert hold is not None and hold[0] - t_kill <= cfg.camera_timeout_s + MARGIN_S, f.decisions()
    land = first_after(f.decisions(), t_kill, "land")
    assert land is not None and land[0] - t_kill <= cfg.camera_timeout_s + cfg.fault_land_s + MARGIN_S
    t_land = f.standin_event("LAND refused")
    assert t_land is not None and t_land - land[0] <= 0.5  # one command round trip
    assert res.metrics["collisions"] == 0
    # the descent: ≈ descent_speed_mps on the way down, then the vehicle disarmed on the ground
    t_disarm = f.standin_event("disarmed")
    assert t_disarm is not None and f.runtime.gate.disarm_accepted and not res.trace["armed"][-1]
    z, vz, t = res.trace["p_W"][:, 2], res.trace["v_W"][:, 2], res.trace["t"]
    t_sim_land = next(t for t, _, w in f.sitl.injected if w == "camera-stop") + (land[0] - t_kill)
    going_down = (t > t_sim_land + 1.0) & (z > 0.4)
    assert going_down.any() and np.all(vz[going_down] < -0.3) and np.all(vz[going_down] > -1.2)
    # The hold is open loop in height on the hover-thrust estimate as it stood before the stall: it stays level
    # (≈ 0.15 m measured). The estimate once fused the stalled IMU's last sample against the commands sent since and
    # the hold climbed 6-26 m at up to 18 m/s.
    t_sim_kill = next(t for t, _, w in f.sitl.injected if w == "camera-stop")
    assert z[t >= t_sim_kill].max() - np.interp(t_sim_kill, t, z) < 1.0


def test_camera_server_killed_mid_chase_brakes_to_rest():
    """The camera server's stream carries the IMU too (as a D455's does): killed at 10 s, at ≈ 6.4 m/s down the
    maze's first street, the link's hold brakes on the last velocity estimate carried forward by PX4's attitude
    (nova.runtime.brake), down to 2σ of that estimate along its direction (σ 0.9-1.25 m/s measured there: the
    street's walls place v_W across, not along): 0.6-1.1 m/s 2.5 s after the kill. Held level it coasted on:
    3.7 m/s then (brake_accel_mps2 = 0), at rest 23.3 m on."""
    f = Flight(13.0, SitlFaults(camera_stop_s=10.0))
    res = f.finish()
    t_kill = next(t for t, _, w in f.sitl.injected if w == "camera-stop")
    t, v = res.trace["t"], res.trace["v_W"]
    i, j = np.searchsorted(t, t_kill), np.searchsorted(t, t_kill + 2.5)
    v0 = float(np.linalg.norm(v[i, :2]))
    assert v0 > 4.0 and j < len(t)  # the premise: the drone was chasing
    land = first_after(f.decisions(), f.injected_at("camera-stop"), "land")
    assert land is None or land[0] - f.injected_at("camera-stop") > 2.5  # Land mode (fault_land_s 3 s) comes later
    s_star = max(0.3, f.config.runtime.failsafe.brake_sigmas * f.runtime.brake.std)
    assert s_star < 0.5 * v0  # the premise: the estimate knew the velocity along the street
    # the brake reaches s* within ≈ 0.25 s (imu_timeout_s) + 0.3 s (the tilt) + (v0 − s*) / 3 m/s² ≈ 2 s
    assert np.linalg.norm(v[j, :2]) < s_star + 0.5
    assert res.metrics["collisions"] == 0


def test_heartbeat_lost_holds_then_lands():
    f = Flight(7.5, SitlFaults(heartbeat_stop_s=3.0), changes=FAST)
    f.finish()
    t_stop = f.injected_at("heartbeat-stop")
    hold = first_after(f.decisions(), t_stop, "hold")
    # PX4's last heartbeat came up to 1 s (its period) before the stop
    assert hold is not None and "heartbeat" in hold[2] and hold[0] - t_stop <= 1.0 + MARGIN_S
    land = first_after(f.decisions(), t_stop, "land")
    assert land is not None and land[0] - hold[0] <= 1.5 + MARGIN_S and land[0] - hold[0] >= 1.5 - 0.05
    assert f.standin_event("LAND refused") is not None  # commands still get through without heartbeats


def test_the_flight_controllers_imu_stopping_holds_then_lands():
    """runtime.imu_source: flight_controller and PX4's HIGHRES_IMU stops at 3 s (the camera's own stream goes on,
    and is not used): the IMU-stall failsafe holds within imu_timeout_s, then lands at fault_land_s."""
    changes = {"runtime": {"imu_source": "flight_controller", "failsafe": FAST["runtime"]["failsafe"]}}
    f = Flight(8.0, SitlFaults(fc_imu_stop_s=3.0), changes=changes, listen=True)
    res = f.finish()
    cfg = f.config.runtime.failsafe
    t_stop = f.injected_at("fc-imu-stop")
    hold = next((d for d in f.decisions() if d[0] >= t_stop and d[1] == "hold" and "imu" in d[2]), None)
    assert hold is not None and hold[0] - t_stop <= cfg.imu_timeout_s + MARGIN_S, f.decisions()
    assert hold[0] - t_stop >= cfg.imu_timeout_s - 0.05  # not before its timeout (the camera's samples do not count)
    land = first_after(f.decisions(), t_stop, "land")
    assert land is not None and land[0] - t_stop <= cfg.imu_timeout_s + cfg.fault_land_s + MARGIN_S
    assert f.standin_event("LAND refused") is not None
    assert res.metrics["collisions"] == 0


def test_target_hidden_for_3_s_holds_within_hold_s():
    f = Flight(9.0, SitlFaults(hide_target=(4.0, 7.0)))
    res = f.finish()
    cfg = f.config.runtime.failsafe
    t_hide = f.injected_at("hide-target")
    hold = first_after(f.decisions(), t_hide, "hold")
    assert hold is not None and "target lost" in hold[2]
    assert hold[0] - t_hide <= cfg.hold_s + MARGIN_S  # the last accepted frame was at most one frame before
    sp_hold = [d for d in f.decisions() if d[0] >= hold[0]]
    land = first_after(sp_hold, hold[0], "land")
    # the lost action only after land_s without the target (3 s hidden < land_s = 5 s: re-acquired or not yet)
    assert land is None or land[0] - t_hide >= cfg.land_s - 0.05
    assert res.metrics["collisions"] == 0


def test_nan_state_holds_at_once_then_lands():
    injected = {}

    def poison(pipeline):
        est = pipeline.estimator
        original = est.state

        def state():
            p, v, q, w = original()
            if "t" not in injected and pipeline.world_velocity.t is not None and pipeline.world_velocity.t >= 4.0:
                injected["t"] = time.monotonic()
            if "t" in injected:
                return np.full(3, np.nan), v, q, w
            return p, v, q, w

        est.state = state

    f = Flight(7.5, changes=FAST, on_pipeline=poison)
    res = f.finish()
    t0 = injected["t"]
    hold = first_after(f.decisions(), t0, "hold")
    assert hold is not None and hold[0] - t0 <= MARGIN_S  # the next control tick (20 ms) or frame
    assert any(k in hold[2] for k in ("nmpc", "exception"))
    land = first_after(f.decisions(), t0, "land")
    assert land is not None and 1.5 - 0.05 <= land[0] - hold[0] <= 1.5 + MARGIN_S
    assert f.standin_event("LAND refused") is not None  # PX4 without a local position; NOVA descends itself
    assert res.metrics["collisions"] == 0
