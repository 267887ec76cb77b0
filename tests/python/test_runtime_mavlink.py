"""nova.runtime: frame conversions and thrust normalisation against hand-computed cases, Px4Offboard's bytes
decoded by pymavlink's own parser, and the link against the PX4 stand-in on loopback UDP (ephemeral ports)."""

from __future__ import annotations

import math
import socket
import time

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink  # the [test] extra installs pymavlink

from nova.config.control import VehicleConfig
from nova.rotations import quat_mul, rotation_matrix
from nova.runtime import frames
from nova.runtime.px4_offboard import FlightControllerRefused, OffboardSettings, Px4Offboard
from nova.runtime.px4_protocol import PX4_MODES, px4_custom_mode, px4_mode_name
from nova.runtime.px4_standin import Px4StandIn, StandInSettings
from nova.runtime.thrust import ThrustModel
from nova.runtime.transport import parse_fc_address

D = math.radians


def same_rotation(a, b, tol=1e-12):
    a, b = np.asarray(a, float), np.asarray(b, float)
    return min(np.abs(a - b).max(), np.abs(a + b).max()) < tol


def q_axis(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    return np.concatenate([[math.cos(angle / 2)], math.sin(angle / 2) * axis])


def wait_until(pred, timeout_s=3.0):
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(0.005)
    return pred()


# ---- frames -------------------------------------------------------------------------------------------------
def test_level_north_in_ned_is_yaw_90_in_enu():
    q_WB = frames.q_WB_from_q_NF([1.0, 0.0, 0.0, 0.0])
    assert same_rotation(q_WB, q_axis([0, 0, 1], D(90)))
    np.testing.assert_allclose(rotation_matrix(q_WB) @ [1, 0, 0], [0, 1, 0], atol=1e-15)  # nose north


def test_ned_yaw_90_east_is_enu_identity():
    q_WB = frames.q_WB_from_q_NF(q_axis([0, 0, 1], D(90)))  # PX4 yaw 90°: facing east
    assert same_rotation(q_WB, [1, 0, 0, 0])


def test_pitch_up_in_frd_is_nose_up_in_enu():
    q_NF = q_axis([0, 1, 0], D(10))  # PX4 pitch +10° facing north: nose up
    R = rotation_matrix(frames.q_WB_from_q_NF(q_NF))
    np.testing.assert_allclose(R @ [1, 0, 0], [0, math.cos(D(10)), math.sin(D(10))], atol=1e-15)
    np.testing.assert_allclose(R @ [0, 0, 1], [0, -math.sin(D(10)), math.cos(D(10))], atol=1e-15)


def test_roll_right_in_frd_lifts_the_left_side():
    R = rotation_matrix(frames.q_WB_from_q_NF(q_axis([1, 0, 0], D(10))))  # right wing down, facing north
    np.testing.assert_allclose(R @ [0, 1, 0], [-math.cos(D(10)), 0, math.sin(D(10))], atol=1e-15)  # left = west, up


def test_attitude_round_trip_and_vector_consistency():
    rng = np.random.default_rng(18)
    for _ in range(50):
        q_NF = rng.normal(size=4)
        q_NF /= np.linalg.norm(q_NF)
        q_WB = frames.q_WB_from_q_NF(q_NF)
        assert q_WB[0] >= 0
        assert same_rotation(frames.q_NF_from_q_WB(q_WB), q_NF, 1e-12)
        v_B = rng.normal(size=3)
        via_px4 = frames.enu_from_ned(rotation_matrix(q_NF) @ frames.frd_from_flu(v_B))
        np.testing.assert_allclose(rotation_matrix(q_WB) @ v_B, via_px4, atol=1e-12)


def test_body_rates_flu_vs_frd():
    np.testing.assert_array_equal(frames.frd_from_flu([0.1, 0.2, 0.3]), [0.1, -0.2, -0.3])
    np.testing.assert_array_equal(frames.flu_from_frd([0.1, -0.2, -0.3]), [0.1, 0.2, 0.3])
    # a left turn (FLU yaw rate > 0) is a negative FRD yaw rate: PX4's heading (clockwise) decreases


def test_world_vectors_ned_vs_enu():
    np.testing.assert_array_equal(frames.enu_from_ned([1.0, 2.0, 3.0]), [2.0, 1.0, -3.0])  # 1 N, 2 E, 3 down
    np.testing.assert_array_equal(frames.ned_from_enu([2.0, 1.0, -3.0]), [1.0, 2.0, 3.0])


@pytest.mark.parametrize("bad", [[1, 0, 0], [2.0, 0, 0, 0], [float("nan"), 0, 0, 0]])
def test_bad_quaternions_are_named(bad):
    with pytest.raises(ValueError, match="q_NF"):
        frames.q_WB_from_q_NF(bad)


def test_bad_vectors_are_named():
    with pytest.raises(ValueError, match="v_B must be a 3-vector"):
        frames.frd_from_flu([1.0, 2.0])
    with pytest.raises(ValueError, match="v_N must be finite"):
        frames.enu_from_ned([1.0, math.inf, 0.0])


# ---- thrust -------------------------------------------------------------------------------------------------
def test_linear_from_hover_thrust():
    m = ThrustModel.from_hover(0.5, 1.0)  # 1 kg hovering at half thrust: T_max = 2 m g
    assert m.thrust_max_N == pytest.approx(19.62)
    assert m.normalized(9.81) == pytest.approx(0.5)
    assert m.normalized(4.905) == pytest.approx(0.25)
    assert m.newtons(1.0) == pytest.approx(19.62)
    assert m.hover_normalized == pytest.approx(0.5)


def test_quadratic_and_mixed_curves():
    q = ThrustModel.from_hover(0.5, 1.0, curve_factor=1.0)  # T = T_max u²: T_max = m g / 0.25
    assert q.thrust_max_N == pytest.approx(39.24)
    assert q.normalized(39.24 * 0.09) == pytest.approx(0.3)
    assert q.hover_normalized == pytest.approx(0.5)
    h = ThrustModel(thrust_max_N=10.0, weight_N=5.0, curve_factor=0.5)  # u = 0.4: 0.5·0.4 + 0.5·0.16 = 0.28
    assert h.newtons(0.4) == pytest.approx(2.8)
    assert h.normalized(2.8) == pytest.approx(0.4)


@pytest.mark.parametrize("k", [0.0, 0.3, 1.0])
def test_thrust_round_trip_and_saturation(k):
    m = ThrustModel(thrust_max_N=20.0, weight_N=9.81, curve_factor=k)
    for t in np.linspace(0.0, 20.0, 41):
        assert m.newtons(m.normalized(float(t))) == pytest.approx(float(t), abs=1e-12)
    assert m.normalized(45.0) == 1.0
    assert m.newtons(m.hover_normalized) == pytest.approx(9.81)


def test_thrust_from_the_vehicle_model():
    v = VehicleConfig()
    m = ThrustModel.from_vehicle(v)
    assert m.thrust_max_N == pytest.approx(v.thrust_max_N)
    assert m.hover_normalized == pytest.approx(v.mass_kg * 9.81 / v.thrust_max_N)


def test_thrust_inputs_are_checked():
    m = ThrustModel.from_hover(0.5, 1.0)
    with pytest.raises(ValueError, match="thrust_N must be >= 0"):
        m.normalized(-1.0)
    with pytest.raises(ValueError, match="thrust_N must be finite"):
        m.normalized(float("nan"))
    with pytest.raises(TypeError, match="thrust_N must be a number, got bool"):
        m.normalized(True)
    with pytest.raises(TypeError, match="got str"):
        m.normalized("3")
    with pytest.raises(ValueError, match=r"normalized thrust must lie in \[0, 1\]"):
        m.newtons(1.5)
    with pytest.raises(ValueError, match="weight_N must lie in"):
        ThrustModel(thrust_max_N=10.0, weight_N=12.0)
    with pytest.raises(ValueError, match="curve_factor"):
        ThrustModel(thrust_max_N=10.0, weight_N=5.0, curve_factor=1.5)
    with pytest.raises(ValueError, match="hover_normalized"):
        ThrustModel.from_hover(1.0, 1.0)


# ---- addresses and PX4 modes --------------------------------------------------------------------------------
def test_fc_addresses():
    a = parse_fc_address("udp:127.0.0.1:14540")
    assert (a.kind, a.host, a.port, str(a)) == ("udp", "127.0.0.1", 14540, "udp:127.0.0.1:14540")
    s = parse_fc_address("serial:/dev/ttyTHS1:921600")
    assert (s.kind, s.device, s.baud) == ("serial", "/dev/ttyTHS1", 921600)


@pytest.mark.parametrize("bad, match", [
    ("udp:localhost", "must be udp:HOST:PORT"),
    ("udp::14540", "must be udp:HOST:PORT"),
    ("udp:127.0.0.1:99999", r"PORT must be an integer in \[0, 65535\]"),
    ("udpout:127.0.0.1:0", r"PORT must be an integer in \[1, 65535\]"),
    ("tcp:127.0.0.1:5760", "must be udp:HOST:PORT, udpout:HOST:PORT or serial:DEVICE:BAUD"),
    ("serial:/dev/ttyUSB0", "must be serial:DEVICE:BAUD"),
    ("serial:/dev/ttyUSB0:fast", "BAUD must be an integer"),
    ("/dev/ttyUSB0", "must be udp:HOST:PORT"),
])
def test_bad_fc_addresses_fail_before_anything_opens(bad, match):
    with pytest.raises(ValueError, match=match):
        Px4Offboard(bad, ThrustModel.from_hover(0.5, 1.0))


def test_missing_serial_device_fails_on_start():
    link = Px4Offboard("serial:/dev/nova-no-such-tty:57600", ThrustModel.from_hover(0.5, 1.0))
    with pytest.raises(ValueError, match="serial device '/dev/nova-no-such-tty' does not exist"):
        link.start()
    link.close()


def test_px4_custom_modes():
    assert px4_custom_mode("OFFBOARD") == 6 << 16
    assert px4_custom_mode("LAND") == (4 << 16) | (6 << 24)
    assert all(px4_mode_name(px4_custom_mode(name)) == name for name in PX4_MODES)


# ---- the bytes Px4Offboard sends, decoded by pymavlink ------------------------------------------------------
FAST = OffboardSettings(heartbeat_rate_hz=10.0, stream_rate_hz=50.0, setpoint_max_age_s=0.1, prestream_s=0.35,
                        heartbeat_timeout_s=0.3, ack_timeout_s=0.6)
THRUST = ThrustModel.from_hover(0.4, 1.0)


def test_recorded_byte_stream_decodes_with_pymavlink():
    rec = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rec.bind(("127.0.0.1", 0))
    rec.settimeout(0.05)
    stream = bytearray()
    try:
        with Px4Offboard(f"udpout:127.0.0.1:{rec.getsockname()[1]}", THRUST, FAST) as link:
            link.send_rates([0.1, 0.2, -0.3], 9.81)
            end = time.monotonic() + 0.4  # the command, then stale after 0.1 s: the hold setpoint
            while time.monotonic() < end:
                try:
                    stream += rec.recv(65535)
                except socket.timeout:
                    pass
            assert link.status().setpoint == "hold (stale rates)"
    finally:
        rec.close()
    parser = mavlink.MAVLink(None)  # pymavlink's own parser, strict: a bad CRC raises
    msgs = parser.parse_buffer(bytes(stream))
    kinds = {m.get_type() for m in msgs}
    # No mode change, no arming without being asked; TIMESYNC requests (tc1 = 0) at timesync_rate_hz.
    assert kinds == {"HEARTBEAT", "SET_ATTITUDE_TARGET", "TIMESYNC"}
    assert all(m.tc1 == 0 and m.ts1 > 0 for m in msgs if m.get_type() == "TIMESYNC")
    assert all((m.get_srcSystem(), m.get_srcComponent()) == (1, 191) for m in msgs)
    hb = [m for m in msgs if m.get_type() == "HEARTBEAT"]
    assert hb[0].type == mavlink.MAV_TYPE_ONBOARD_CONTROLLER and hb[0].autopilot == mavlink.MAV_AUTOPILOT_INVALID
    assert 3 <= len(hb) <= 6  # 10 Hz for 0.4 s
    sp = [m for m in msgs if m.get_type() == "SET_ATTITUDE_TARGET"]
    cmd = [m for m in sp if m.body_roll_rate != 0.0]
    assert cmd and cmd[0].type_mask == mavlink.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE
    np.testing.assert_allclose([cmd[0].body_roll_rate, cmd[0].body_pitch_rate, cmd[0].body_yaw_rate],
                               [0.1, -0.2, 0.3], rtol=1e-6)  # FLU → FRD
    assert cmd[0].thrust == pytest.approx(0.4, rel=1e-6)  # 9.81 N is the hover point
    held = sp[-1]  # no attitude heard: zero rates at hover thrust
    assert (held.body_roll_rate, held.body_pitch_rate, held.body_yaw_rate) == (0.0, 0.0, 0.0)
    assert held.thrust == pytest.approx(0.4, rel=1e-6)
    assert len(sp) >= 15  # ≥ 50 Hz streaming


# ---- against the PX4 stand-in -------------------------------------------------------------------------------
STANDIN = StandInSettings(offboard_signal_s=0.3, offboard_loss_timeout_s=0.3, heartbeat_rate_hz=20.0,
                          attitude_rate_hz=50.0, ext_sys_state_rate_hz=20.0)


@pytest.fixture
def linked():
    """(link, stand-in): Px4Offboard listening on an ephemeral port, the stand-in sending to it (PX4 SITL's
    topology), each closed at the end."""
    link = Px4Offboard("udp:127.0.0.1:0", THRUST, FAST).start()
    standin = Px4StandIn(companion=link.local_address, settings=STANDIN).start()
    try:
        assert link.wait_for_heartbeat(2.0)
        yield link, standin
    finally:
        link.close()
        standin.close()


class RawClient:
    """A bare MAVLink client of the stand-in: only what a test sends is sent."""

    def __init__(self, standin):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.05)
        self.dest = standin.address
        self.mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=191)
        self.mav.robust_parsing = True

    def send(self, msg):
        self.sock.sendto(msg.pack(self.mav), self.dest)
        self.mav.seq = (self.mav.seq + 1) % 256

    def setpoint(self):
        self.send(self.mav.set_attitude_target_encode(0, 1, 1, 128, [1, 0, 0, 0], 0.0, 0.0, 0.0, 0.3))

    def set_mode(self, name):
        main, sub = PX4_MODES[name]
        self.send(self.mav.command_long_encode(1, 1, mavlink.MAV_CMD_DO_SET_MODE, 0, 1, main, sub, 0, 0, 0, 0))
        end = time.monotonic() + 1.0
        while time.monotonic() < end:
            try:
                data = self.sock.recv(65535)
            except socket.timeout:
                continue
            for m in self.mav.parse_buffer(data) or []:
                if m.get_type() == "COMMAND_ACK" and m.command == mavlink.MAV_CMD_DO_SET_MODE:
                    return m.result
        return None

    def close(self):
        self.sock.close()


