"""The parts of nova sitl / nova run that need no clock: the camera stream's wire format (a socket pair), the PX4
flight modes on a plant state (hand-computed cases), fault-injection parsing, the runtime's clock offset."""

from __future__ import annotations

import math
import socket
import struct
from types import SimpleNamespace

import numpy as np
import pytest

from nova.rotations import rotation_matrix
from nova.runtime import frames
from nova.runtime.camera_stream import parse_stream_address, recv_message, send_message
from nova.runtime.px4_protocol import TYPE_MASK_ATTITUDE, TYPE_MASK_RATES
from nova.runtime.px4_standin import ReceivedSetpoint
from nova.runtime.runner import _ClockOffset, percentiles
from nova.runtime.thrust import ThrustModel


def test_stream_messages_round_trip_arrays_exactly():
    a, b = socket.socketpair()
    try:
        depth = np.random.default_rng(0).random((48, 64), dtype=np.float32)
        seg = np.arange(48 * 64, dtype=np.int32).reshape(48, 64) % 7
        rgb = np.full((48, 64, 3), 200, np.uint8)
        send_message(a, {"type": "frame", "t": 1.25}, (("depth_m", depth), ("sim_seg", seg), ("rgb", rgb)))
        send_message(a, {"type": "imu", "t": 1.26, "accel_B": [0, 0, 9.81]})
        header, arrays = recv_message(b)
        assert header == {"type": "frame", "t": 1.25}
        for name, x in (("depth_m", depth), ("sim_seg", seg), ("rgb", rgb)):
            assert arrays[name].dtype == x.dtype and np.array_equal(arrays[name], x)
        header, arrays = recv_message(b)
        assert header["type"] == "imu" and arrays == {}
        a.close()
        assert recv_message(b) is None  # the peer closed: the end of the stream
    finally:
        a.close()
        b.close()


def test_stream_rejects_a_foreign_byte_stream():
    a, b = socket.socketpair()
    try:
        a.sendall(struct.pack(">I", 1 << 30))  # e.g. an HTTP server or a MAVLink port by mistake
        with pytest.raises(ValueError, match="not a NOVA camera stream"):
            recv_message(b)
    finally:
        a.close()
        b.close()


@pytest.mark.parametrize("bad", ["14600", "host:", ":14600", "127.0.0.1:99999", "127.0.0.1:x"])
def test_stream_address_errors(bad):
    with pytest.raises(ValueError, match="must be HOST:PORT"):
        parse_stream_address(bad)
    assert parse_stream_address("127.0.0.1:14600") == ("127.0.0.1", 14600)


# ---- PX4 flight modes on the plant -----------------------------------------------------------------------------
def state(v=(0, 0, 0), q=(1, 0, 0, 0), on_ground=False):
    return SimpleNamespace(p_W=np.zeros(3), v_W=np.asarray(v, float), q_WB=np.asarray(q, float),
                           on_ground=on_ground)


def modes():
    from nova.sitl.px4_modes import Px4FlightModes

    return Px4FlightModes(ThrustModel(thrust_max_N=50.0, weight_N=1.3 * 9.81), mass_kg=1.3)


def sp(rates_F=None, q_NF=None, thrust=0.5):
    return ReceivedSetpoint(0.0, TYPE_MASK_RATES if rates_F is not None else TYPE_MASK_ATTITUDE,
                            None if q_NF is None else np.asarray(q_NF, float),
                            None if rates_F is None else np.asarray(rates_F, float), thrust)


def test_disarmed_is_idle_and_offboard_rates_are_flu_newtons():
    m = modes()
    assert m.command(0, state(), "OFFBOARD", False, sp(rates_F=[1, 1, 1]))[2] is False
    thrust, rates, armed = m.command(0, state(), "OFFBOARD", True, sp(rates_F=[0.1, 0.2, 0.3], thrust=0.5))
    assert armed and thrust == pytest.approx(25.0)  # linear curve: half of 50 N
    np.testing.assert_allclose(rates, [0.1, -0.2, -0.3])  # FRD → FLU


def test_offboard_attitude_setpoint_goes_through_the_p_loop():
    m = modes()
    q_WB_sp = np.array([math.cos(0.05), math.sin(0.05), 0, 0])  # roll +0.1 rad (FLU)
    _, rates, _ = m.command(0, state(), "OFFBOARD", True, sp(q_NF=frames.q_NF_from_q_WB(q_WB_sp)))
    np.testing.assert_allclose(rates, [6.5 * 0.1, 0, 0], atol=1e-12)  # MC_ROLL_P × the error


