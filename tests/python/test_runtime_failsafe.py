"""nova.runtime.failsafe: each failsafe rule on an injected clock (no sleeps), the configuration's checks, and the
gate that applies the decisions to a recording link (a test double of Px4Offboard)."""

from __future__ import annotations

import numpy as np
import pytest

from nova.config import ConfigError, FailsafeConfig, NovaConfig
from nova.pipeline import Command
from nova.runtime.failsafe import FailsafeSupervisor, SetpointGate


class Clock:
    """Integer milliseconds, so that no comparison below depends on how 0.01 s steps add up in floating point."""

    def __init__(self) -> None:
        self.ms = 100_000

    @property
    def t(self) -> float:
        return self.ms / 1000

    def advance(self, seconds: float) -> None:
        self.ms += int(round(seconds * 1000))

    def __call__(self) -> float:
        return self.t


def track_cmd(t=0.0, thrust=13.0, rates=(0.1, 0.0, 0.0), mode="track"):
    return Command(t, thrust, 0.3, np.array(rates, dtype=float), armed=True, mode=mode, nmpc_status="ok")


CFG = FailsafeConfig(hold_s=1.0, land_s=5.0, camera_timeout_s=0.5, imu_timeout_s=0.1, fault_clear_s=0.5,
                     fault_land_s=3.0)


class Healthy:
    """A supervisor fed healthy sensors every 10 ms until told otherwise."""

    def __init__(self, cfg=CFG):
        self.clock = Clock()
        self.sup = FailsafeSupervisor(cfg, clock=self.clock)
        self.camera = self.imu = self.target = True

    def run(self, seconds, cmd=None, heartbeat_lost=False, step=0.01):
        """Advance the clock, feeding what is healthy; the decisions of every 20 ms tick."""
        out = []
        for k in range(int(round(seconds / step))):
            self.clock.advance(step)
            if self.imu:
                self.sup.note_imu()
            if self.camera and k % 3 == 0:
                self.sup.note_frame()
                if self.target:
                    self.sup.note_target()
            if k % 2 == 0:
                out.append(self.sup.decide(track_cmd() if cmd is None else cmd, heartbeat_lost))
        return out


def ms(t1, t0):
    """t1 − t0 in whole milliseconds (the clock's unit)."""
    return int(round((t1 - t0) * 1000))


def actions(decisions):
    return [d.action for d in decisions]


def first(decisions, action):
    return next(d for d in decisions if d.action == action)


def test_nominal_is_track_and_idle_before_acquisition():
    h = Healthy()
    h.target = False
    assert set(actions(h.run(2.0, cmd=Command.idle(0.0)))) == {"idle"}  # target never seen: no loss clock
    h.target = True
    assert set(actions(h.run(2.0))) == {"track"}
    assert [e.action for e in h.sup.events] == ["idle", "track"]


def test_target_lost_hold_after_hold_s_then_land_after_land_s():
    h = Healthy()
    h.run(1.0)
    h.target = False
    t_lost = h.clock.t
    d = h.run(6.0)
    hold, land = first(d, "hold"), first(d, "land")
    assert 1000 <= ms(hold.t_s, t_lost) <= 1030  # the last accepted measurement ≤ 30 ms before t_lost
    assert 5000 <= ms(land.t_s, t_lost) <= 5030
    assert "target lost" in hold.reason and "land_s 5.0" in land.reason
    assert set(actions(d[d.index(land):])) == {"land"}  # latched
    h.target = True
    assert set(actions(h.run(1.0))) == {"land"}  # the runtime never takes the vehicle back by itself



def test_a_camera_stall_during_a_target_loss_hold_is_an_event_of_its_own():
    h = Healthy()
    h.run(1.0)
    h.target = False
    h.run(1.5)  # holding for the target's loss
    assert [(e.action, "target lost" in e.reason) for e in h.sup.events][-1] == ("hold", True)
    h.camera = False
    t_stall = h.clock.t
    h.run(1.0)
    stall = [e for e in h.sup.events if e.t_s >= t_stall]
    assert [e.action for e in stall] == ["hold"] and "camera" in stall[0].reason
    assert 470 <= ms(stall[0].t_s, t_stall) <= 530  # camera_timeout_s after the last frame, ≤ 30 ms before the stall

def test_target_back_before_land_s_resumes_tracking():
    h = Healthy()
    h.run(1.0)
    h.target = False
    assert "hold" in actions(h.run(2.0))
    h.target = True
    d = h.run(0.5)
    assert actions(d)[-1] == "track" and "land" not in actions(d)


def test_lost_action_mode_hands_back():
    h = Healthy(CFG.model_copy(update={"lost_action": "mode"}))
    h.run(1.0)
    h.target = False
    d = h.run(6.0)
    assert first(d, "handback").reason.startswith("target lost")