def test_standin_refuses_offboard_until_setpoints_stream():
    with Px4StandIn(settings=STANDIN) as standin:  # replies to the last sender
        client = RawClient(standin)
        try:
            assert client.set_mode("OFFBOARD") == mavlink.MAV_RESULT_TEMPORARILY_REJECTED  # nothing streamed
            for _ in range(2):  # 1.6 Hz: below PX4's 2 Hz
                client.setpoint()
                time.sleep(0.6)
            assert client.set_mode("OFFBOARD") == mavlink.MAV_RESULT_TEMPORARILY_REJECTED
            end = time.monotonic() + 0.4  # 50 Hz for longer than offboard_signal_s
            while time.monotonic() < end:
                client.setpoint()
                time.sleep(0.02)
            client.setpoint()
            assert client.set_mode("OFFBOARD") == mavlink.MAV_RESULT_ACCEPTED
            assert standin.mode == "OFFBOARD" and not standin.armed  # a mode switch never arms
        finally:
            client.close()


def test_attitude_and_landed_state_reach_the_link_in_novas_frames(linked):
    link, standin = linked
    standin.set_attitude(q_axis([0, 0, 1], D(90)), [0.1, 0.2, 0.3])  # PX4: facing east, FRD rates
    standin.set_landed_state("in_air")
    assert wait_until(lambda: link.attitude is not None and same_rotation(link.attitude.q_WB, [1, 0, 0, 0], 1e-6))
    np.testing.assert_allclose(link.attitude.omega_B, [0.1, -0.2, -0.3], rtol=1e-6)
    assert wait_until(lambda: link.status().landed_state == "in_air")
    st = link.status()
    assert st.mode == "LOITER" and not st.armed and not st.heartbeat_lost