def test_hold_hovers_level_and_damps_speed():
    m = modes()
    thrust, rates, _ = m.command(0, state(), "LOITER", True, None)
    assert thrust == pytest.approx(1.3 * 9.81) and np.allclose(rates, 0)
    _, rates, _ = m.command(0, state(v=(2.0, 0, 0)), "LOITER", True, None)  # moving +x (ahead, yaw 0)
    assert rates[1] < 0  # pitch up (FLU: negative pitch rate tips the nose up) to brake
    thrust, rates, _ = m.command(0, state(on_ground=True), "LOITER", True, None)
    assert thrust == 0.0  # Hold on the ground: no take-off


def test_land_descends_and_disarms_after_com_disarm_land():
    m = modes()
    thrust, _, _ = m.command(0, state(), "LAND", True, None)
    assert thrust == pytest.approx(1.3 * (9.81 - 2.0 * 0.7))  # at rest: accelerate down toward 0.7 m/s
    assert not m.auto_disarm(10.0, state(on_ground=True), "LAND", True)
    assert not m.auto_disarm(11.9, state(on_ground=True), "LAND", True)
    assert m.auto_disarm(12.0, state(on_ground=True), "LAND", True)
    assert not m.auto_disarm(13.0, state(on_ground=True), "LOITER", True)


def test_quat_from_matrix_inverts_rotation_matrix():
    from nova.sitl.px4_modes import quat_from_matrix

    rng = np.random.default_rng(3)
    for _ in range(50):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        r = quat_from_matrix(rotation_matrix(q))
        assert min(np.abs(r - q).max(), np.abs(r + q).max()) < 1e-12


# ---- fault injection, clock offset -----------------------------------------------------------------------------
def test_fault_specs_parse_and_bad_ones_are_named():
    from nova.sitl import SitlFaults

    f = SitlFaults.parse(["hide-target@4:7", "camera-stop@6", "heartbeat-stop@2.5", "fc-imu-stop@3"])
    assert f == SitlFaults(hide_target=(4.0, 7.0), camera_stop_s=6.0, heartbeat_stop_s=2.5, fc_imu_stop_s=3.0)
    for bad in ("hide-target@7:4", "camera-stop@-1", "fc-imu-stop@-2"):
        with pytest.raises(ValueError):
            SitlFaults.parse([bad])
    with pytest.raises(ValueError, match="expected hide-target@START:END"):
        SitlFaults.parse(["gps-off@3"])


def test_clock_offset_is_the_sliding_minimum_delay():
    off = _ClockOffset()
    for k, delay in enumerate([0.004, 0.002, 0.009, 0.003]):  # samples 5 ms apart
        off.add(100.0 + 0.005 * k + delay, 0.005 * k)
    assert off.value == pytest.approx(100.002)
    off.add(101.0 + 0.006, 1.0)  # 1 s later the old minimum has left the 0.5 s window
    assert off.value == pytest.approx(100.006)
    assert percentiles([]) ["n"] == 0 and percentiles([0.001, 0.003])["median"] == 2.0


