"""The failsafes of the onboard runtime: which command reaches the flight controller on each control tick.

:class:`FailsafeSupervisor` is pure logic on an injected clock (``clock()``: monotonic seconds), so every rule is
tested deterministically. The runtime tells it what happened (:meth:`~FailsafeSupervisor.note_frame`,
:meth:`~FailsafeSupervisor.note_imu`, :meth:`~FailsafeSupervisor.note_target`,
:meth:`~FailsafeSupervisor.note_fault`) and asks it once per control tick (:meth:`~FailsafeSupervisor.decide`)
what to send. :class:`SetpointGate` applies the answer to a :class:`~nova.runtime.px4_offboard.Px4Offboard`.

The rules (``runtime.failsafe`` in the configuration, :class:`nova.config.FailsafeConfig`):

* **track**: NOVA's command (body rates + thrust) is sent.
* **idle**: the pipeline has not acquired the target (its command is the idle one: zero thrust on the ground).
* **hold** (level hover) when the target was lost (no accepted measurement) for ``hold_s`` after its
  acquisition, or while a fault is active. For the target's loss alone the pipeline's own hold command is sent
  (level at hover thrust with vertical-speed damping on its estimate; ``pipeline.hold_*``) when it is in hold and
  finite; otherwise, and for every fault, the link's: a PX4 attitude setpoint level at the current yaw, at the
  model's hover thrust (open loop in height). The faults: the camera stalled
  (no frame for ``camera_timeout_s``), the IMU stalled (``imu_timeout_s``), the flight controller's heartbeat lost,
  the NMPC's result failed (the pipeline's "fallback") or non-finite, an exception in the pipeline or the runtime.
  A fault stays active ``fault_clear_s`` after its last occurrence.
* **land** (MAV_CMD_NAV_LAND) or **handback** (MAV_CMD_DO_SET_MODE ``handback_mode``), the ``lost_action``, when
  the target was lost for ``land_s``, or one fault episode lasted ``fault_land_s``. It is latched: the runtime never
  takes the vehicle back by itself. The hold setpoint keeps streaming under it, so PX4 never lacks a fresh
  setpoint while it is still in OFFBOARD.

Each change of action, or of a hold's cause (a camera stall while the target's loss already held, a second fault
beside a first), is an :class:`FailsafeEvent` with its reason, in :attr:`FailsafeSupervisor.events` and in the
``nova.runtime.failsafe`` logger.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from dataclasses import dataclass
from typing import Callable, Dict, List, Optional, Tuple

import numpy as np

from nova.config import FailsafeConfig

__all__ = ["ACTIONS", "FAULTS", "Decision", "FailsafeEvent", "FailsafeSupervisor", "SetpointGate"]

_log = logging.getLogger(__name__)

ACTIONS = ("idle", "track", "hold", "land", "handback")
FAULTS = ("camera", "imu", "heartbeat", "nmpc", "exception")
"""The faults, each of which leads to the hold and, when it lasts, to the lost action."""


@dataclass(frozen=True)
class Decision:
    """What one control tick sends."""

    t_s: float
    action: str
    """One of :data:`ACTIONS`."""
    reason: str
    """Why (empty for track and idle)."""
    cause: str = ""
    """What holds (the active faults' names joined by ``+``, or ``target lost``); empty for the other actions."""
    pipeline_hold: bool = False
    """A hold for the target's loss alone while the pipeline's own hold command is finite: that command (a
    bounded brake to rest on the drone's velocity over the ground, or level where that is not known; hover thrust
    with vertical-speed damping) is sent instead of the link's open-loop one."""


@dataclass(frozen=True)
class FailsafeEvent:
    t_s: float
    action: str
    reason: str


class _Episode:
    """One fault's current episode: onset, last occurrence and the reason of the last occurrence."""

    __slots__ = ("onset", "last", "reason")

    def __init__(self) -> None:
        self.onset: Optional[float] = None
        self.last = -math.inf
        self.reason = ""

    def occur(self, t: float, reason: str, clear_s: float, onset: Optional[float] = None) -> None:
        if self.onset is None or t - self.last > clear_s:
            self.onset = t if onset is None else onset
        self.last, self.reason = t, reason

    def active(self, now: float, clear_s: float) -> bool:
        if self.onset is not None and now - self.last > clear_s:
            self.onset = None
        return self.onset is not None


class FailsafeSupervisor:
    """See the module docstring. ``clock``: monotonic seconds (injected in tests); the sensors' stall timers run
    from construction, so a camera or IMU that never delivers is a stall too."""

    def __init__(self, config: FailsafeConfig, clock: Callable[[], float] = time.monotonic) -> None:
        if not isinstance(config, FailsafeConfig):
            raise TypeError(f"config must be a nova.config.FailsafeConfig, got {type(config).__name__}")
        if not callable(clock):
            raise TypeError("clock must be a callable returning monotonic seconds")
        self.config = config
        self.clock = clock
        self._lock = threading.Lock()
        t0 = float(clock())
        self._last_frame = t0
        self._last_imu = t0
        self._last_target: Optional[float] = None
        self._faults: Dict[str, _Episode] = {k: _Episode() for k in FAULTS}
        self._latched: Optional[Tuple[str, str]] = None
        self._action: Tuple[str, str] = ("", "")
        self.events: List[FailsafeEvent] = []
        """Every change of action or of a hold's cause, with its reason, in order."""

    # ---- what happened ----------------------------------------------------------------------------------------
    def note_frame(self) -> None:
        """A camera frame arrived."""
        with self._lock:
            self._last_frame = float(self.clock())

    def note_imu(self) -> None:
        """An IMU sample arrived."""
        with self._lock:
            self._last_imu = float(self.clock())

    def note_target(self) -> None:
        """The pipeline accepted a measurement of the target (acquisition included)."""
        with self._lock:
            self._last_target = float(self.clock())

    def note_fault(self, kind: str, reason: str) -> None:
        """A fault of kind ``kind`` (one of :data:`FAULTS`) occurred now, e.g. ``note_fault("exception", "perception:
        ValueError(...)")``."""
        if kind not in FAULTS:
            raise ValueError(f"fault kind must be one of {FAULTS}, got {kind!r}")
        with self._lock:
            self._faults[kind].occur(float(self.clock()), reason, self.config.fault_clear_s)

    @property
    def latched(self) -> Optional[Tuple[str, str]]:
        """(action, reason) of the latched lost action, None before it."""
        return self._latched

    # ---- the decision -----------------------------------------------------------------------------------------
    def decide(self, command, heartbeat_lost: bool) -> Decision:
        """The action of this control tick for the pipeline's ``command`` (a :class:`nova.pipeline.Command`, or
        None when the pipeline raised: record that with :meth:`note_fault` first) and the link's heartbeat state."""
        with self._lock:
            now = float(self.clock())
            self._stalls(now, heartbeat_lost)
            if command is not None:
                self._check_command(now, command)
            decision = self._decide(now, command)
            if (decision.action, decision.cause) != self._action:
                self._action = (decision.action, decision.cause)
                self.events.append(FailsafeEvent(now, decision.action, decision.reason))
                log = _log.warning if decision.action in ("hold", "land", "handback") else _log.info
                log("failsafe: %s%s", decision.action, f" ({decision.reason})" if decision.reason else "")
            return decision

    def _stalls(self, now: float, heartbeat_lost: bool) -> None:
        c, f = self.config, self._faults
        clear = c.fault_clear_s
        if now - self._last_frame > c.camera_timeout_s:
            f["camera"].occur(now, f"no camera frame for {now - self._last_frame:.2f} s "
                                   f"(camera_timeout_s {c.camera_timeout_s} s)", clear,
                              onset=self._last_frame + c.camera_timeout_s)
        if now - self._last_imu > c.imu_timeout_s:
            f["imu"].occur(now, f"no IMU sample for {now - self._last_imu:.3f} s (imu_timeout_s {c.imu_timeout_s} s)",
                           clear, onset=self._last_imu + c.imu_timeout_s)
        if heartbeat_lost:
            f["heartbeat"].occur(now, f"flight-controller heartbeat lost (heartbeat_timeout_s "
                                      f"{c.heartbeat_timeout_s} s)", clear)

    def _check_command(self, now: float, cmd) -> None:
        values = np.concatenate([[cmd.thrust_N], np.asarray(cmd.body_rates, dtype=float).ravel()])
        if not np.all(np.isfinite(values)):
            self._faults["nmpc"].occur(now, f"non-finite command (thrust {cmd.thrust_N}, rates "
                                            f"{np.asarray(cmd.body_rates).tolist()})", self.config.fault_clear_s)
        elif cmd.mode == "fallback":
            self._faults["nmpc"].occur(now, f"NMPC failed ({cmd.nmpc_status or 'no status'})",
                                       self.config.fault_clear_s)

    def _decide(self, now: float, cmd) -> Decision:
        c = self.config
        if self._latched is not None:
            return Decision(now, *self._latched)
        active = [(k, e) for k, e in self._faults.items() if e.active(now, c.fault_clear_s)]
        lost_s = None if self._last_target is None else now - self._last_target
        lost_action = "land" if c.lost_action == "land" else "handback"
        for k, e in active:
            if now - e.onset >= c.fault_land_s:
                self._latched = (lost_action, f"{k} fault for {now - e.onset:.2f} s (fault_land_s {c.fault_land_s} s):"
                                              f" {e.reason}")
                return Decision(now, *self._latched)
        if lost_s is not None and lost_s >= c.land_s:
            self._latched = (lost_action, f"target lost for {lost_s:.2f} s (land_s {c.land_s} s)")
            return Decision(now, *self._latched)
        if active:
            return Decision(now, "hold", "; ".join(f"{k}: {e.reason}" for k, e in active),
                            cause="+".join(k for k, _ in active))
        if lost_s is not None and lost_s >= c.hold_s:
            own = cmd is not None and cmd.mode == "hold" and cmd.armed  # finite: checked above as an nmpc fault
            return Decision(now, "hold", f"target lost for {lost_s:.2f} s (hold_s {c.hold_s} s)", cause="target lost",
                            pipeline_hold=own)
        if cmd is None or not cmd.armed or cmd.mode == "idle":
            return Decision(now, "idle", "")
        return Decision(now, "track", "")


class SetpointGate:
    """Applies each :class:`Decision` to the link: track (and a ``pipeline_hold``) → ``send_rates``; idle →
    ``idle()``; hold → ``hold()``;
    land / handback → ``hold()`` on every tick and, once, ``land()`` or ``set_mode(mode)`` on a worker thread (a
    command waits for its COMMAND_ACK; the control tick must not), retried every ``retry_s`` until ACCEPTED.
    While PX4 stays in OFFBOARD under the lost action (it refused it: PX4 has no Land without a local position
    estimate, docs/runtime.md), the runtime flies the descent itself: the hold's thrust scaled
    (:func:`nova.runtime.brake.descent_thrust_scale`), and on the ground idle, then ``disarm()`` once
    (``touchdown``). ``link`` has the methods of :class:`~nova.runtime.px4_offboard.Px4Offboard` named here."""

    def __init__(self, link, handback_mode: str = "LOITER", retry_s: float = 1.0,
                 clock: Callable[[], float] = time.monotonic, disarm_after_s: float = 1.0) -> None:
        self.link = link
        self.handback_mode = handback_mode
        self.retry_s = float(retry_s)
        self.clock = clock
        self.disarm_after_s = float(disarm_after_s)
        self._worker: Optional[threading.Thread] = None
        self._last_try = -math.inf
        self._landed_since: Optional[float] = None
        self.command_accepted = False
        self.disarm_accepted = False
        self.command_errors: List[str] = []

    def apply(self, decision: Decision, command, accel_W=None, thrust_scale: float = 1.0,
              touchdown: bool = False) -> None:
        """``accel_W``: the brake's horizontal acceleration for the link's hold (:class:`nova.runtime.brake.Brake`;
        None: level); ``thrust_scale``: the hold's thrust × this (NOVA's own descent under a refused lost action);
        ``touchdown``: under the lost action, PX4 still in OFFBOARD reports the vehicle on the ground: idle, and
        ``disarm()`` once it stayed there ``disarm_after_s``."""
        a = decision.action
        if a == "track" or (a == "hold" and decision.pipeline_hold):
            self.link.send_rates(command.body_rates, command.thrust_N)
        elif a == "idle":
            self.link.idle()
        elif a in ("land", "handback") and touchdown:
            self.link.idle()
            now = float(self.clock())
            self._landed_since = now if self._landed_since is None else self._landed_since
            if now - self._landed_since >= self.disarm_after_s:
                self._command("disarm")
        else:
            self._landed_since = None
            if accel_W is None and thrust_scale == 1.0:
                self.link.hold()
            else:
                self.link.hold(accel_W=accel_W, thrust_scale=thrust_scale)
            if a in ("land", "handback"):
                self._command(a)

    def _command(self, action: str) -> None:
        done = self.disarm_accepted if action == "disarm" else self.command_accepted
        if done or (self._worker is not None and self._worker.is_alive()):
            return
        now = float(self.clock())
        if now - self._last_try < self.retry_s:
            return
        self._last_try = now
        fn = {"land": self.link.land, "disarm": lambda: self.link.disarm(force=False)}.get(
            action, lambda: self.link.set_mode(self.handback_mode))

        def run() -> None:
            try:
                fn()
                if action == "disarm":
                    self.disarm_accepted = True
                else:
                    self.command_accepted = True
            except Exception as exc:  # retried on a later tick; the hold keeps streaming meanwhile
                self.command_errors.append(f"{action}: {exc}")
                _log.error("failsafe %s not accepted: %s", action, exc)

        self._worker = threading.Thread(target=run, name=f"nova-failsafe-{action}", daemon=True)
        self._worker.start()

    def join(self, timeout_s: float = 5.0) -> None:
        """Wait for a land / mode command in flight (tests, shutdown)."""
        if self._worker is not None:
            self._worker.join(timeout_s)