@pytest.mark.parametrize("stall, timeout", [("camera", 0.5), ("imu", 0.1)])
def test_sensor_stall_holds_within_timeout_and_lands_after_fault_land_s(stall, timeout):
    h = Healthy()
    h.run(1.0)
    setattr(h, stall, False)
    if stall == "camera":
        h.target = False  # no frames, no measurements
    t_stop = h.clock.t
    d = h.run(5.0)
    hold = first(d, "hold")
    assert 1000 * timeout <= ms(hold.t_s, t_stop) <= 1000 * timeout + 30
    assert hold.reason.startswith(stall) and f"{stall}_timeout_s" in hold.reason
    land = first(d, "land")
    if stall == "imu":  # the target is still seen: only the fault escalates, fault_land_s after its onset
        assert 1000 * (timeout + 3.0) <= ms(land.t_s, t_stop) <= 1000 * (timeout + 3.0) + 30
        assert "imu fault" in land.reason


def test_imu_back_within_fault_land_s_resumes_after_fault_clear_s():
    h = Healthy()
    h.run(1.0)
    h.imu = False
    stalled = h.run(1.0)
    assert stalled[-1].action == "hold"
    h.imu = True
    d = h.run(1.0)
    resumed = first(d, "track")
    # fault_clear_s after the last stalled tick, on the next 20 ms tick
    assert 500 < ms(resumed.t_s, stalled[-1].t_s) <= 520
    assert "land" not in actions(d)


def test_heartbeat_lost_holds_then_lands():
    h = Healthy()
    h.run(1.0)
    t0 = h.clock.t
    d = h.run(4.0, heartbeat_lost=True)
    assert d[0].action == "hold" and "heartbeat" in d[0].reason
    assert 3000 <= ms(first(d, "land").t_s, t0) <= 3030


@pytest.mark.parametrize("cmd, words", [
    (track_cmd(thrust=float("nan")), "non-finite"),
    (track_cmd(rates=(0.0, float("inf"), 0.0)), "non-finite"),
    (track_cmd(mode="fallback"), "NMPC failed"),
])
def test_bad_nmpc_result_holds_at_once(cmd, words):
    h = Healthy()
    h.run(1.0)
    d = h.run(0.1, cmd=cmd)
    assert d[0].action == "hold" and words in d[0].reason
    d = h.run(4.0, cmd=cmd)
    assert "land" in actions(d) and "nmpc fault" in first(d, "land").reason


def test_one_exception_holds_for_fault_clear_s_only():
    h = Healthy()
    h.run(1.0)
    h.sup.note_fault("exception", "perception: ValueError('boom')")
    t0 = h.clock.t
    d = h.run(1.0)
    assert d[0].action == "hold" and "ValueError('boom')" in d[0].reason
    assert 500 < ms(first(d, "track").t_s, t0) <= 530
    with pytest.raises(ValueError, match="fault kind"):
        h.sup.note_fault("gremlin", "?")


def test_repeated_exceptions_are_one_episode_that_lands():
    h = Healthy()
    h.run(1.0)
    t0 = h.clock.t
    out = []
    for _ in range(40):  # an exception every 0.1 s (< fault_clear_s): one episode
        h.sup.note_fault("exception", "control: RuntimeError()")
        out += h.run(0.1)
    assert 3000 <= ms(first(out, "land").t_s, t0) <= 3030


def test_command_none_after_a_pipeline_exception_is_hold():
    h = Healthy()
    h.run(1.0)
    h.sup.note_fault("exception", "control: KeyError()")
    assert h.sup.decide(None, False).action == "hold"


def test_config_errors_are_named():
    with pytest.raises(ConfigError, match="land_s .* must be longer than hold_s"):
        NovaConfig.from_dict({"runtime": {"failsafe": {"hold_s": 5.0, "land_s": 2.0}}})
    with pytest.raises(ConfigError, match="runtime.failsafe.camera_timeout_s"):
        NovaConfig.from_dict({"runtime": {"failsafe": {"camera_timeout_s": -1.0}}})
    with pytest.raises(ConfigError, match="runtime.failsafe.lost_action"):
        NovaConfig.from_dict({"runtime": {"failsafe": {"lost_action": "panic"}}})
    with pytest.raises(ConfigError, match="runtime.failsafe.typo: unknown key"):
        NovaConfig.from_dict({"runtime": {"failsafe": {"typo": 1}}})
    with pytest.raises(TypeError):
        FailsafeSupervisor({"hold_s": 1.0})
    assert NovaConfig().runtime.failsafe == FailsafeConfig()


class RecordingLink:
    def __init__(self, fail_land=0):
        self.calls = []
        self.fail_land = fail_land

    def send_rates(self, rates, thrust):
        self.calls.append(("rates", tuple(rates), thrust))

    def idle(self):
        self.calls.append(("idle",))

    def hold(self, accel_W=None, thrust_scale=1.0):
        if accel_W is None and thrust_scale == 1.0:
            self.calls.append(("hold",))
        else:
            self.calls.append(("hold", None if accel_W is None else tuple(accel_W), thrust_scale))

    def disarm(self, force=False):
        self.calls.append(("disarm", force))

    def land(self):
        self.calls.append(("land",))
        if self.fail_land > 0:
            self.fail_land -= 1
            raise RuntimeError("no COMMAND_ACK")

    def set_mode(self, mode):
        self.calls.append(("set_mode", mode))