def test_rates_reach_the_standin_in_frd(linked):
    link, standin = linked
    link.send_rates([0.5, 0.0, 0.25], 9.81 * 0.5)
    assert wait_until(lambda: standin.latest_setpoint is not None and standin.latest_setpoint.body_rates_F is not None
                      and standin.latest_setpoint.body_rates_F[0] != 0.0)
    got = standin.latest_setpoint
    np.testing.assert_allclose(got.body_rates_F, [0.5, 0.0, -0.25], rtol=1e-6)
    assert got.q_NF is None and got.thrust == pytest.approx(THRUST.normalized(9.81 * 0.5), rel=1e-6)


def test_hold_is_level_at_the_current_yaw(linked):
    link, standin = linked
    standin.set_attitude(frames.q_NF_from_q_WB(_yaw_tilt()))  # ENU yaw 30°, then 20° of roll
    assert wait_until(lambda: link.attitude is not None and same_rotation(link.attitude.q_WB, _yaw_tilt(), 1e-6))
    link.hold()
    assert wait_until(lambda: standin.latest_setpoint is not None and standin.latest_setpoint.q_NF is not None)
    sp = standin.latest_setpoint
    assert same_rotation(frames.q_WB_from_q_NF(sp.q_NF), q_axis([0, 0, 1], D(30)), 1e-6)
    assert sp.body_rates_F is None and sp.thrust == pytest.approx(0.4, rel=1e-6)
    assert link.status().setpoint == "hold"


