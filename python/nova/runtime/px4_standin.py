"""A PX4 stand-in: a MAVLink endpoint on UDP with PX4's documented offboard, arming and failsafe rules for the
messages NOVA's link uses, for the tests and the future ``nova sitl`` (no PX4 SITL can be installed here).

It flies nothing itself. A simulator attaches through two doors: ``on_setpoint(ReceivedSetpoint)`` (or
:attr:`Px4StandIn.latest_setpoint`) gives each SET_ATTITUDE_TARGET as received (PX4's frames: q NED ← FRD, rates
FRD, normalised thrust), and :meth:`Px4StandIn.set_attitude` / :meth:`Px4StandIn.set_landed_state` set what it
reports. The rules it models (docs/runtime.md, "PX4 stand-in", cites the PX4 pages):

* OFFBOARD (MAV_CMD_DO_SET_MODE) is accepted only while setpoints stream with no gap longer than 1 / 2 Hz and have
  done so for ``offboard_signal_s`` (PX4: "> 2 Hz", "for more than a second"); otherwise TEMPORARILY_REJECTED.
* Arming (MAV_CMD_COMPONENT_ARM_DISARM) happens only on that command, only on the ground, and in OFFBOARD only
  with the signal present (an armed vehicle stays armed: ACCEPTED); disarming in the air needs the force value
  21196.
* In OFFBOARD, no setpoint for ``offboard_loss_timeout_s`` (COM_OF_LOSS_T, 1 s) switches to
  ``offboard_loss_mode`` (COM_OBL_RC_ACT; here Hold) and records the event.
* MAV_CMD_NAV_LAND switches to Land. Other commands: UNSUPPORTED. Without a local position estimate
  (``local_position`` False: no GPS, optical flow or vision fed to PX4, NOVA's own drone) Land and the modes that
  hold a position (Hold, Position, Return) are refused: TEMPORARILY_REJECTED, the mode unchanged (PX4: "Flying
  vehicles can't switch to this mode without valid local position").
* It sends HEARTBEAT (1 Hz, like PX4), ATTITUDE_QUATERNION, EXTENDED_SYS_STATE, VFR_HUD (once the simulator gave
  a height: :meth:`Px4StandIn.set_vertical`; PX4's barometric height and climb rate) and COMMAND_ACK to the
  companion's address, or to the last sender when none is given; HIGHRES_IMU (the simulator's samples,
  :meth:`Px4StandIn.set_imu`) only once a companion asked for it.
* MAV_CMD_SET_MESSAGE_INTERVAL (param1 the message id, param2 the interval in µs: > 0 that interval, 0 the
  stand-in's default, −1 off) is ACCEPTED for the messages it streams (ATTITUDE_QUATERNION, EXTENDED_SYS_STATE,
  VFR_HUD, HIGHRES_IMU) and DENIED for any other; HIGHRES_IMU goes out with the first sample at least one interval
  after the last one sent (by the samples' own stamps), so it is never faster than the simulator's IMU.
"""

from __future__ import annotations

import logging
import math
import select
import socket
import threading
import time
from dataclasses import dataclass
from typing import Callable, Dict, List, Optional, Tuple

import numpy as np

from nova.runtime._checks import positive_fields
from nova.runtime.px4_protocol import (
    FORCE_DISARM,
    LANDED_STATES,
    PX4_MODES,
    STREAM_GAP_S,
    codec,
    mavlink,
    px4_custom_mode,
)
from nova.runtime.transport import UDP_MAX_DATAGRAM

__all__ = ["Px4StandIn", "ReceivedSetpoint", "StandInEvent", "StandInSettings"]

_NEEDS_POSITION = ("LOITER", "POSCTL", "RTL", "LAND", "MISSION")
"""PX4 modes that need a local position estimate (Hold, Position, Return, Land, Mission)."""

_log = logging.getLogger(__name__)

_HIGHRES_ACCEL_GYRO = 0b111111
"""HIGHRES_IMU.fields_updated: xacc … zgyro (bits 0–5) fresh in this message."""