def test_nova_help_needs_neither_pymavlink_nor_the_simulator_runtime():
    """`nova run --help` runs on the onboard image (the [flight] extra, no [sim]): building the parser imports no
    MAVLink codec and no SITL (a fresh interpreter, so that other tests' imports do not count)."""
    import subprocess
    import sys

    code = ("import sys; from nova.cli import build_parser; build_parser(); "
            "print(sorted(m for m in ('pymavlink', 'nova.sitl.sitl', 'nova.runtime.runner', 'mujoco') "
            "if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_standin_reports_the_attitude_samples_own_time():
    """nova sitl stamps ATTITUDE_QUATERNION with the simulation time (as a lockstep PX4 SITL does), and the link
    passes it on, so that the runtime can place the sample on the sensor clock instead of at its arrival."""
    import time as _time

    from nova.runtime.px4_offboard import Px4Offboard
    from nova.runtime.px4_standin import Px4StandIn

    with Px4StandIn() as fc:
        h, p = fc.address
        with Px4Offboard(f"udpout:{h}:{p}", ThrustModel(thrust_max_N=50.0, weight_N=12.0)) as link:
            fc.set_attitude([1.0, 0.0, 0.0, 0.0], time_boot_ms=123_456)
            end = _time.monotonic() + 3.0
            while _time.monotonic() < end and (link.attitude is None or link.attitude.time_boot_ms != 123_456):
                _time.sleep(0.01)
            assert link.attitude is not None and link.attitude.time_boot_ms == 123_456


def test_bench_runtime_rejects_a_bad_configuration_item_before_starting_anything(tmp_path):
    from nova.bench.runtime import measure

    for bad in (["novalue"], ["runtime.tick_on_frame=maybe"], ["runtime.no_such_key=1"]):
        with pytest.raises(ValueError):
            measure("urban-maze", 0, 1.0, True, tmp_path, overrides=bad)
    assert not any(tmp_path.iterdir())  # no SITL ran


class _FakeClock:
    def __init__(self, t: float) -> None:
        self.t = t

    def __call__(self) -> float:
        return self.t


def _fc_imu_runtime(sensor_clock: bool, link=None):
    """A Runtime with runtime.imu_source: flight_controller on fakes (no threads started): what reaches
    pipeline.on_imu."""
    from nova.config import NovaConfig
    from nova.runtime.runner import Runtime

    fed = []
    pipeline = SimpleNamespace(on_imu=fed.append, on_attitude=lambda t, q: None)
    link = SimpleNamespace(on_imu=None, attitude=None) if link is None else link
    clock = _FakeClock(500.0)
    rt = Runtime(NovaConfig().updated({"runtime": {"imu_source": "flight_controller"}}), pipeline,
                 SimpleNamespace(on_imu=None), link, clock=clock, fc_time_is_sensor_clock=sensor_clock)
    return rt, fed, clock


def test_the_flight_controllers_imu_on_a_lockstep_sitl_is_on_the_sensor_clock():
    from nova.runtime.px4_offboard import FcImu

    rt, fed, clock = _fc_imu_runtime(sensor_clock=True)
    rt._on_fc_imu(FcImu(499.9, 1_234_567, np.array([0.1, 0.0, 9.8]), np.array([0.0, 0.0, 0.2])))
    assert len(fed) == 1 and fed[0].t == pytest.approx(1.234567, abs=1e-12)
    np.testing.assert_array_equal(fed[0].accel_B, [0.1, 0.0, 9.8])
    assert rt._offset.value == pytest.approx(500.0 - 1.234567)  # its arrivals give the clock offset
    rt._on_fc_imu(FcImu(499.9, 1_234_567, np.zeros(3), np.zeros(3)))  # not after the last one: left out
    assert len(fed) == 1 and rt.imu_counts == {"fed": 1, "camera_ignored": 0, "fc_before_clock": 0,
                                               "fc_out_of_order": 1}
    rt._ignore_camera_imu(None)
    assert rt.imu_counts["camera_ignored"] == 1 and len(fed) == 1


def test_the_flight_controllers_imu_is_placed_by_timesync_against_the_camera_frames_clock():
    from nova.runtime.px4_offboard import FcImu

    rt, fed, clock = _fc_imu_runtime(sensor_clock=False)
    rt._on_fc_imu(FcImu(500.0, 10_000, np.zeros(3), np.zeros(3), t_sample_s=499.99))
    assert fed == [] and rt.imu_counts["fc_before_clock"] == 1  # no frame yet: nothing to place it against
    rt._offset.add(500.0, 20.0)  # a frame captured at 20 s on the camera's clock arrived at 500 s
    rt._on_fc_imu(FcImu(500.01, 20_000, np.zeros(3), np.zeros(3), t_sample_s=500.004))
    assert fed[-1].t == pytest.approx(20.004)  # its own stamp through TIMESYNC, mapped to the sensor clock
    rt._on_fc_imu(FcImu(500.02, 25_000, np.zeros(3), np.zeros(3)))  # before a round trip: its arrival
    assert fed[-1].t == pytest.approx(20.02) and len(fed) == 2


def test_the_flight_controllers_imu_needs_a_link_that_delivers_it():
    rt, _, _ = _fc_imu_runtime(sensor_clock=False, link=SimpleNamespace(attitude=None))
    with pytest.raises(ValueError, match="HIGHRES_IMU"):
        rt.start()