def test_the_hold_hovers_on_the_hover_thrust_estimate_once_given(linked):
    """The failsafe's level hover is open loop in height: on the model's m·g a weak battery sinks, so the hold
    takes the controller's hover-thrust estimate when the runtime passes it (docs/control.md, "Thrust honesty")."""
    link, standin = linked
    standin.set_attitude(frames.q_NF_from_q_WB(_yaw_tilt()))
    assert wait_until(lambda: link.attitude is not None)
    assert link.hover_thrust_N == pytest.approx(THRUST.weight_N)
    link.set_hover_thrust(THRUST.weight_N / 0.7)  # a battery that lost 30 %
    link.hold()
    want = THRUST.normalized(THRUST.weight_N / 0.7)
    assert want == pytest.approx(0.4 / 0.7, rel=1e-6)
    assert wait_until(lambda: standin.latest_setpoint is not None and standin.latest_setpoint.q_NF is not None
                      and standin.latest_setpoint.thrust == pytest.approx(want, rel=1e-6))
    link.set_hover_thrust(10 * THRUST.thrust_max_N)  # above full thrust: saturates, as a rate command does
    link.hold()
    assert wait_until(lambda: standin.latest_setpoint.thrust == pytest.approx(1.0))
    for bad in (float("nan"), 0.0, -1.0):
        with pytest.raises(ValueError, match="hover_N"):
            link.set_hover_thrust(bad)
    assert link.hover_thrust_N == pytest.approx(10 * THRUST.thrust_max_N)  # a refused value changes nothing
    link.set_hover_thrust(None)
    link.hold()
    assert wait_until(lambda: standin.latest_setpoint.thrust == pytest.approx(0.4, rel=1e-6))



def test_the_braking_hold_tilts_against_the_velocity_and_levels_once_stale(linked):
    """The failsafe's brake (nova.runtime.brake): the hold's thrust axis along (a_x, a_y, g) at the current yaw, the
    thrust raised by 1/cos of the tilt; the link's stream never repeats the tilt past setpoint_max_age_s."""
    link, standin = linked
    standin.set_attitude(frames.q_NF_from_q_WB(_yaw_tilt()))
    assert wait_until(lambda: link.attitude is not None and same_rotation(link.attitude.q_WB, _yaw_tilt(), 1e-6))
    a = np.array([-3.0, 0.0])  # braking a drone that flies along +x (W)
    link.hold(accel_W=a)
    assert link.status().setpoint == "hold (brake)"
    assert wait_until(lambda: standin.latest_setpoint is not None and standin.latest_setpoint.q_NF is not None)
    sp = standin.latest_setpoint
    z_B = rotation_matrix(frames.q_WB_from_q_NF(sp.q_NF))[:, 2]
    np.testing.assert_allclose(z_B, np.array([-3.0, 0.0, 9.81]) / math.hypot(3.0, 9.81), atol=1e-9)
    # the tilt about e_z × (a, g), after the current yaw
    want = quat_mul(q_axis([0, -1, 0], math.atan2(3.0, 9.81)), q_axis([0, 0, 1], D(30)))
    assert same_rotation(frames.q_WB_from_q_NF(sp.q_NF), want, 1e-6)
    assert sp.thrust == pytest.approx(THRUST.normalized(THRUST.weight_N * math.hypot(3.0, 9.81) / 9.81), rel=1e-6)
    # no new hold for longer than setpoint_max_age_s (a dead control tick): the stream goes level
    assert wait_until(lambda: link.status().setpoint == "hold", timeout_s=2.0)
    assert wait_until(lambda: rotation_matrix(frames.q_WB_from_q_NF(standin.latest_setpoint.q_NF))[2, 2]
                      == pytest.approx(1.0, abs=1e-9), timeout_s=2.0)
    link.hold(accel_W=[0.0, 0.0])  # no acceleration is the level hold
    assert link.status().setpoint == "hold"
    for bad in ([1.0], [np.nan, 0.0], "x"):
        with pytest.raises(ValueError, match="accel_W"):
            link.hold(accel_W=bad)