def test_gate_sends_a_setpoint_on_every_tick_and_lands_once_with_retries():
    from nova.runtime.failsafe import Decision

    clock = Clock()
    link = RecordingLink(fail_land=1)
    gate = SetpointGate(link, retry_s=1.0, clock=clock)
    gate.apply(Decision(0, "track", ""), track_cmd())
    gate.apply(Decision(0, "idle", ""), Command.idle(0))
    gate.apply(Decision(0, "hold", "x"), track_cmd())
    assert link.calls == [("rates", (0.1, 0.0, 0.0), 13.0), ("idle",), ("hold",)]
    for k in range(30):  # 3 s of land ticks: a hold each tick; the first land fails, retried after retry_s
        gate.apply(Decision(0, "land", "x"), None)
        gate.join()
        clock.advance(0.1)
    assert sum(c == ("hold",) for c in link.calls) == 31
    assert link.calls.count(("land",)) == 2 and gate.command_accepted
    assert gate.command_errors == ["land: no COMMAND_ACK"]
    gate2 = SetpointGate(RecordingLink(), handback_mode="RTL", clock=clock)
    gate2.apply(Decision(0, "handback", "x"), None)
    gate2.join()
    assert gate2.link.calls == [("hold",), ("set_mode", "RTL")]


def test_target_loss_alone_keeps_the_pipelines_own_hold_faults_do_not():
    from nova.runtime.failsafe import Decision

    h = Healthy()
    h.run(1.0)
    h.target = False
    d = h.run(1.5, cmd=track_cmd(mode="hold"))
    hold = first(d, "hold")
    assert hold.pipeline_hold  # the pipeline's level hover with vertical-speed damping
    assert not first(h.run(0.1, cmd=track_cmd(mode="track")), "hold").pipeline_hold  # not in its hold: the link's
    h.sup.note_fault("exception", "perception: X")
    assert not h.sup.decide(track_cmd(mode="hold"), False).pipeline_hold  # a fault: the link's open-loop hold
    link = RecordingLink()
    SetpointGate(link).apply(Decision(0, "hold", "target lost", pipeline_hold=True), track_cmd(mode="hold"))
    SetpointGate(link).apply(Decision(0, "hold", "imu"), track_cmd(mode="hold"))
    assert link.calls == [("rates", (0.1, 0.0, 0.0), 13.0), ("hold",)]


def test_a_refused_land_is_flown_as_a_descent_then_idle_and_one_disarm_on_the_ground():
    """PX4 without a local position estimate refuses Land and stays in OFFBOARD: the gate flies the hold at the
    runtime's thrust scale (its descent), retrying the land command; on the ground idle, and disarm once after
    disarm_after_s (never forced)."""
    from nova.runtime.failsafe import Decision

    clock = Clock()
    link = RecordingLink(fail_land=100)
    gate = SetpointGate(link, retry_s=1.0, clock=clock, disarm_after_s=1.0)
    for _ in range(20):  # 2 s descending, braking
        gate.apply(Decision(0, "land", "x"), None, accel_W=[-1.0, 0.0], thrust_scale=0.93)
        gate.join()
        clock.advance(0.1)
    assert link.calls.count(("hold", (-1.0, 0.0), 0.93)) == 20 and link.calls.count(("land",)) == 2
    n = len(link.calls)
    for _ in range(25):  # on the ground
        gate.apply(Decision(0, "land", "x"), None, accel_W=[-0.5, 0.0], thrust_scale=0.93, touchdown=True)
        gate.join()
        clock.advance(0.1)
    ground = link.calls[n:]
    assert ground.count(("idle",)) == 25 and ground.count(("disarm", False)) == 1
    assert ("land",) not in ground and gate.disarm_accepted
    assert ground.index(("disarm", False)) >= 10  # after 1 s on the ground


def test_the_descent_law_holds_the_height_without_a_fresh_climb_rate():
    from nova.runtime.brake import descent_thrust_scale

    assert descent_thrust_scale(0.0, 0.1, 0.7) == pytest.approx(1.0 - 0.7 / 9.81)  # start: 0.7 m/s² down
    assert descent_thrust_scale(-0.7, 0.1, 0.7) == pytest.approx(1.0)  # at the descent speed: hover
    assert descent_thrust_scale(-3.0, 0.1, 0.7) == pytest.approx(1.15)  # falling: within the band
    assert descent_thrust_scale(3.0, 0.1, 0.7) == pytest.approx(0.85)
    for climb, age in ((float("nan"), 0.1), (0.0, 1.5), (0.0, float("inf"))):
        assert descent_thrust_scale(climb, age, 0.7) == 1.0  # unknown or stale: hold, never fall
    assert descent_thrust_scale(0.0, 0.1, 0.0) == 1.0  # descent off