@dataclass(frozen=True)
class StandInSettings:
    """The PX4 parameters the stand-in models (PX4's defaults unless said otherwise)."""

    offboard_signal_s: float = 1.0
    """Setpoints must have streamed this long before OFFBOARD is accepted (PX4: more than a second)."""
    offboard_loss_timeout_s: float = 1.0
    """COM_OF_LOSS_T (s)."""
    offboard_loss_mode: str = "LOITER"
    """COM_OBL_RC_ACT's mode: PX4's default is Position mode (0), which needs a pilot's sticks a simulation has not
    got; the stand-in defaults to Hold (5). Any key of PX4_MODES but OFFBOARD."""
    boot_mode: str = "LOITER"
    """COM_FLTMODE_BOOT: Hold (4), PX4's default."""
    heartbeat_rate_hz: float = 1.0
    attitude_rate_hz: float = 50.0
    ext_sys_state_rate_hz: float = 5.0
    vfr_hud_rate_hz: float = 4.0
    highres_imu_rate_hz: float = 0.0
    """HIGHRES_IMU before any MAV_CMD_SET_MESSAGE_INTERVAL (Hz; 0: not streamed until asked for)."""
    local_position: bool = True
    """PX4 has a local position estimate (GPS, optical flow, vision); False: Land, Hold, Position and Return are
    refused (module docstring)."""
    system_id: int = 1
    component_id: int = mavlink.MAV_COMP_ID_AUTOPILOT1

    def __post_init__(self) -> None:
        positive_fields(self, ("offboard_signal_s", "offboard_loss_timeout_s", "heartbeat_rate_hz",
                               "attitude_rate_hz", "ext_sys_state_rate_hz", "vfr_hud_rate_hz"))
        for name in ("offboard_loss_mode", "boot_mode"):
            v = getattr(self, name)
            if v not in PX4_MODES or v == "OFFBOARD":
                raise ValueError(f"StandInSettings.{name} must be a PX4 mode other than OFFBOARD, one of "
                                 f"{sorted(set(PX4_MODES) - {'OFFBOARD'})}; got {v!r}")
        if not (math.isfinite(self.highres_imu_rate_hz) and self.highres_imu_rate_hz >= 0):
            raise ValueError(f"StandInSettings.highres_imu_rate_hz must be finite and >= 0, got "
                             f"{self.highres_imu_rate_hz!r}")


@dataclass(frozen=True)
class ReceivedSetpoint:
    """One SET_ATTITUDE_TARGET as PX4 reads it."""

    t_s: float
    """Receive time (time.monotonic, s)."""
    type_mask: int
    q_NF: Optional[np.ndarray]
    """Attitude NED ← FRD [w, x, y, z]; None when the type mask ignores it (rate setpoint)."""
    body_rates_F: Optional[np.ndarray]
    """FRD rad/s; None when the type mask ignores them (attitude setpoint)."""
    thrust: float
    """Normalised collective thrust."""


@dataclass(frozen=True)
class StandInEvent:
    t_s: float
    text: str