def _yaw_tilt():
    return quat_mul(q_axis([0, 0, 1], D(30)), q_axis([1, 0, 0], D(20)))


def test_arming_needs_the_stream_and_the_confirmation(linked):
    link, standin = linked
    with pytest.raises(TypeError, match="confirm must be a callable"):
        link.arm(True)
    assert wait_until(lambda: link.status().stream_s > FAST.prestream_s)
    prompts = []
    with pytest.raises(FlightControllerRefused, match="not confirmed; nothing was sent"):
        link.arm(lambda prompt: prompts.append(prompt) or False)
    assert "OFFBOARD" in prompts[0] and "ARM" in prompts[0]
    with pytest.raises(FlightControllerRefused, match="not confirmed"):
        link.arm(lambda prompt: "yes")  # only True confirms
    time.sleep(0.05)
    assert standin.commands == [] and not standin.armed and standin.mode == "LOITER"
    link.arm(lambda prompt: True)
    assert standin.mode == "OFFBOARD" and standin.armed
    assert [c for c, _ in standin.commands] == [mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_CMD_COMPONENT_ARM_DISARM]
    assert wait_until(lambda: link.status().armed and link.status().mode == "OFFBOARD")


def test_link_refuses_to_arm_before_the_prestream():
    long_prestream = OffboardSettings(heartbeat_rate_hz=10.0, prestream_s=30.0)
    link = Px4Offboard("udp:127.0.0.1:0", THRUST, long_prestream).start()
    standin = Px4StandIn(companion=link.local_address, settings=STANDIN).start()
    try:
        assert link.wait_for_heartbeat(2.0)
        with pytest.raises(FlightControllerRefused, match="setpoints have streamed for .* nothing was sent"):
            link.arm(lambda prompt: True)
        time.sleep(0.05)
        assert standin.commands == [] and not standin.armed
    finally:
        link.close()
        standin.close()


def test_standin_refusal_reaches_the_caller():
    slow = StandInSettings(offboard_signal_s=5.0, heartbeat_rate_hz=20.0)  # longer than the link's prestream
    link = Px4Offboard("udp:127.0.0.1:0", THRUST, FAST).start()
    standin = Px4StandIn(companion=link.local_address, settings=slow).start()
    try:
        assert wait_until(lambda: link.status().stream_s > FAST.prestream_s)
        with pytest.raises(FlightControllerRefused, match="MAV_CMD_DO_SET_MODE refused .*TEMPORARILY_REJECTED"):
            link.arm(lambda prompt: True)
        assert not standin.armed and standin.mode == "LOITER"
    finally:
        link.close()
        standin.close()


def test_heartbeat_loss_is_detected_within_its_timeout(linked):
    link, standin = linked
    lost = []
    link._on_heartbeat_lost = lambda age: lost.append((time.monotonic(), age))
    standin.heartbeats_enabled = False
    t_off = time.monotonic()
    assert wait_until(lambda: link.status().heartbeat_lost, 2.0)
    assert wait_until(lambda: lost, 1.0)
    t_lost, age = lost[0]
    assert age > FAST.heartbeat_timeout_s  # never early
    assert t_lost - t_off < FAST.heartbeat_timeout_s + 0.5  # generous bound over the 50 ms heartbeat period
    standin.heartbeats_enabled = True
    assert wait_until(lambda: not link.status().heartbeat_lost)
    assert len(lost) == 1


def test_setpoint_loss_makes_the_standin_leave_offboard(linked):
    link, standin = linked
    assert wait_until(lambda: link.status().stream_s > FAST.prestream_s)
    link.arm(lambda prompt: True)
    assert standin.mode == "OFFBOARD"
    link.close()  # the companion dies: no more setpoints
    t_stop = time.monotonic()
    assert wait_until(lambda: standin.mode == "LOITER", 2.0)
    assert time.monotonic() - t_stop < STANDIN.offboard_loss_timeout_s + 0.5
    assert "failsafe: offboard setpoints lost" in standin.events[-1].text


def test_land_is_acknowledged(linked):
    link, standin = linked
    standin.set_landed_state("in_air")
    link.land()
    assert standin.mode == "LAND"
    assert standin.commands[-1] == (mavlink.MAV_CMD_NAV_LAND, mavlink.MAV_RESULT_ACCEPTED)
    with pytest.raises(FlightControllerRefused, match="DENIED"):
        link.disarm()  # in the air without force



