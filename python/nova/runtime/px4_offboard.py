"""PX4 offboard control over MAVLink: NOVA's thrust + body-rate command in, the flight controller's attitude,
landed state, mode and heartbeat out.

What PX4 requires, and what this link does about it (docs/runtime.md cites the PX4 pages):

* A companion computer is a MAVLink component with its own heartbeat: sent at ``heartbeat_rate_hz`` (≥ 2 Hz).
* OFFBOARD is accepted only after setpoints have streamed at > 2 Hz for more than a second, and PX4 leaves it
  (its offboard-loss failsafe, ``COM_OF_LOSS_T``) when they stop. From :meth:`Px4Offboard.start` the link streams
  a setpoint at ``stream_rate_hz``: "idle" (zero rates, zero thrust) until told otherwise, the caller's latest
  rate command while it is younger than ``setpoint_max_age_s``, the "hold" setpoint (level attitude at the current
  yaw, hover thrust: the controller's hover-thrust estimate once :meth:`Px4Offboard.set_hover_thrust` gave one,
  the model's m·g before) after that: a stale rate command is never repeated (held body rates keep turning the vehicle).
* The switch to OFFBOARD and arming happen only in :meth:`Px4Offboard.arm`, after the stream has run for
  ``prestream_s`` and the caller's ``confirm(prompt)`` returned True, with the idle setpoint on the ground (no
  thrust at arming) and a non-idle one in the air (no drop at the switch); otherwise nothing is sent.

IMU: with ``on_imu`` set, each HIGHRES_IMU (PX4's ``sensor_combined``: specific force and body rates in FRD, stamped
in µs since its boot) reaches it as an :class:`FcImu` in FLU; :meth:`Px4Offboard.request_message_interval` asks
the flight controller to stream it (MAV_CMD_SET_MESSAGE_INTERVAL).

Time: the link runs MAVLink's TIMESYNC with the flight controller (``timesync_rate_hz`` requests; it answers the
flight controller's own), so each attitude carries the local time of its sample (:attr:`FcAttitude.t_sample_s`)
besides its arrival (:mod:`nova.runtime.timesync`).

Frames: the caller speaks NOVA's (body FLU, world ENU: :mod:`nova.runtime.frames`), the wire PX4's (FRD, NED);
thrust is in newtons for the caller and normalised on the wire (:class:`nova.runtime.thrust.ThrustModel`).
"""

from __future__ import annotations

import logging
import math
import threading
import time
from dataclasses import dataclass
from typing import Callable, Dict, Optional, Tuple

import numpy as np

from nova.rotations import quat_mul, thrust_axis_tilt, yaw
from nova.runtime._checks import finite_number, finite_vector, positive_fields
from nova.runtime import frames
from nova.runtime.px4_protocol import (
    FORCE_DISARM,
    PX4_MODES,
    STREAM_GAP_S,
    TYPE_MASK_ATTITUDE,
    TYPE_MASK_RATES,
    codec,
    landed_state_name,
    mavlink,
    px4_mode_name,
    result_name,
)
from nova.runtime.thrust import GRAVITY_MPS2, ThrustModel
from nova.runtime.timesync import TimeSync
from nova.runtime.transport import open_transport, parse_fc_address

__all__ = ["FcAttitude", "FcImu", "FcStatus", "FlightControllerRefused", "OffboardSettings", "Px4Offboard"]

_log = logging.getLogger(__name__)

_HIGHRES_ACCEL_GYRO = 0b111111
"""HIGHRES_IMU.fields_updated bits 0–5: xacc, yacc, zacc, xgyro, ygyro, zgyro fresh in the message."""


class FlightControllerRefused(RuntimeError):
    """A request the link or the flight controller refused; the message says which and why."""


def _check(cond: bool, text: str) -> None:
    if not cond:
        raise ValueError(text)


