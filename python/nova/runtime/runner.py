"""The onboard runtime's real-time loop (``nova run``): sensors in, :class:`nova.pipeline.Pipeline` in the middle,
the failsafe-gated command out to the flight controller.

Three activities, each driven by its own clock, sharing the pipeline under one lock:

* **IMU** (the camera stream's reader thread; with ``runtime.imu_source: flight_controller`` the link's receive
  thread, PX4's HIGHRES_IMU, and the camera's own samples are counted and left out): every sample as it arrives is
  queued without waiting and fed to ``pipeline.on_imu`` (UKF predict) at once when the pipeline is free, else by
  whichever activity holds it next, before its own work (with the flight controller's newest attitude →
  ``pipeline.on_attitude``);
* **perception** (a worker thread): the newest camera frame only (older unread ones are dropped and counted,
  never queued) → ``pipeline.perceive`` (detector, depth network, depth kernels: without the lock) →
  ``pipeline.integrate`` (association, UKF update, odometry, obstacle points: under the lock);
* **control** (a timer thread at ``control.rate_hz``, absolute deadlines): ``pipeline.control`` →
  :class:`~nova.runtime.failsafe.FailsafeSupervisor` → :class:`~nova.runtime.failsafe.SetpointGate` → PX4.
  It does not wait for a frame; it waits only while another activity holds the pipeline (measured: the lock wait
  is in :meth:`Runtime.summary`, beside the perception time spent under the lock). With
  ``runtime.tick_on_frame`` (default) a processed frame also wakes it: it ticks at once if its last tick is at
  least half a period old (else half a period after the last tick), and its next deadline is one period after that
  tick, so the frame reaches the flight controller without waiting for the next deadline (ticks then come 0.5–1
  period apart). The heavy native calls (depth completion, histogram, obstacle selection, depth odometry, the NMPC
  solve) release the GIL, so the threads overlap on a multi-core CPU.

Time: the pipeline runs on the sensors' clock (the camera's timestamps). The runtime maps it to its monotonic
clock with offset = min over the last 0.5 s of (arrival − timestamp) of the IMU samples (the transport's smallest
delay; a short window, because a simulator that falls behind the wall clock drifts), and the flight controller's
attitude back to the sensor clock with it: by its own stamp (``time_boot_ms``) through MAVLink TIMESYNC once the
link has a round trip (:mod:`nova.runtime.timesync`), by its arrival before that, and as is where the flight
controller's ``time_boot_ms`` is the sensor clock (``fc_time_is_sensor_clock``: ``nova sitl``, as a lockstep PX4
SITL). The control tick's time never goes back. With the flight controller's IMU the offset comes from the camera
frames' (arrival − timestamp) instead (a real camera's IMU is not used then), and each HIGHRES_IMU is placed like
the attitude: by its own stamp through TIMESYNC (or as is on a lockstep SITL's sensor clock, where its arrivals
give the offset), by its arrival before the first round trip; a sample that would not come after the last one
is left out (counted).

Until :meth:`Runtime.arm` succeeded the link streams the idle setpoint whatever the pipeline says, so that PX4
can be switched to OFFBOARD and armed on the ground (``Px4Offboard.arm``'s rules). After it, every tick sends
what the supervisor decides; the link's own stream thread keeps a fresh setpoint going (a stale rate command
becomes the hold setpoint after ``setpoint_max_age_s``) if a tick is late or its thread dies.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections import deque
from typing import Any, Callable, Dict, List, Optional

import numpy as np

from nova.config import NovaConfig
from nova.runtime.brake import Brake, descent_thrust_scale
from nova.runtime.failsafe import FailsafeSupervisor, SetpointGate
from nova.runtime.thrust import GRAVITY_MPS2
from nova.sensors import ImuSample

__all__ = ["Runtime", "percentiles"]

_log = logging.getLogger(__name__)
_OFFSET_WINDOW_S = 0.5


def percentiles(values, scale: float = 1000.0) -> Dict[str, float]:
    """{n, median, p99, max} of values × scale (ms by default); NaN without values."""
    a = np.asarray(values, dtype=float) * scale
    if a.size == 0:
        return {"n": 0, "median": float("nan"), "p99": float("nan"), "max": float("nan")}
    return {"n": int(a.size), "median": round(float(np.median(a)), 3), "p99": round(float(np.percentile(a, 99)), 3),
            "max": round(float(a.max()), 3)}


class _ClockOffset:
    """wall − sensor time: the sliding minimum of (arrival − timestamp) over the last window."""

    def __init__(self) -> None:
        self._q: deque = deque()  # (wall, offset), offsets increasing
        self.value: Optional[float] = None

    def add(self, wall: float, t_sensor: float) -> None:
        off = wall - t_sensor
        q = self._q
        while q and q[-1][1] >= off:
            q.pop()
        q.append((wall, off))
        while q[0][0] < wall - _OFFSET_WINDOW_S:
            q.popleft()
        self.value = q[0][1]


class Runtime:
    """See the module docstring. ``camera`` has ``on_imu``, ``start()``, ``latest_frame(timeout)``, ``ended`` and
    ``send_telemetry(dict)`` (:class:`~nova.runtime.camera_stream.CameraStreamClient`); ``link`` is a started
    :class:`~nova.runtime.px4_offboard.Px4Offboard`. ``clock``: monotonic seconds."""

    def __init__(self, config: NovaConfig, pipeline: Any, camera: Any, link: Any,
                 clock: Callable[[], float] = time.monotonic, fc_time_is_sensor_clock: bool = False,
                 log: Any = None) -> None:
        self.config = config
        self.log = log
        """A started :class:`~nova.runtime.mcap_log.RunLog` or None: each pipeline call is recorded at its call
        site, in the order the pipeline takes them (enqueued only; the log's writer thread writes)."""
        self.pipeline = pipeline
        self.camera = camera
        self.link = link
        self.clock = clock
        self.fc_time_is_sensor_clock = bool(fc_time_is_sensor_clock)
        fs = config.runtime.failsafe
        self.supervisor = FailsafeSupervisor(fs, clock=clock)
        self.t0 = clock()
        self.gate = SetpointGate(link, handback_mode=fs.handback_mode, clock=clock)
        self.brake = Brake(fs.brake_accel_mps2, fs.brake_gain, fs.brake_sigmas,
                           dead_reckoning_s=fs.brake_dead_reckoning_s)
        """The link's hold brakes on the pipeline's velocity over the ground (:mod:`nova.runtime.brake`)."""
        self._imu_fed = 0  # IMU samples fed to the pipeline since the last control tick
        self.imu_source = config.runtime.imu_source
        """"camera" or "flight_controller" (runtime.imu_source): whose IMU samples the pipeline gets."""
        self.imu_counts = {"fed": 0, "camera_ignored": 0, "fc_before_clock": 0, "fc_out_of_order": 0}
        """IMU samples fed to the pipeline; the camera's left out (flight controller's IMU); the flight controller's
        left out before the sensor clock was known, or not after the previous one."""
        self._t_fc_imu = -math.inf
        self._descent_speed_mps = fs.descent_speed_mps
        self.period_s = 1.0 / config.control.rate_hz
        self._lock = threading.Lock()
        self._imu_queue: deque = deque()
        self._offset = _ClockOffset()
        self._att_seen: Optional[float] = None
        self._t_control = -math.inf
        self._stop = threading.Event()
        self.tick_on_frame = bool(config.runtime.tick_on_frame)
        self._frame_done = threading.Event()  # set by the perception worker after a frame's integrate
        self._frame_done_at = 0.0
        self.ticks_on_frame = 0
        self.ticks_on_timer = 0
        self._threads: List[threading.Thread] = []
        self._armed = False
        self.t_armed: Optional[float] = None
        self._done_frames: List[tuple] = []  # (capture wall, arrival wall) of frames processed since the last tick
        self.latency_processed_s: List[float] = []
        self.latency_command_s: List[float] = []
        self.arrival_processed_s: List[float] = []
        self.arrival_command_s: List[float] = []
        self.perception_s: List[float] = []
        self.perception_locked_s: List[float] = []  # the part of perception_s that held the pipeline's lock
        self.tick_jitter_s: List[float] = []
        self.tick_lock_wait_s: List[float] = []
        self.tick_compute_s: List[float] = []
        self.frames_processed = 0
        self.exceptions: List[str] = []
        self.last_decision = None

    # ---- lifetime -----------------------------------------------------------------------------------------------
    def start(self) -> "Runtime":
        if self.imu_source == "flight_controller":
            if not hasattr(self.link, "on_imu"):
                raise ValueError("runtime.imu_source 'flight_controller' needs a link that delivers HIGHRES_IMU "
                                 f"(Px4Offboard), not {type(self.link).__name__}")
            self.camera.on_imu = self._ignore_camera_imu
            self.link.on_imu = self._on_fc_imu
        else:
            self.camera.on_imu = self._on_imu
        self.camera.start()
        for target, name in ((self._perception_loop, "nova-perception"), (self._control_loop, "nova-control")):
            t = threading.Thread(target=target, name=name, daemon=True)
            t.start()
            self._threads.append(t)
        return self

    def stop(self) -> None:
        self._stop.set()
        self._frame_done.set()  # wakes the control loop at once
        for t in self._threads:
            t.join(timeout=2.0)
        self._threads.clear()

    @property
    def armed(self) -> bool:
        return self._armed

    def arm(self, confirm: Callable[[str], bool]) -> None:
        """``link.arm(confirm)`` (OFFBOARD + arm, its rules and the person's confirmation); from then on the
        supervisor's decisions reach PX4. Raises FlightControllerRefused unchanged."""
        self.link.arm(confirm)
        self._armed = True
        self.t_armed = self.clock()

    # ---- the three activities ---------------------------------------------------------------------------------
    def _on_imu(self, sample) -> None:
        """The reader thread: the sample is queued, never waiting for the pipeline; whoever holds the pipeline
        next (this thread when it is free, else the perception worker or the control tick) feeds the queue to it
        first, so the control tick always runs on every sample that has arrived."""
        wall = self.clock()
        self._offset.add(wall, float(sample.t))
        self._queue_imu(sample)

    def _ignore_camera_imu(self, sample) -> None:
        """The camera's IMU while the flight controller's is used: counted, never fed."""
        self.imu_counts["camera_ignored"] += 1

    def _on_fc_imu(self, imu) -> None:
        """The link's receive thread: a HIGHRES_IMU (:class:`~nova.runtime.px4_offboard.FcImu`) placed on the sensor
        clock (module docstring), then queued like a camera sample."""
        wall = self.clock()
        if self.fc_time_is_sensor_clock:  # a lockstep SITL: its stamp is the sensor clock, its arrival the offset
            t = imu.time_usec * 1e-6
            self._offset.add(wall, t)
        else:
            off = self._offset.value
            if off is None:  # no camera frame yet: nothing to place it against
                self.imu_counts["fc_before_clock"] += 1
                return
            t = (imu.t_sample_s if imu.t_sample_s is not None else imu.t_s) - off
        if not t > self._t_fc_imu:
            self.imu_counts["fc_out_of_order"] += 1
            return
        self._t_fc_imu = t
        self._queue_imu(ImuSample(t=t, accel_B=np.asarray(imu.accel_B, dtype=float),
                                  gyro_B=np.asarray(imu.gyro_B, dtype=float)))

    def _queue_imu(self, sample) -> None:
        self.supervisor.note_imu()
        self._imu_queue.append(sample)
        if self._lock.acquire(blocking=False):
            try:
                self._feed_sensors()
            finally:
                self._lock.release()

    def _feed_sensors(self) -> None:
        """With the pipeline lock held: the queued IMU samples (UKF predict) and the newest attitude."""
        while self._imu_queue:
            sample = self._imu_queue.popleft()
            if self.log is not None:
                self.log.imu(sample)
            try:
                self.pipeline.on_imu(sample)
                self._imu_fed += 1
                self.imu_counts["fed"] += 1
            except Exception as exc:
                self._fault(f"imu: {exc!r}")
        att = self.link.attitude
        if att is None or self._offset.value is None:
            return
        if self.fc_time_is_sensor_clock:  # the sample's own time (a lockstep SITL)
            key, t_att = att.time_boot_ms, att.time_boot_ms / 1000.0
        elif att.t_sample_s is not None:  # its own stamp, through TIMESYNC
            key, t_att = att.time_boot_ms, att.t_sample_s - self._offset.value
        else:  # before the first TIMESYNC round trip (or a flight controller without it): stamped on arrival
            key, t_att = att.t_s, att.t_s - self._offset.value
        if key != self._att_seen:
            self._att_seen = key
            if self.log is not None:
                self.log.attitude(t_att, att.q_WB)
            try:
                self.pipeline.on_attitude(t_att, att.q_WB)
            except Exception as exc:
                self._fault(f"attitude: {exc!r}")

    def _perception_loop(self) -> None:
        while not self._stop.is_set():
            got = self.camera.latest_frame(0.05)
            if got is None:
                continue
            frame, arrived = got
            self.supervisor.note_frame()
            if self.imu_source == "flight_controller" and not self.fc_time_is_sensor_clock:
                self._offset.add(arrived, float(frame.t))  # the camera's clock against ours without its IMU
            t0 = self.clock()
            try:
                # The frame part (detector, depth network, depth kernels) without the pipeline's lock: IMU samples
                # and control ticks go on meanwhile (the native kernels release the GIL). Then the state part
                # under the lock, after the IMU samples that arrived meanwhile.
                seen = self.pipeline.perceive(frame)
                with self._lock:
                    t_locked = self.clock()
                    self._feed_sensors()
                    if self.log is not None:
                        self.log.frame(frame)
                    rep = self.pipeline.integrate(seen)
                    held = self.clock() - t_locked
            except Exception as exc:
                self._fault(f"perception: {exc!r}")
                continue
            done = self.clock()
            self.frames_processed += 1
            self.perception_s.append(done - t0)
            self.perception_locked_s.append(held)
            if rep.accepted:
                self.supervisor.note_target()
            if self.log is not None:
                self.log.report(rep)
            self.arrival_processed_s.append(done - arrived)
            offset = self._offset.value
            if offset is not None:
                capture_wall = float(frame.t) + offset
                self.latency_processed_s.append(done - capture_wall)
                with self._lock:
                    self._done_frames.append((capture_wall, arrived))
            if self.tick_on_frame:
                self._frame_done_at = self.clock()
                self._frame_done.set()
            box = [float(c) for c in rep.chosen.box] if rep.chosen is not None and rep.accepted else None
            self.camera.send_telemetry({"type": "report", "t": float(frame.t), "accepted": bool(rep.accepted),
                                        "box": box, "reason": rep.reason})

    def _control_loop(self) -> None:
        t_next = self.clock() + self.period_s
        last_start = -math.inf
        while not self._stop.is_set():
            now = self.clock()
            if now < t_next:
                if not self._frame_done.wait(t_next - now):
                    continue  # the deadline
                self._frame_done.clear()
                start = self.clock()
                if self._stop.is_set():
                    continue
                if start - last_start < 0.5 * self.period_s:
                    # Too soon after the last tick: the frame's tick comes half a period after that one, not a
                    # whole one (the timer's deadline is pulled in).
                    t_next = min(t_next, last_start + 0.5 * self.period_s)
                    continue
                # A tick for the frame just processed; the timer's phase follows it.
                self.ticks_on_frame += 1
                self.tick_jitter_s.append(max(start - self._frame_done_at, 0.0))
                t_next = start + self.period_s
            else:
                start = self.clock()
                self.ticks_on_timer += 1
                self.tick_jitter_s.append(start - t_next)
                t_next += self.period_s
                if t_next < start:  # a tick was missed altogether: keep the phase, skip the missed deadlines
                    t_next += math.ceil((start - t_next) / self.period_s) * self.period_s
            last_start = start
            try:
                self._tick(start)
            except Exception as exc:  # the loop survives; the link's stream keeps a (hold) setpoint going
                self._fault(f"control tick: {exc!r}")
                try:
                    self.link.hold()
                except Exception:
                    _log.exception("hold after a failed control tick")

    def _tick(self, start: float) -> None:
        offset = self._offset.value
        cmd = None
        error = ""
        record = None
        with self._lock:
            got = self.clock()
            self.tick_lock_wait_s.append(got - start)
            done_frames, self._done_frames = self._done_frames, []
            self._feed_sensors()
            if offset is not None:
                self._t_control = max(self._t_control, got - offset)
                seq = self.log.reserve_seq() if self.log is not None else 0
                try:
                    cmd = self.pipeline.control(self._t_control)
                except Exception as exc:
                    error = f"control: {exc!r}"
                    self.supervisor.note_fault("exception", error)
                    self.exceptions.append(error)
                if self.log is not None:
                    record = (seq, self._t_control, self.log.snapshot(self.pipeline))
            p = self.pipeline
            hover_N = getattr(getattr(p, "controller", None), "hover_thrust_N", None)
            if self._imu_fed:  # the pipeline's velocity filter predicted on fresh samples: the brake's estimate
                self._imu_fed = 0
                self._observe_velocity(p)
            acquired = bool(p.acquired)
            t = None if offset is None else self._t_control
            status = {"type": "status", "t": t, "acquired": acquired, "t_acquired": p.t_acquired,
                      "stale": bool(acquired and t is not None and p.is_stale(t)),
                      "v_W_est": [float(c) for c in p.v_W_est]}
        st = self.link.status()
        # a flight controller never heard is not connected yet (arming refuses it), not a lost one
        n_events = len(self.supervisor.events)
        decision = self.supervisor.decide(cmd, st.heartbeat_lost and math.isfinite(st.heartbeat_age_s))
        self.last_decision = decision
        if self.log is not None:
            t_log = self._t_control if math.isfinite(self._t_control) else 0.0
            if record is not None:
                self.log.control(record[1], cmd, decision, error, seq=record[0], snapshot=record[2])
            for e in self.supervisor.events[n_events:]:
                self.log.failsafe(t_log, e.action, e.reason)
        # The failsafe's hold hovers on the estimate as it stood while NOVA's commands were flown: during a hold the
        # estimate learns from the link's own thrust, and a hold open loop in height must not chase it.
        if decision.action == "track" and hover_N is not None and math.isfinite(hover_N):
            try:
                self.link.set_hover_thrust(hover_N)
            except ValueError as exc:
                _log.warning("hover-thrust estimate refused by the link: %s", exc)
        if self._armed:
            accel, scale, touchdown = None, 1.0, False
            if decision.action in ("hold", "land", "handback") and not decision.pipeline_hold:
                att = st.attitude
                accel = self.brake.command(self.clock(), None if att is None else att.q_WB)
            if decision.action in ("land", "handback") and st.mode == "OFFBOARD":  # PX4 has not taken over
                touchdown = st.landed_state == "on_ground"
                scale = descent_thrust_scale(st.climb_mps, st.climb_age_s, self._descent_speed_mps)
            self.gate.apply(decision, cmd, accel_W=accel, thrust_scale=scale, touchdown=touchdown)
            if decision.action == "hold" and not decision.pipeline_hold:
                self._note_link_thrust(accel, scale)
        else:
            self.link.idle()
        sent = self.clock()
        self.tick_compute_s.append(sent - got)
        for capture_wall, arrived in done_frames:
            self.latency_command_s.append(sent - capture_wall)
            self.arrival_command_s.append(sent - arrived)
        status["action"] = decision.action if self._armed else "idle (not armed)"
        self.camera.send_telemetry(status)

    def _observe_velocity(self, p: Any) -> None:
        """With the pipeline lock held: its velocity over the ground and that estimate's horizontal covariance
        (inf when it has none) for the brake."""
        try:
            v = np.asarray(p.v_W_est, dtype=float)
            wv = getattr(p, "world_velocity", None)
            P = np.array(wv.P[:2, :2], dtype=float) if wv is not None else math.inf
        except Exception:  # a pipeline without a velocity filter: the hold stays level
            return
        self.brake.observe(self.clock(), v[:2], P)

    def _note_link_thrust(self, accel_W: Optional[np.ndarray], scale: float) -> None:
        """The link's hold thrust (its hover thrust × the descent's scale / cos of the brake's tilt), not the
        pipeline's command, is what flew this tick: the controller's hover-thrust estimate and disturbance observer
        are told so (they pair the next specific force with it)."""
        note = getattr(getattr(self.pipeline, "controller", None), "note_command", None)
        hover_N = getattr(self.link, "hover_thrust_N", None)
        if note is None or hover_N is None:
            return
        a = 0.0 if accel_W is None else math.hypot(float(accel_W[0]), float(accel_W[1]))
        with self._lock:
            note(float(hover_N) * scale * math.hypot(a, GRAVITY_MPS2) / GRAVITY_MPS2)

    def _fault(self, text: str) -> None:
        self.exceptions.append(text)
        self.supervisor.note_fault("exception", text)
        _log.error("%s", text)

    # ---- results ----------------------------------------------------------------------------------------------
    def summary(self) -> Dict[str, Any]:
        """Latency (capture → processed, capture → the command sent after it; the same from the frame's arrival, which
        leaves out the camera's own delivery), perception time (and its part under the pipeline's lock), control-tick
        jitter (start − deadline; for a tick on a frame, start − the frame's integrate), lock wait and compute time
        (ms), ticks by trigger, frames, failsafe events (s since the runtime's construction), exceptions."""
        st = self.link.status()
        return {
            "latency_capture_to_processed_ms": percentiles(self.latency_processed_s),
            "latency_capture_to_command_ms": percentiles(self.latency_command_s),
            "latency_arrival_to_processed_ms": percentiles(self.arrival_processed_s),
            "latency_arrival_to_command_ms": percentiles(self.arrival_command_s),
            "perception_ms": percentiles(self.perception_s),
            "perception_locked_ms": percentiles(self.perception_locked_s),
            "control_tick_jitter_ms": percentiles(self.tick_jitter_s),
            "control_tick_lock_wait_ms": percentiles(self.tick_lock_wait_s),
            "control_tick_compute_ms": percentiles(self.tick_compute_s),
            "control_rate_hz": self.config.control.rate_hz,
            "control_ticks": {"timer": self.ticks_on_timer, "frame": self.ticks_on_frame},
            "frames_received": getattr(self.camera, "frames_received", None),
            "frames_processed": self.frames_processed,
            "imu_source": self.imu_source,
            "imu_samples": dict(self.imu_counts),
            "frames_dropped_newest_only": getattr(self.camera, "frames_dropped", None),
            "armed_by_nova": self._armed,
            "armed_at_s": None if self.t_armed is None else round(self.t_armed - self.t0, 3),
            "fc": {"mode": st.mode, "armed": st.armed, "landed_state": st.landed_state,
                   "heartbeat_lost": st.heartbeat_lost},
            "failsafe_events": [(round(e.t_s - self.t0, 3), e.action, e.reason) for e in self.supervisor.events],
            "failsafe_command_accepted": self.gate.command_accepted,
            "failsafe_command_errors": list(self.gate.command_errors),
            "exceptions": self.exceptions[:20],
            "log": None if self.log is None else self.log.stats(),
        }