def test_without_a_local_position_land_and_hold_are_refused_and_the_climb_rate_is_reported():
    """PX4 without GPS, flow or vision (NOVA's drone): "Flying vehicles can't switch to this mode without valid
    local position" (Land; Hold, Position, Return the same); its barometric climb rate still comes in VFR_HUD."""
    link = Px4Offboard("udp:127.0.0.1:0", THRUST, FAST).start()
    standin = Px4StandIn(companion=link.local_address,
                         settings=StandInSettings(**{**vars(STANDIN), "local_position": False})).start()
    try:
        assert link.wait_for_heartbeat(2.0)
        standin.set_landed_state("in_air")
        assert math.isnan(link.status().climb_mps) and link.status().climb_age_s == math.inf
        standin.set_vertical(3.0, -0.7)
        assert wait_until(lambda: link.status().climb_mps == pytest.approx(-0.7, abs=1e-6))
        assert link.status().climb_age_s < 1.0
        with pytest.raises(FlightControllerRefused, match="TEMPORARILY_REJECTED"):
            link.land()
        for mode in ("LOITER", "POSCTL", "RTL"):
            with pytest.raises(FlightControllerRefused, match="TEMPORARILY_REJECTED"):
                link.set_mode(mode)
        link.set_mode("ALTCTL")  # the barometer is enough for Altitude mode
        assert wait_until(lambda: standin.mode == "ALTCTL")
        assert "LAND refused: no local position estimate" in [e.text for e in standin.events]
        with pytest.raises(ValueError, match="finite"):
            standin.set_vertical(float("nan"), 0.0)
    finally:
        link.close()
        standin.close()

def test_stale_rates_become_the_hold_setpoint(linked):
    link, standin = linked
    standin.set_attitude(frames.q_NF_from_q_WB(q_axis([0, 0, 1], D(-45))))
    assert wait_until(lambda: link.attitude is not None)
    link.send_rates([0.0, 0.0, 1.0], 9.81)
    assert wait_until(lambda: link.status().setpoint == "hold (stale rates)", 1.0)
    assert wait_until(lambda: standin.latest_setpoint.q_NF is not None)
    assert same_rotation(frames.q_WB_from_q_NF(standin.latest_setpoint.q_NF), q_axis([0, 0, 1], D(-45)), 1e-6)


def test_link_lifetime_errors():
    link = Px4Offboard("udp:127.0.0.1:0", THRUST, FAST)
    with pytest.raises(RuntimeError, match="not started"):
        link.send_rates([0.0, 0.0, 0.0], 1.0)
    link.start()
    with pytest.raises(ValueError, match="body_rates_B must be 3 finite rates"):
        link.send_rates([0.0, float("nan"), 0.0], 1.0)
    with pytest.raises(ValueError, match="thrust_N must be >= 0"):
        link.send_rates([0.0, 0.0, 0.0], -2.0)
    link.close()
    link.close()  # idempotent
    with pytest.raises(RuntimeError, match="closed"):
        link.land()
    with pytest.raises(RuntimeError, match="after close"):
        link.start()
    with pytest.raises(ValueError, match="stream_rate_hz must lie in"):
        OffboardSettings(stream_rate_hz=2.0)
    with pytest.raises(ValueError, match="heartbeat_rate_hz must lie in"):
        OffboardSettings(heartbeat_rate_hz=1.0)
    with pytest.raises(ValueError, match="offboard_loss_mode"):
        StandInSettings(offboard_loss_mode="OFFBOARD")


def test_arming_thrust_must_suit_the_landed_state(linked):
    link, standin = linked
    assert wait_until(lambda: link.status().stream_s > FAST.prestream_s and link.status().landed_state == "on_ground")
    link.hold()  # hover thrust on the ground: arming would lift off
    with pytest.raises(FlightControllerRefused, match="on the ground the streamed setpoint must be idle"):
        link.arm(lambda prompt: True)
    link.idle()
    link.arm(lambda prompt: True)
    assert standin.armed and standin.mode == "OFFBOARD"
    standin.set_landed_state("in_air")
    assert wait_until(lambda: link.status().landed_state == "in_air")
    with pytest.raises(FlightControllerRefused, match="would drop the vehicle"):
        link.arm(lambda prompt: True)  # idle while flying
    n = len(standin.commands)
    link.hold()
    link.arm(lambda prompt: True)  # taking over in the air: already armed, ACCEPTED
    assert standin.commands[n:] == [(mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_RESULT_ACCEPTED),
                                    (mavlink.MAV_CMD_COMPONENT_ARM_DISARM, mavlink.MAV_RESULT_ACCEPTED)]


def test_arming_rechecks_after_the_confirmation(linked):
    link, standin = linked
    assert wait_until(lambda: link.status().stream_s > FAST.prestream_s)

    def slow_answer(prompt):  # the heartbeat goes while the person reads the prompt
        standin.heartbeats_enabled = False
        assert wait_until(lambda: link.status().heartbeat_lost, 2.0)
        return True

    with pytest.raises(FlightControllerRefused, match="while waiting for the confirmation: no heartbeat"):
        link.arm(slow_answer)
    assert standin.commands == [] and not standin.armed