@dataclass(frozen=True)
class OffboardSettings:
    """Rates and timeouts of the link."""

    heartbeat_rate_hz: float = 2.0
    """Own HEARTBEAT rate (Hz), ≥ 2."""
    stream_rate_hz: float = 20.0
    """Least setpoint rate (Hz), > 2 (PX4's rule); the control tick's own sends come on top."""
    setpoint_max_age_s: float = 0.2
    """A rate command older than this is replaced by the hold setpoint (s)."""
    prestream_s: float = 1.2
    """Setpoints streamed this long before :meth:`Px4Offboard.arm` asks for OFFBOARD (s); PX4 needs > 1 s."""
    heartbeat_timeout_s: float = 2.5
    """The flight controller's heartbeat (1 Hz from PX4) counts as lost after this long without one (s)."""
    ack_timeout_s: float = 1.5
    """Wait for a COMMAND_ACK this long, over three transmissions (s)."""
    timesync_rate_hz: float = 2.0
    """TIMESYNC requests per second (0: none; the flight controller's own requests are answered either way)."""
    system_id: int = 1
    component_id: int = mavlink.MAV_COMP_ID_ONBOARD_COMPUTER

    def __post_init__(self) -> None:
        positive_fields(self, ("heartbeat_rate_hz", "stream_rate_hz", "setpoint_max_age_s", "prestream_s",
                               "heartbeat_timeout_s", "ack_timeout_s"))
        _check(2.0 <= self.heartbeat_rate_hz <= 100.0,
               f"OffboardSettings.heartbeat_rate_hz must lie in [2, 100] Hz, got {self.heartbeat_rate_hz}")
        _check(2.0 < self.stream_rate_hz <= 500.0,
               f"OffboardSettings.stream_rate_hz must lie in (2, 500] Hz (PX4 needs > 2 Hz), got {self.stream_rate_hz}")
        _check(isinstance(self.timesync_rate_hz, (int, float)) and 0.0 <= self.timesync_rate_hz <= 100.0,
               f"OffboardSettings.timesync_rate_hz must lie in [0, 100] Hz, got {self.timesync_rate_hz!r}")
        for name in ("system_id", "component_id"):
            v = getattr(self, name)
            _check(isinstance(v, int) and 1 <= v <= 255, f"OffboardSettings.{name} must be an int in [1, 255], got {v!r}")


@dataclass(frozen=True)
class FcAttitude:
    """The flight controller's attitude (ATTITUDE_QUATERNION) in NOVA's frames."""

    t_s: float
    """Local receive time (time.monotonic, s)."""
    time_boot_ms: int
    """The flight controller's timestamp (ms since its boot)."""
    q_WB: np.ndarray
    """ENU ← FLU, [w, x, y, z]; the pipeline's q_TB (T shares W's axes)."""
    omega_B: np.ndarray
    """Body rates, FLU (rad/s)."""
    t_sample_s: Optional[float] = None
    """The local time (time.monotonic, s) of the sample itself: time_boot_ms through TIMESYNC; None before the
    first round trip (then only the arrival t_s places it)."""


@dataclass(frozen=True)
class FcImu:
    """One HIGHRES_IMU sample of the flight controller in NOVA's frames."""

    t_s: float
    """Local receive time (time.monotonic, s)."""
    time_usec: int
    """The flight controller's timestamp (µs since its boot)."""
    accel_B: np.ndarray
    """Specific force, FLU (m/s²; at rest (0, 0, +g))."""
    gyro_B: np.ndarray
    """Body rates, FLU (rad/s)."""
    t_sample_s: Optional[float] = None
    """The local time (time.monotonic, s) of the sample: time_usec through TIMESYNC; None before the first round
    trip."""


@dataclass(frozen=True)
class FcStatus:
    """A snapshot of the link."""

    heartbeat_age_s: float
    """Since the flight controller's last HEARTBEAT (s); inf before the first."""
    heartbeat_lost: bool
    armed: bool
    mode: str
    """PX4 mode name ("OFFBOARD", "LOITER", "LAND", …); "" before the first heartbeat."""
    landed_state: str
    """"on_ground", "in_air", "takeoff", "landing", "undefined" (EXTENDED_SYS_STATE)."""
    setpoint: str
    """What is streamed: "idle", "rates", "hold", "hold (brake)", or "hold (stale rates)"."""
    stream_s: float
    """How long setpoints have streamed without a gap > 0.5 s (s); 0 when not streaming."""
    attitude: Optional[FcAttitude]
    climb_mps: float = math.nan
    """PX4's climb rate (m/s, up; VFR_HUD: its barometer and IMU, valid without any position aiding); nan before
    the first."""
    climb_age_s: float = math.inf
    """Since that VFR_HUD (s); inf before the first."""