class Px4StandIn:
    """See the module docstring. `companion`: (host, port) to send to (PX4 SITL's partner port), None: the last
    sender; `bind`: the local (host, port), port 0 = ephemeral. ``start()`` / ``close()``, or ``with``."""

    def __init__(self, companion: Optional[Tuple[str, int]] = None,
                 settings: StandInSettings = StandInSettings(),
                 on_setpoint: Optional[Callable[[ReceivedSetpoint], None]] = None,
                 bind: Tuple[str, int] = ("127.0.0.1", 0)) -> None:
        if not isinstance(settings, StandInSettings):
            raise TypeError(f"settings must be a StandInSettings, got {type(settings).__name__}")
        if on_setpoint is not None and not callable(on_setpoint):
            raise TypeError("on_setpoint must be a callable(ReceivedSetpoint) or None")
        self.settings = settings
        self._on_setpoint = on_setpoint
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._sock.bind(bind)
        except OSError:
            self._sock.close()
            raise
        self._peer = companion
        self._mav = codec(settings.system_id, settings.component_id, file=self)
        self._tx_lock = threading.Lock()  # the loop thread and the simulator's set_imu both send
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: Optional[threading.Thread] = None
        self._t0 = time.monotonic()
        self._mode = settings.boot_mode
        self._armed = False
        self._landed = mavlink.MAV_LANDED_STATE_ON_GROUND
        self._vertical: Optional[Tuple[float, float]] = None  # (height m, climb m/s) for VFR_HUD
        self._q_NF = np.array([1.0, 0.0, 0.0, 0.0])
        self._rates_F = np.zeros(3)
        self._att_ms: Optional[int] = None
        self._stamp: Optional[Tuple[float, float]] = None  # (the latest given stamp s, local time it was given)
        self._stream_since: Optional[float] = None
        self._last_setpoint_t = -math.inf
        self._latest: Optional[ReceivedSetpoint] = None
        self.heartbeats_enabled = True
        """False silences the HEARTBEAT (a test of the companion's heartbeat-loss detection)."""
        self.events: List[StandInEvent] = []
        """Mode changes, arming and failsafes, in order."""
        self.first_setpoint_t: Optional[float] = None
        """Receive time (time.monotonic) of the first SET_ATTITUDE_TARGET."""
        self.commands: List[Tuple[int, int]] = []
        """(MAV_CMD, MAV_RESULT) of each COMMAND_LONG received."""
        s = settings
        self._default_period_s: Dict[int, float] = {
            mavlink.MAVLINK_MSG_ID_VFR_HUD: 1.0 / s.vfr_hud_rate_hz,
            mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 1.0 / s.attitude_rate_hz,
            mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0 / s.ext_sys_state_rate_hz,
            mavlink.MAVLINK_MSG_ID_HIGHRES_IMU: 1.0 / s.highres_imu_rate_hz if s.highres_imu_rate_hz > 0 else math.inf,
        }
        self._period_s: Dict[int, float] = dict(self._default_period_s)
        """Each streamed message's interval (s; inf: off), as MAV_CMD_SET_MESSAGE_INTERVAL set it."""
        self._imu_last_us: Optional[int] = None  # stamp of the last HIGHRES_IMU sent
        self.imu_sent = 0
        """HIGHRES_IMU messages sent."""

    # ---- lifetime -------------------------------------------------------------------------------------------
    def start(self) -> "Px4StandIn":
        self._thread = threading.Thread(target=self._loop, name="nova-px4-standin", daemon=True)
        self._thread.start()
        return self

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        self._sock.close()

    def __enter__(self) -> "Px4StandIn":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()

    @property
    def address(self) -> Tuple[str, int]:
        """The bound (host, port): where a companion sends (``udpout:HOST:PORT``)."""
        return self._sock.getsockname()

    # ---- the simulator's side -------------------------------------------------------------------------------
    def set_attitude(self, q_NF, body_rates_F=(0.0, 0.0, 0.0), time_boot_ms: Optional[int] = None) -> None:
        """The attitude (NED ← FRD, [w, x, y, z], unit) and body rates (FRD, rad/s) to report, with the time of
        their sample (ms; None: the stand-in's own clock when sent). ``nova sitl`` stamps the simulation time, as PX4
        SITL in lockstep stamps ``time_boot_ms`` with the simulator's clock."""
        q = np.asarray(q_NF, dtype=float)
        w = np.asarray(body_rates_F, dtype=float)
        if q.shape != (4,) or not np.all(np.isfinite(q)) or abs(np.linalg.norm(q) - 1.0) > 1e-3:
            raise ValueError(f"q_NF must be a unit quaternion [w, x, y, z], got {q.tolist()}")
        if w.shape != (3,) or not np.all(np.isfinite(w)):
            raise ValueError(f"body_rates_F must be 3 finite rates (rad/s), got {w.tolist()}")
        with self._lock:
            self._q_NF, self._rates_F = q / np.linalg.norm(q), w
            self._att_ms = None if time_boot_ms is None else int(time_boot_ms) & 0xFFFFFFFF
            self._stamp = None if time_boot_ms is None else (float(time_boot_ms) * 1e-3, time.monotonic())

    def set_vertical(self, alt_m: float, climb_mps: float) -> None:
        """The height (m, up) and climb rate (m/s, up) to report in VFR_HUD: PX4's estimate from its barometer and
        IMU, which it has without any position aiding."""
        a, c = float(alt_m), float(climb_mps)
        if not (math.isfinite(a) and math.isfinite(c)):
            raise ValueError(f"alt_m and climb_mps must be finite, got {alt_m!r}, {climb_mps!r}")
        with self._lock:
            self._vertical = (a, c)

    @property
    def imu_requested(self) -> bool:
        """Whether HIGHRES_IMU is streamed (asked for, or on by default): the simulator need not convert its samples
        otherwise."""
        return math.isfinite(self._period_s[mavlink.MAVLINK_MSG_ID_HIGHRES_IMU])

    def set_imu(self, accel_F, gyro_F, time_usec: int) -> None:
        """One IMU sample of the simulator: specific force (FRD, m/s²; at rest (0, 0, −g)) and body rates (FRD,
        rad/s), stamped ``time_usec`` (µs on the clock of the attitude stamps). Sent as HIGHRES_IMU at once when
        its interval (MAV_CMD_SET_MESSAGE_INTERVAL, default off) has passed since the last one sent."""
        a = np.asarray(accel_F, dtype=float)
        w = np.asarray(gyro_F, dtype=float)
        if a.shape != (3,) or w.shape != (3,) or not (np.all(np.isfinite(a)) and np.all(np.isfinite(w))):
            raise ValueError(f"accel_F and gyro_F must be 3 finite numbers each, got {a.tolist()} and {w.tolist()}")
        t_us = int(time_usec)
        with self._lock:
            period = self._period_s[mavlink.MAVLINK_MSG_ID_HIGHRES_IMU]
            if not math.isfinite(period):
                return
            last = self._imu_last_us
            # 1 % early is on time: 200 Hz samples stamped in whole µs keep a requested 200 Hz
            if last is not None and 0 <= t_us - last < 0.99 * period * 1e6:
                return
            self._imu_last_us = t_us
        nan = float("nan")
        self._send(self._mav.highres_imu_encode(t_us & 0xFFFFFFFFFFFFFFFF, *a.tolist(), *w.tolist(), nan, nan, nan,
                                                nan, nan, nan, nan, _HIGHRES_ACCEL_GYRO))
        self.imu_sent += 1

    def set_landed_state(self, state: str) -> None:
        """"on_ground", "in_air", "takeoff", "landing" or "undefined" (EXTENDED_SYS_STATE.landed_state)."""
        codes = {name: code for code, name in LANDED_STATES.items()}
        if state not in codes:
            raise ValueError(f"landed state must be one of {sorted(codes)}, got {state!r}")
        with self._lock:
            self._landed = codes[state]

    def disarm(self, why: str) -> None:
        """Disarm from the vehicle's side (e.g. PX4's auto-disarm COM_DISARM_LAND after a landing), recorded in
        :attr:`events`."""
        with self._lock:
            if self._armed:
                self.events.append(StandInEvent(time.monotonic(), f"disarmed ({why})"))
            self._armed = False

    @property
    def latest_setpoint(self) -> Optional[ReceivedSetpoint]:
        return self._latest

    @property
    def mode(self) -> str:
        return self._mode

    @property
    def armed(self) -> bool:
        return self._armed

    # ---- the PX4 rules --------------------------------------------------------------------------------------
    def _signal_ok(self, now: float) -> bool:
        return (self._stream_since is not None and now - self._last_setpoint_t <= STREAM_GAP_S
                and now - self._stream_since >= self.settings.offboard_signal_s)

    def _set_mode(self, mode: str, now: float, why: str) -> None:
        if mode != self._mode:
            self.events.append(StandInEvent(now, f"mode {self._mode} -> {mode} ({why})"))
            self._mode = mode

    def _on_set_attitude_target(self, msg, now: float) -> None:
        mask = int(msg.type_mask)
        sp = ReceivedSetpoint(
            t_s=now,
            type_mask=mask,
            q_NF=None if mask & mavlink.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE else np.array(msg.q, dtype=float),
            body_rates_F=(np.array([msg.body_roll_rate, msg.body_pitch_rate, msg.body_yaw_rate])
                          if (mask & 0b111) == 0 else None),
            thrust=float(msg.thrust),
        )
        with self._lock:
            if self.first_setpoint_t is None:
                self.first_setpoint_t = now
            if self._stream_since is None or now - self._last_setpoint_t > STREAM_GAP_S:
                self._stream_since = now
            self._last_setpoint_t = now
            self._latest = sp
        if self._on_setpoint is not None:
            try:
                self._on_setpoint(sp)
            except Exception:  # the stand-in's loop must survive its simulator's callback
                _log.exception("on_setpoint raised")

    def _command_result(self, msg, now: float) -> int:
        cmd = int(msg.command)
        if cmd == mavlink.MAV_CMD_DO_SET_MODE:
            target = next((name for name, ms in PX4_MODES.items() if ms == (int(msg.param2), int(msg.param3))), None)
            if target is None or not int(msg.param1) & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
                return mavlink.MAV_RESULT_DENIED
            if target == "OFFBOARD" and not self._signal_ok(now):
                self.events.append(StandInEvent(now, "OFFBOARD refused: no offboard setpoint stream"))
                return mavlink.MAV_RESULT_TEMPORARILY_REJECTED
            if target in _NEEDS_POSITION and not self.settings.local_position:
                self.events.append(StandInEvent(now, f"{target} refused: no local position estimate"))
                return mavlink.MAV_RESULT_TEMPORARILY_REJECTED
            self._set_mode(target, now, "commanded")
            return mavlink.MAV_RESULT_ACCEPTED
        if cmd == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
            if msg.param1 == 1.0:
                if self._armed:
                    return mavlink.MAV_RESULT_ACCEPTED  # already armed: nothing changes
                on_ground = self._landed == mavlink.MAV_LANDED_STATE_ON_GROUND
                if not on_ground or (self._mode == "OFFBOARD" and not self._signal_ok(now)):
                    self.events.append(StandInEvent(now, "arming refused"))
                    return mavlink.MAV_RESULT_TEMPORARILY_REJECTED
                self.events.append(StandInEvent(now, "armed"))
                self._armed = True
                return mavlink.MAV_RESULT_ACCEPTED
            if msg.param1 == 0.0:
                if self._landed == mavlink.MAV_LANDED_STATE_IN_AIR and msg.param2 != FORCE_DISARM:
                    return mavlink.MAV_RESULT_DENIED
                if self._armed:
                    self.events.append(StandInEvent(now, "disarmed"))
                self._armed = False
                return mavlink.MAV_RESULT_ACCEPTED
            return mavlink.MAV_RESULT_DENIED
        if cmd == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
            msg_id, interval_us = int(msg.param1), float(msg.param2)
            if msg_id not in self._period_s or not math.isfinite(interval_us):
                return mavlink.MAV_RESULT_DENIED
            if interval_us == 0:
                self._period_s[msg_id] = self._default_period_s[msg_id]
            elif interval_us < 0:
                self._period_s[msg_id] = math.inf
            else:
                self._period_s[msg_id] = interval_us * 1e-6
            self.events.append(StandInEvent(now, f"message {msg_id} interval {interval_us:g} us"))
            return mavlink.MAV_RESULT_ACCEPTED
        if cmd == mavlink.MAV_CMD_NAV_LAND:
            if not self.settings.local_position:
                self.events.append(StandInEvent(now, "LAND refused: no local position estimate"))
                return mavlink.MAV_RESULT_TEMPORARILY_REJECTED
            self._set_mode("LAND", now, "MAV_CMD_NAV_LAND")
            return mavlink.MAV_RESULT_ACCEPTED
        return mavlink.MAV_RESULT_UNSUPPORTED

    def _on_command_long(self, msg, now: float) -> None:
        if msg.target_system not in (0, self.settings.system_id):
            return
        with self._lock:
            result = self._command_result(msg, now)
            self.commands.append((int(msg.command), result))
        self._send(self._mav.command_ack_encode(int(msg.command), result, 0, 0, msg.get_srcSystem(),
                                                msg.get_srcComponent()))

    def _check_offboard_loss(self, now: float) -> None:
        with self._lock:
            if self._mode == "OFFBOARD" and now - self._last_setpoint_t > self.settings.offboard_loss_timeout_s:
                self._set_mode(self.settings.offboard_loss_mode, now, "failsafe: offboard setpoints lost")

    # ---- the wire -------------------------------------------------------------------------------------------
    def _send(self, msg) -> None:
        with self._tx_lock:
            self._mav.send(msg)

    def write(self, buf: bytes) -> None:
        """pymavlink's file interface: one datagram to the companion."""
        if self._peer is not None:
            try:
                self._sock.sendto(buf, self._peer)
            except OSError:
                pass  # a companion not (yet) listening: PX4 keeps sending too

    def _time_boot_ms(self, now: float) -> int:
        return int((now - self._t0) * 1000) & 0xFFFFFFFF

    def _time_boot_ns(self, now: float) -> int:
        """The clock TIMESYNC answers with, the clock of its attitude stamps: its own (since its start), or, once the
        simulator stamps them (set_attitude's time_boot_ms), the latest stamp carried forward to now."""
        with self._lock:
            stamp = self._stamp
        t = now - self._t0 if stamp is None else stamp[0] + (now - stamp[1])
        return max(int(round(t * 1e9)), 1)

    def _send_heartbeat(self, now: float) -> None:
        with self._lock:
            armed, mode = self._armed, self._mode
        base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (mavlink.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)
        self._send(self._mav.heartbeat_encode(
            mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4, base, px4_custom_mode(mode),
            mavlink.MAV_STATE_ACTIVE if armed else mavlink.MAV_STATE_STANDBY))

    def _send_attitude(self, now: float) -> None:
        with self._lock:
            q, w, ms = self._q_NF, self._rates_F, self._att_ms
        ms = self._time_boot_ms(now) if ms is None else ms
        self._send(self._mav.attitude_quaternion_encode(ms, *q.tolist(), *w.tolist()))

    def _send_ext_sys_state(self, now: float) -> None:
        with self._lock:
            landed = self._landed
        self._send(self._mav.extended_sys_state_encode(mavlink.MAV_VTOL_STATE_UNDEFINED, landed))

    def _send_vfr_hud(self, now: float) -> None:
        with self._lock:
            vertical = self._vertical
        if vertical is not None:
            self._send(self._mav.vfr_hud_encode(0.0, 0.0, 0, 0, vertical[0], vertical[1]))

    def _loop(self) -> None:
        s = self.settings
        # [next time, message id (None: HEARTBEAT, whose rate is fixed), send]; the others' periods are _period_s's
        periodic = [
            [0.0, mavlink.MAVLINK_MSG_ID_VFR_HUD, self._send_vfr_hud],
            [0.0, None, lambda now: self.heartbeats_enabled and self._send_heartbeat(now)],
            [0.0, mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION, self._send_attitude],
            [0.0, mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, self._send_ext_sys_state],
        ]
        while not self._stop.is_set():
            now = time.monotonic()
            for entry in periodic:
                period = 1.0 / s.heartbeat_rate_hz if entry[1] is None else self._period_s[entry[1]]
                if now >= entry[0] and math.isfinite(period):
                    entry[2](now)
                    entry[0] = max(entry[0] + period, now)
                elif not math.isfinite(period):
                    entry[0] = now + 0.01  # off: looked at again on the next pass
            self._check_offboard_loss(now)
            timeout = max(0.0, min(min(e[0] for e in periodic) - time.monotonic(), 0.01))
            ready, _, _ = select.select([self._sock], [], [], timeout)
            if ready:
                self._receive()

    def _receive(self) -> None:
        try:
            data, addr = self._sock.recvfrom(UDP_MAX_DATAGRAM)
        except OSError:
            return
        if self._peer is None:
            self._peer = addr
        now = time.monotonic()
        for msg in self._mav.parse_buffer(data) or []:
            kind = msg.get_type()
            if kind == "SET_ATTITUDE_TARGET" and msg.target_system in (0, self.settings.system_id):
                self._on_set_attitude_target(msg, now)
            elif kind == "COMMAND_LONG":
                self._on_command_long(msg, now)
            elif kind == "TIMESYNC" and int(msg.tc1) == 0:  # PX4 answers with its clock (ns since boot)
                self._send(self._mav.timesync_encode(self._time_boot_ns(time.monotonic()), int(msg.ts1)))