# ---- TIMESYNC -----------------------------------------------------------------------------------------------
def test_timesync_offset_from_the_quickest_round_trip_within_half_of_it():
    from nova.runtime.timesync import TimeSync

    fc_minus_local = 1234.5  # s: the flight controller booted 1234.5 s after the local clock's zero
    ts = TimeSync(window=5, max_rtt_s=0.05)
    assert ts.offset_s is None and ts.local_time(10.0) is None
    t = 100.0
    for up, down in ((0.004, 0.001), (0.0005, 0.0030), (0.0002, 0.0001), (0.010, 0.002)):
        ts1 = ts.request(t)
        tc1 = int(round((t + up + fc_minus_local) * 1e9))  # read by the flight controller on arrival
        assert ts.on_answer(tc1, ts1, t + up + down)
        t += 0.5
    # The quickest round trip (0.3 ms, its asymmetry 0.1 ms) sets the offset: off by (up − down) / 2 = 50 µs.
    assert ts.rtt_s == pytest.approx(0.0003, abs=1e-9)
    assert abs(ts.offset_s - fc_minus_local) <= ts.rtt_s / 2 + 1e-9
    assert ts.offset_s == pytest.approx(fc_minus_local + 0.00005, abs=1e-6)
    assert ts.local_time(fc_minus_local + 7.0) == pytest.approx(7.0 - 0.00005, abs=1e-6)
    # Not ours, a duplicate, a round trip slower than max_rtt_s, tc1 = 0: ignored.
    before = ts.offset_s
    assert not ts.on_answer(int(2e12), 42, t)
    ts1 = ts.request(t)
    assert ts.on_answer(int((t + 0.001 + fc_minus_local) * 1e9), ts1, t + 0.002)
    assert not ts.on_answer(int((t + 0.001 + fc_minus_local) * 1e9), ts1, t + 0.002)  # answered already
    slow = ts.request(t)
    assert not ts.on_answer(int((t + fc_minus_local) * 1e9), slow, t + 0.2)
    assert not ts.on_answer(0, ts.request(t), t + 0.001)
    assert ts.ignored == 4 and ts.offset_s == before  # the quickest kept
    # The flight controller's own request (tc1 = 0) gets our clock and its ts1 back; an answer gets nothing.
    assert TimeSync.answer(0, 777, 3.25) == (3_250_000_000, 777)
    assert TimeSync.answer(5, 777, 3.25) is None
    for bad in ({"window": 0}, {"max_rtt_s": 0.0}, {"max_rtt_s": float("nan")}):
        with pytest.raises(ValueError):
            TimeSync(**bad)
    with pytest.raises(ValueError, match="timesync_rate_hz"):
        OffboardSettings(timesync_rate_hz=-1.0)


def test_the_link_places_the_attitude_by_its_own_stamp_through_timesync(linked):
    link, standin = linked
    assert wait_until(lambda: link.timesync.answers >= 3 and link.attitude is not None
                      and link.attitude.t_sample_s is not None, 3.0)
    # One process, one monotonic clock: the stand-in's time_boot_ms counts from its own t0, so the link's map of its
    # clock must give back that t0, within half the round trip it used (loopback: well under a millisecond).
    off, rtt = link.timesync.offset_s, link.timesync.rtt_s
    assert 0 <= rtt <= link.timesync.max_rtt_s
    assert abs(link.timesync.local_time(0.0) - standin._t0) <= rtt / 2 + 1e-6
    att = link.attitude
    # The sample's time: its ms stamp (floored to the millisecond) mapped back, before its arrival.
    assert att.t_sample_s == pytest.approx(standin._t0 + att.time_boot_ms * 1e-3, abs=rtt / 2 + 1e-6)
    assert att.t_sample_s <= att.t_s + rtt / 2 and att.t_s - att.t_sample_s < 0.1
    assert off == pytest.approx(-standin._t0, abs=rtt / 2 + 1e-6)


def test_the_link_answers_the_flight_controllers_timesync_request():
    link = Px4Offboard("udp:127.0.0.1:0", THRUST, OffboardSettings(timesync_rate_hz=0.0)).start()
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        sock.bind(("127.0.0.1", 0))
        sock.settimeout(0.05)
        mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=mavlink.MAV_COMP_ID_AUTOPILOT1)
        mav.robust_parsing = True
        t_before = time.monotonic()
        sock.sendto(mav.timesync_encode(0, 777_000).pack(mav), link.local_address)  # PX4's request
        got = None
        end = time.monotonic() + 2.0
        while got is None and time.monotonic() < end:
            try:
                data = sock.recv(65535)
            except socket.timeout:
                continue
            got = next((m for m in mav.parse_buffer(data) or [] if m.get_type() == "TIMESYNC"), None)
        assert got is not None, "no TIMESYNC answer"
        assert got.ts1 == 777_000 and t_before * 1e9 <= got.tc1 <= time.monotonic() * 1e9
        assert link.timesync.answers == 0  # a request is not an answer
    finally:
        sock.close()
        link.close()


# ---- the flight controller's IMU (HIGHRES_IMU) and stream requests ---------------------------------------------
def test_highres_imu_streams_only_when_asked_at_the_asked_rate_in_flu(linked):
    link, standin = linked
    got = []
    link.on_imu = got.append
    for k in range(10):  # PX4's frames: at rest the specific force is (0, 0, −g) in FRD
        standin.set_imu([0.5, 0.25, -9.75], [0.1, 0.2, 0.3], time_usec=5000 * k)
    time.sleep(0.1)
    assert got == [] and standin.imu_sent == 0  # nothing streamed before a companion asked
    link.request_message_interval("HIGHRES_IMU", 100.0)
    for k in range(40):  # 200 Hz samples for 0.2 s of stamps: every second one is due at 100 Hz
        standin.set_imu([0.5, 0.25, -9.75], [0.1, 0.2, 0.3], time_usec=1_000_000 + 5000 * k)
    assert wait_until(lambda: len(got) == 20)
    assert [s.time_usec for s in got] == [1_000_000 + 10_000 * k for k in range(20)]
    np.testing.assert_allclose(got[0].accel_B, [0.5, -0.25, 9.75], rtol=1e-6)  # FRD → FLU
    np.testing.assert_allclose(got[0].gyro_B, [0.1, -0.2, -0.3], rtol=1e-6)
    assert link.imu_received == 20 and link.imu_rejected == 0
    link.request_message_interval("HIGHRES_IMU", 0.0)  # stop (interval −1)
    for k in range(10):
        standin.set_imu([0.0, 0.0, -9.81], [0.0, 0.0, 0.0], time_usec=2_000_000 + 10_000 * k)
    time.sleep(0.1)
    assert len(got) == 20
    cmds = [c for c in standin.commands if c[0] == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL]
    assert cmds == [(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAV_RESULT_ACCEPTED)] * 2