@dataclass(frozen=True)
class _Setpoint:
    kind: str  # "idle" | "rates" | "hold" | "hold (brake)" | "hold (stale rates)"
    type_mask: int
    q_NF: Tuple[float, float, float, float]
    rates_F: Tuple[float, float, float]
    thrust: float  # normalised
    t_set: float


class Px4Offboard:
    """The link to a PX4 flight controller (module docstring). ``start()`` before use, ``close()`` after (or
    ``with Px4Offboard(...) as link:``).

    `address`: ``udp:HOST:PORT`` | ``udpout:HOST:PORT`` | ``serial:DEVICE:BAUD`` (:mod:`nova.runtime.transport`),
    checked here; `thrust`: newtons ↔ normalised thrust; `on_heartbeat_lost(age_s)`: called from the receive
    thread once each time a heard heartbeat goes silent for ``heartbeat_timeout_s``.
    """

    def __init__(self, address: str, thrust: ThrustModel, settings: OffboardSettings = OffboardSettings(),
                 on_heartbeat_lost: Optional[Callable[[float], None]] = None,
                 on_imu: Optional[Callable[[FcImu], None]] = None) -> None:
        self.address = parse_fc_address(address)
        if not isinstance(thrust, ThrustModel):
            raise TypeError(f"thrust must be a nova.runtime.ThrustModel, got {type(thrust).__name__}")
        if not isinstance(settings, OffboardSettings):
            raise TypeError(f"settings must be an OffboardSettings, got {type(settings).__name__}")
        if on_heartbeat_lost is not None and not callable(on_heartbeat_lost):
            raise TypeError("on_heartbeat_lost must be a callable(age_s) or None")
        if on_imu is not None and not callable(on_imu):
            raise TypeError("on_imu must be a callable(FcImu) or None")
        self.on_imu = on_imu
        """Called from the receive thread with each HIGHRES_IMU (an :class:`FcImu`); None: IMU messages are
        counted and dropped."""
        self.imu_received = 0
        """HIGHRES_IMU messages with fresh, finite accelerometer and gyroscope fields."""
        self.foreign_messages = 0
        """Messages left out because another system or component sent them (after the flight controller's first
        heartbeat; a ground station, a second autopilot on the same link)."""
        self.imu_rejected = 0
        """HIGHRES_IMU messages left out: a field not updated (fields_updated) or not finite."""
        self.thrust = thrust
        self.settings = settings
        self._on_heartbeat_lost = on_heartbeat_lost
        self._hover_N: Optional[float] = None  # the hold's thrust (N); None: the model's m·g
        self._transport = None
        self._tx = None
        self._rx = codec(settings.system_id, settings.component_id)
        self._tx_lock = threading.Lock()
        self._lock = threading.Lock()
        self._acks = threading.Condition(self._lock)
        self._ack: Dict[int, int] = {}
        self._stop = threading.Event()
        self._threads: list = []
        self._t0 = time.monotonic()
        self._sp = self._idle_setpoint(self._t0)
        self._stream_since: Optional[float] = None
        self._last_sp_sent = -math.inf
        self._fc_system = 0
        self._fc_component = mavlink.MAV_COMP_ID_AUTOPILOT1
        self._hb_t: Optional[float] = None
        self._hb_lost_reported = False
        self._armed = False
        self._mode = ""
        self._landed = mavlink.MAV_LANDED_STATE_UNDEFINED
        self._climb: Tuple[float, float] = (-math.inf, math.nan)  # (receive time, VFR_HUD climb m/s)
        self._attitude: Optional[FcAttitude] = None
        self.timesync = TimeSync()
        """The flight controller's clock against ours (TIMESYNC round trips)."""

    # ---- lifetime -------------------------------------------------------------------------------------------
    def start(self) -> "Px4Offboard":
        """Open the link and start the heartbeat, setpoint-stream and receive threads."""
        if self._transport is not None or self._stop.is_set():
            raise RuntimeError("Px4Offboard.start() called twice or after close(): make a new Px4Offboard")
        self._transport = open_transport(self.address)
        self._tx = codec(self.settings.system_id, self.settings.component_id, file=self._transport)
        for target, name in ((self._receive_loop, "nova-fc-rx"), (self._send_loop, "nova-fc-tx")):
            t = threading.Thread(target=target, name=name, daemon=True)
            t.start()
            self._threads.append(t)
        return self

    def close(self) -> None:
        """Stop the threads and close the link (idempotent)."""
        self._stop.set()
        for t in self._threads:
            t.join(timeout=2.0)
        self._threads.clear()
        with self._tx_lock:
            if self._transport is not None:
                self._transport.close()
            self._transport = self._tx = None

    def __enter__(self) -> "Px4Offboard":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()

    @property
    def local_address(self) -> Tuple[str, int]:
        """The bound (host, port) of a UDP link (the device of a serial one)."""
        if self._transport is None:
            raise RuntimeError("the link is not started")
        return self._transport.local_address

    # ---- setpoints ------------------------------------------------------------------------------------------
    def send_rates(self, body_rates_B, thrust_N: float) -> None:
        """Command body rates (FLU, rad/s) and collective thrust (N) now; streamed until it is older than
        ``setpoint_max_age_s``."""
        w = np.asarray(body_rates_B, dtype=float)
        if w.shape != (3,) or not np.all(np.isfinite(w)):
            raise ValueError(f"body_rates_B must be 3 finite rates (rad/s), got {np.asarray(body_rates_B).tolist()}")
        u = self.thrust.normalized(thrust_N)
        rates_F = tuple(float(c) for c in frames.frd_from_flu(w))
        now = time.monotonic()
        self._set_and_send(_Setpoint("rates", TYPE_MASK_RATES, (1.0, 0.0, 0.0, 0.0), rates_F, u, now))

    def hold(self, accel_W: Optional[np.ndarray] = None, thrust_scale: float = 1.0) -> None:
        """The safe setpoint: level attitude at the current yaw, hover thrust (zero body rates and hover thrust
        while no attitude has been received). ``accel_W`` (m/s², horizontal, W axes; the failsafe's brake,
        :class:`nova.runtime.brake.Brake`): the attitude tilted so that the thrust axis lies along (a_x, a_y, g),
        the thrust raised by 1/cos of the tilt so that the height holds; streamed as "hold (brake)" until it is
        older than ``setpoint_max_age_s``, then level (a tilt is never repeated past the brake that asked for it).
        ``thrust_scale``: the hold's thrust × this, in (0, 2] (NOVA's own descent,
        :func:`nova.runtime.brake.descent_thrust_scale`). ValueError for an acceleration that is not 2 finite numbers or a scale outside (0, 2]."""
        k = finite_number(thrust_scale, "thrust_scale")
        if not 0.0 < k <= 2.0:
            raise ValueError(f"thrust_scale must lie in (0, 2], got {k}")
        a = None
        if accel_W is not None:
            a = finite_vector(accel_W, 2, "accel_W", "m/s²")
            if not (a[0] or a[1]):
                a = None
        now = time.monotonic()
        self._set_and_send(self._hold_setpoint(now, "hold", None, k) if a is None and k == 1.0 else
                           self._hold_setpoint(now, "hold (brake)", a, k))

    def set_hover_thrust(self, hover_N: Optional[float]) -> None:
        """The hold setpoint's thrust from now on, in the vehicle model's newtons: the controller's hover-thrust
        estimate (``control.hover_thrust``, docs/control.md "Thrust honesty"), so that the failsafe's level hover,
        open loop in height, does not sink on a weak battery or with a payload; None: back to the model's m·g.
        Above the thrust model's T_max it saturates at full thrust, as a rate command does. ValueError for a value
        that is not finite or not > 0, and the hold keeps its thrust."""
        if hover_N is not None:
            h = finite_number(hover_N, "hover_N")
            if not h > 0.0:
                raise ValueError(f"hover_N must be > 0 N, got {h}")
            hover_N = h
        with self._lock:
            self._hover_N = hover_N

    @property
    def hover_thrust_N(self) -> float:
        """The hold setpoint's thrust (N): the last :meth:`set_hover_thrust`, or the model's m·g."""
        h = self._hover_N
        return self.thrust.weight_N if h is None else h

    def idle(self) -> None:
        """Zero body rates, zero thrust (what is streamed from start())."""
        self._set_and_send(self._idle_setpoint(time.monotonic()))

    # ---- commands -------------------------------------------------------------------------------------------
    def arm(self, confirm: Callable[[str], bool]) -> None:
        """Switch to OFFBOARD and arm, after ``confirm(prompt)`` returned True (a CLI asks for a confirmation line;
        ``--yes`` passes ``lambda prompt: True``). Refused, with nothing sent, without a fresh heartbeat or before
        the setpoints have streamed for ``prestream_s``; raises FlightControllerRefused with the reason, also when
        PX4 answers anything but ACCEPTED."""
        if not callable(confirm):
            raise TypeError("confirm must be a callable(prompt) -> bool, e.g. lambda p: input(p).strip() == 'yes'")
        st = self._arm_gate("")
        prompt = (f"Switch the flight controller at {self.address} (mode {st.mode}, {st.landed_state}, streaming "
                  f"{st.setpoint}) to OFFBOARD and ARM it? ")
        if confirm(prompt) is not True:
            raise FlightControllerRefused("arming not confirmed; nothing was sent")
        self._arm_gate(" while waiting for the confirmation")  # a person may take seconds to answer
        main, sub = PX4_MODES["OFFBOARD"]
        self._command_accepted(mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, main, sub)
        self._command_accepted(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)

    def _arm_gate(self, when: str) -> FcStatus:
        """The link's own conditions for OFFBOARD + arm; FlightControllerRefused naming the first one not met."""
        st = self.status()

        def refuse(why: str) -> None:
            raise FlightControllerRefused(f"arming refused{when}: {why}; nothing was sent")

        if st.heartbeat_lost:
            refuse(f"no heartbeat from the flight controller at {self.address} for {st.heartbeat_age_s:.1f} s "
                   f"(timeout {self.settings.heartbeat_timeout_s} s)")
        if st.stream_s < self.settings.prestream_s:
            refuse(f"setpoints have streamed for {st.stream_s:.2f} s, {self.settings.prestream_s} s needed first "
                   "(PX4 accepts OFFBOARD after > 1 s of setpoints at > 2 Hz)")
        if st.landed_state == "on_ground" and st.setpoint != "idle":
            refuse(f"on the ground the streamed setpoint must be idle (zero thrust), not {st.setpoint!r}: call idle()")
        if st.landed_state in ("in_air", "takeoff", "landing") and st.setpoint == "idle":
            refuse("in the air an idle setpoint (zero thrust) would drop the vehicle: call hold() or send rates")
        if st.landed_state not in ("on_ground", "in_air", "takeoff", "landing"):
            refuse(f"the landed state is {st.landed_state!r} (no EXTENDED_SYS_STATE heard)")
        return st

    def land(self) -> None:
        """MAV_CMD_NAV_LAND at the current position (PX4's Land mode); raises unless ACCEPTED."""
        nan = float("nan")
        self._command_accepted(mavlink.MAV_CMD_NAV_LAND, 0.0, 0.0, 0.0, nan, nan, nan, nan)

    def set_mode(self, mode: str) -> None:
        """MAV_CMD_DO_SET_MODE to a PX4 mode other than OFFBOARD (a hand-back, e.g. "LOITER" = Hold); raises unless
        ACCEPTED. OFFBOARD is entered only through :meth:`arm`."""
        if mode not in PX4_MODES or mode == "OFFBOARD":
            raise ValueError(f"mode must be a PX4 mode other than OFFBOARD, one of "
                             f"{sorted(set(PX4_MODES) - {'OFFBOARD'})}; got {mode!r}")
        main, sub = PX4_MODES[mode]
        self._command_accepted(mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, main, sub)

    def disarm(self, force: bool = False) -> None:
        """Disarm (PX4 refuses in the air unless `force`); raises unless ACCEPTED."""
        self._command_accepted(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0.0, FORCE_DISARM if force else 0.0)

    def request_message_interval(self, message: str, rate_hz: float) -> None:
        """Ask the flight controller to stream ``message`` (a MAVLink message name, e.g. "HIGHRES_IMU") at
        ``rate_hz`` (> 0), or to stop it (0): MAV_CMD_SET_MESSAGE_INTERVAL with the interval in µs (−1: off).
        ValueError for a name MAVLink does not know or a rate that is not finite and ≥ 0; raises
        FlightControllerRefused unless ACCEPTED (a flight controller that cannot stream it)."""
        if not isinstance(message, str) or not hasattr(mavlink, f"MAVLINK_MSG_ID_{message}"):
            raise ValueError(f"message must be a MAVLink message name such as 'HIGHRES_IMU', got {message!r}")
        rate = finite_number(rate_hz, "rate_hz")
        if rate < 0:
            raise ValueError(f"rate_hz must be >= 0 (0: stop the stream), got {rate}")
        interval_us = -1.0 if rate == 0 else 1e6 / rate
        self._command_accepted(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL,
                               float(getattr(mavlink, f"MAVLINK_MSG_ID_{message}")), interval_us)

    # ---- state ----------------------------------------------------------------------------------------------
    @property
    def attitude(self) -> Optional[FcAttitude]:
        """The latest ATTITUDE_QUATERNION in NOVA's frames (None before the first)."""
        return self._attitude

    @property
    def heartbeat_lost(self) -> bool:
        return self.status().heartbeat_lost

    def wait_for_heartbeat(self, timeout_s: float) -> bool:
        """Block until the flight controller's heartbeat is fresh, at most timeout_s; whether it is."""
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if not self.heartbeat_lost:
                return True
            time.sleep(0.01)
        return not self.heartbeat_lost

    def status(self) -> FcStatus:
        now = time.monotonic()
        with self._lock:
            age = math.inf if self._hb_t is None else now - self._hb_t
            streaming = self._stream_since is not None and now - self._last_sp_sent <= STREAM_GAP_S
            return FcStatus(
                heartbeat_age_s=age,
                heartbeat_lost=age > self.settings.heartbeat_timeout_s,
                armed=self._armed,
                mode=self._mode,
                landed_state=landed_state_name(self._landed),
                setpoint=self._sp.kind,
                stream_s=now - self._stream_since if streaming else 0.0,
                attitude=self._attitude,
                climb_mps=self._climb[1],
                climb_age_s=now - self._climb[0],
            )

    # ---- internals ------------------------------------------------------------------------------------------
    def _idle_setpoint(self, now: float) -> _Setpoint:
        return _Setpoint("idle", TYPE_MASK_RATES, (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0, now)

    def _hold_setpoint(self, now: float, kind: str, accel_W: Optional[np.ndarray] = None,
                       thrust_scale: float = 1.0) -> _Setpoint:
        att = self._attitude
        if att is None:
            u = self.thrust.normalized(self.hover_thrust_N * thrust_scale)
            return _Setpoint("hold" if kind == "hold (brake)" else kind, TYPE_MASK_RATES, (1.0, 0.0, 0.0, 0.0),
                             (0.0, 0.0, 0.0), u, now)
        psi = yaw(att.q_WB)
        q_WB = np.array([math.cos(psi / 2), 0.0, 0.0, math.sin(psi / 2)])
        thrust_N = self.hover_thrust_N * thrust_scale
        if accel_W is not None:  # the thrust axis onto (a, g), after the yaw (W axes), the height held
            q_WB = quat_mul(thrust_axis_tilt(accel_W, GRAVITY_MPS2), q_WB)
            thrust_N = thrust_N * math.hypot(math.hypot(accel_W[0], accel_W[1]), GRAVITY_MPS2) / GRAVITY_MPS2
        q_NF = tuple(float(c) for c in frames.q_NF_from_q_WB(q_WB))
        return _Setpoint(kind, TYPE_MASK_ATTITUDE, q_NF, (0.0, 0.0, 0.0), self.thrust.normalized(thrust_N), now)

    def _set_and_send(self, sp: _Setpoint) -> None:
        with self._lock:
            self._sp = sp
        self._send_setpoint(sp)

    def _time_boot_ms(self) -> int:
        return int((time.monotonic() - self._t0) * 1000) & 0xFFFFFFFF

    def _send_setpoint(self, sp: _Setpoint) -> None:
        with self._tx_lock:
            if self._tx is None:
                raise RuntimeError("setpoint not sent: the link is not started (or closed)")
            msg = self._tx.set_attitude_target_encode(self._time_boot_ms(), self._fc_system, self._fc_component,
                                                      sp.type_mask, list(sp.q_NF), *sp.rates_F, sp.thrust)
            buf = msg.pack(self._tx)
            self._tx.seq = (self._tx.seq + 1) % 256
            sent = self._transport.write(buf)
        if sent:
            now = time.monotonic()
            with self._lock:
                if self._stream_since is None or now - self._last_sp_sent > STREAM_GAP_S:
                    self._stream_since = now
                self._last_sp_sent = now

    def _current_setpoint(self, now: float) -> _Setpoint:
        with self._lock:
            sp = self._sp
            if sp.kind == "rates" and now - sp.t_set > self.settings.setpoint_max_age_s:
                sp = self._sp = self._hold_setpoint(now, "hold (stale rates)")
            elif sp.kind == "hold (brake)" and now - sp.t_set > self.settings.setpoint_max_age_s:
                sp = self._sp = self._hold_setpoint(now, "hold")
            return sp

    def _send_loop(self) -> None:
        hb_period = 1.0 / self.settings.heartbeat_rate_hz
        sp_period = 1.0 / self.settings.stream_rate_hz
        ts_period = 1.0 / self.settings.timesync_rate_hz if self.settings.timesync_rate_hz > 0 else math.inf
        next_hb = next_try = next_ts = time.monotonic()
        while not self._stop.is_set():
            now = time.monotonic()
            if now >= next_hb:
                self._send_heartbeat()
                next_hb = max(next_hb + hb_period, now)
            if now >= next_ts:
                self._send_timesync(0, None)
                next_ts = max(next_ts + ts_period, now)
            with self._lock:
                last_sent = self._last_sp_sent
            if now >= max(last_sent + sp_period, next_try):  # the caller's own sends count toward the rate
                self._send_setpoint(self._current_setpoint(now))
                next_try = now + sp_period  # also paces the tries while a listening link has no peer yet
            with self._lock:
                due = max(self._last_sp_sent + sp_period, next_try)
            self._stop.wait(max(0.0, min(next_hb, due, next_ts) - time.monotonic()))

    def _send_timesync(self, tc1: int, ts1: Optional[int]) -> None:
        """A request (ts1 None: our clock now, remembered) or the answer (tc1, ts1) to the flight controller's."""
        with self._tx_lock:
            if self._tx is None:
                return
            if ts1 is None:
                ts1 = self.timesync.request(time.monotonic())
            self._tx.send(self._tx.timesync_encode(int(tc1), int(ts1)))

    def _send_heartbeat(self) -> None:
        with self._tx_lock:
            self._tx.send(self._tx.heartbeat_encode(mavlink.MAV_TYPE_ONBOARD_CONTROLLER, mavlink.MAV_AUTOPILOT_INVALID,
                                                    0, 0, mavlink.MAV_STATE_ACTIVE))

    def _command_accepted(self, command: int, *params: float) -> None:
        p = list(params) + [0.0] * (7 - len(params))
        name = mavlink.enums["MAV_CMD"][command].name
        if self._tx is None:
            raise RuntimeError(f"{name} not sent: the link is not started (or closed)")
        with self._lock:
            self._ack.pop(command, None)
        result = None
        for confirmation in range(3):  # MAVLink's command protocol: resend with confirmation + 1 when not acked
            with self._tx_lock:
                if self._tx is None:
                    raise RuntimeError(f"{name} not sent: the link was closed")
                self._tx.send(self._tx.command_long_encode(self._fc_system, self._fc_component, command,
                                                           confirmation, *p))
            end = time.monotonic() + self.settings.ack_timeout_s / 3
            with self._acks:
                while (result is None or result == mavlink.MAV_RESULT_IN_PROGRESS) and time.monotonic() < end:
                    self._acks.wait(max(0.0, end - time.monotonic()))
                    result = self._ack.get(command)
            if result is not None and result != mavlink.MAV_RESULT_IN_PROGRESS:
                break
        if result is None:
            raise FlightControllerRefused(
                f"{name}: no COMMAND_ACK from the flight controller within {self.settings.ack_timeout_s} s")
        if result != mavlink.MAV_RESULT_ACCEPTED:
            raise FlightControllerRefused(f"{name} refused by the flight controller: {result_name(result)}")

    def _receive_loop(self) -> None:
        while not self._stop.is_set():
            data = self._transport.read(0.02)
            for msg in (self._rx.parse_buffer(data) or []) if data else []:
                self._handle(msg)
            self._check_heartbeat()

    def _on_highres_imu(self, msg, now: float) -> None:
        a_F = (msg.xacc, msg.yacc, msg.zacc)
        w_F = (msg.xgyro, msg.ygyro, msg.zgyro)
        if (int(msg.fields_updated) & _HIGHRES_ACCEL_GYRO) != _HIGHRES_ACCEL_GYRO or not all(
                math.isfinite(c) for c in a_F + w_F):
            self.imu_rejected += 1
            return
        self.imu_received += 1
        if self.on_imu is None:
            return
        imu = FcImu(now, int(msg.time_usec), frames.flu_from_frd(a_F), frames.flu_from_frd(w_F),
                    self.timesync.local_time(int(msg.time_usec) * 1e-6))
        try:
            self.on_imu(imu)
        except Exception:  # the receive loop must survive its caller's callback
            _log.exception("on_imu raised")

    def _check_heartbeat(self) -> None:
        with self._lock:
            if self._hb_t is None or self._hb_lost_reported:
                return
            age = time.monotonic() - self._hb_t
            if age <= self.settings.heartbeat_timeout_s:
                return
            self._hb_lost_reported = True
        if self._on_heartbeat_lost is not None:
            try:
                self._on_heartbeat_lost(age)
            except Exception:  # the receive loop must survive its caller's callback
                _log.exception("on_heartbeat_lost raised")

    def _handle(self, msg) -> None:
        kind = msg.get_type()
        now = time.monotonic()
        if kind != "HEARTBEAT" and self._hb_t is not None and (
                msg.get_srcSystem() != self._fc_system or msg.get_srcComponent() != self._fc_component):
            self.foreign_messages += 1  # once the flight controller is known, only its own messages count
            return
        if kind == "HEARTBEAT":
            if msg.autopilot == mavlink.MAV_AUTOPILOT_INVALID or msg.get_srcComponent() != mavlink.MAV_COMP_ID_AUTOPILOT1:
                return  # another companion, a camera or a ground station
            pin = getattr(self._transport, "pin_peer", None)
            if pin is not None:  # replies go to the flight controller, not to whoever sent last
                pin()
            with self._lock:
                self._hb_t = now
                self._hb_lost_reported = False
                self._fc_system = msg.get_srcSystem()
                self._armed = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
                self._mode = (px4_mode_name(msg.custom_mode)
                              if msg.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED else "")
        elif kind == "ATTITUDE_QUATERNION":
            q = np.array([msg.q1, msg.q2, msg.q3, msg.q4], dtype=float)
            if not np.all(np.isfinite(q)) or abs(np.linalg.norm(q) - 1.0) > 1e-3:
                return
            att = FcAttitude(now, int(msg.time_boot_ms), frames.q_WB_from_q_NF(q),
                             frames.flu_from_frd([msg.rollspeed, msg.pitchspeed, msg.yawspeed]),
                             self.timesync.local_time(msg.time_boot_ms * 1e-3))
            with self._lock:
                self._attitude = att
        elif kind == "HIGHRES_IMU":
            self._on_highres_imu(msg, now)
        elif kind == "TIMESYNC":
            reply = TimeSync.answer(int(msg.tc1), int(msg.ts1), now)
            if reply is not None:  # the flight controller's request
                self._send_timesync(*reply)
            else:
                self.timesync.on_answer(int(msg.tc1), int(msg.ts1), now)
        elif kind == "EXTENDED_SYS_STATE":
            with self._lock:
                self._landed = int(msg.landed_state)
        elif kind == "VFR_HUD":
            if math.isfinite(msg.climb):
                with self._lock:
                    self._climb = (now, float(msg.climb))
        elif kind == "COMMAND_ACK":
            with self._acks:
                self._ack[int(msg.command)] = int(msg.result)
                self._acks.notify_all()