def test_stream_requests_the_flight_controller_cannot_serve_are_refused_and_bad_ones_named(linked):
    link, standin = linked
    with pytest.raises(FlightControllerRefused, match="DENIED"):
        link.request_message_interval("BATTERY_STATUS", 1.0)  # the stand-in does not stream it
    link.request_message_interval("ATTITUDE_QUATERNION", 20.0)
    assert standin._period_s[mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION] == pytest.approx(0.05)
    for bad, match in (("NO_SUCH_MESSAGE", "MAVLink message name"), (None, "MAVLink message name")):
        with pytest.raises(ValueError, match=match):
            link.request_message_interval(bad, 10.0)
    for rate in (-1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="rate_hz"):
            link.request_message_interval("HIGHRES_IMU", rate)
    with pytest.raises(TypeError, match="on_imu"):
        Px4Offboard("udp:127.0.0.1:0", THRUST, on_imu=3)
    with pytest.raises(ValueError, match="highres_imu_rate_hz"):
        StandInSettings(highres_imu_rate_hz=-1.0)
    for a, w in (([float("nan"), 0.0, 0.0], [0.0, 0.0, 0.0]), ([0.0, 0.0], [0.0, 0.0, 0.0])):
        with pytest.raises(ValueError, match="accel_F and gyro_F"):
            standin.set_imu(a, w, time_usec=0)


def test_highres_imu_without_fresh_accel_and_gyro_fields_is_left_out():
    link = Px4Offboard("udp:127.0.0.1:0", THRUST, OffboardSettings(timesync_rate_hz=0.0)).start()
    got = []
    link.on_imu = got.append
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=mavlink.MAV_COMP_ID_AUTOPILOT1)
        nan = float("nan")
        for fields, acc in ((0b000111, 0.0), (0b111111, nan), (0b111111, 0.0)):  # gyro stale; NaN; good
            m = mav.highres_imu_encode(1000, acc, 0.0, -9.81, 0.0, 0.0, 0.0, nan, nan, nan, nan, nan, nan, nan, fields)
            sock.sendto(m.pack(mav), link.local_address)
            mav.seq = (mav.seq + 1) % 256
        assert wait_until(lambda: link.imu_received + link.imu_rejected == 3)
        assert link.imu_rejected == 2 and len(got) == 1
        np.testing.assert_allclose(got[0].accel_B, [0.0, 0.0, 9.81], rtol=1e-6)
    finally:
        sock.close()
        link.close()


def test_a_listening_link_keeps_replying_to_the_flight_controller_when_a_ground_station_sends_too(linked):
    """udp: replies to the sender of the flight controller's heartbeat, not to the last sender: a ground station's
    heartbeat on the same port must not take the setpoint stream."""
    link, standin = linked
    gcs = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        gcs.bind(("127.0.0.1", 0))
        gcs.settimeout(0.05)
        mav = mavlink.MAVLink(None, srcSystem=255, srcComponent=mavlink.MAV_COMP_ID_MISSIONPLANNER)
        for _ in range(3):
            gcs.sendto(mav.heartbeat_encode(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0).pack(mav),
                       link.local_address)
            mav.seq = (mav.seq + 1) % 256
            time.sleep(0.05)
        n_before = standin.latest_setpoint.t_s if standin.latest_setpoint else -math.inf
        got = []
        end = time.monotonic() + 0.5
        while time.monotonic() < end:
            try:
                got.append(gcs.recv(65535))
            except socket.timeout:
                pass
        assert got == []  # nothing went to the ground station
        assert wait_until(lambda: standin.latest_setpoint is not None and standin.latest_setpoint.t_s > n_before)
        assert link._transport.pinned and link._transport.peer == ("127.0.0.1", standin.address[1])
    finally:
        gcs.close()


def test_once_the_flight_controller_is_known_another_components_attitude_is_left_out(linked):
    link, standin = linked
    standin.set_attitude(q_axis([0, 0, 1], D(90)))  # PX4: facing east = the ENU identity
    assert wait_until(lambda: link.attitude is not None and same_rotation(link.attitude.q_WB, [1, 0, 0, 0], 1e-6))
    other = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        mav = mavlink.MAVLink(None, srcSystem=2, srcComponent=mavlink.MAV_COMP_ID_AUTOPILOT1)  # another vehicle
        for k in range(5):
            other.sendto(mav.attitude_quaternion_encode(1000 + k, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0).pack(mav),
                         link.local_address)
            mav.seq = (mav.seq + 1) % 256
        assert wait_until(lambda: link.foreign_messages >= 5)
        assert same_rotation(link.attitude.q_WB, [1, 0, 0, 0], 1e-6)  # still the flight controller's
        assert all(link.attitude.time_boot_ms != 1000 + k for k in range(5))
    finally:
        other.close()
