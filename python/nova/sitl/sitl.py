"""``nova sitl``: a simulated drone that talks to the outside only as a real one would.

It owns the mission's world, the plant, the PX4-like rate loop and the simulated IMU of ``nova sim``
(:mod:`nova.sim.runner`), paced to the wall clock, and exposes:

* a MAVLink endpoint with PX4's semantics (:class:`nova.runtime.px4_standin.Px4StandIn`: offboard entry rules,
  offboard-loss failsafe, arming, land), whose setpoints fly the plant through :class:`Px4FlightModes` and which
  reports the plant's attitude (with the flight controller's attitude noise) and landed state;
* a camera server (:class:`nova.runtime.camera_stream.CameraStreamServer`): 200 Hz IMU samples and camera frames
  at ``camera.rate_hz`` with their capture times on the sensor clock (the simulation clock); the same IMU
  samples go out as the flight controller's HIGHRES_IMU when the companion asks for it (one simulated IMU: a
  real drone's camera and flight controller have two, with their own noise and mounting).

At the end it writes ``DIR/metrics.json`` (the fields of ``nova sim``, scored from the ground truth and the
companion's telemetry: which frames it accepted and with which box, whether its estimate was stale) and
``DIR/sitl.json`` (what only a SITL run has: frames dropped, the pacing lag, the stand-in's events and commands).

Fault injection (:class:`SitlFaults`, like PX4 SITL's ``failure`` command): hide the target from the camera
(segmentation label and all, the simulated detector sees nothing) over an interval, stop the camera server, or
silence the flight controller's heartbeat, each at a simulation time.
"""

from __future__ import annotations

import json
import logging
import math
import threading
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Dict, List, Optional, Tuple

import numpy as np

from nova.config import NovaConfig
from nova.runtime import frames as fr
from nova.runtime.camera_stream import CameraStreamServer
from nova.runtime.px4_standin import Px4StandIn, StandInSettings
from nova.runtime.thrust import ThrustModel
from nova.sensors import SimTruth
from nova.sim.config import SIM_UKF_NOISE, SimConfig, with_sim_ukf_noise
from nova.sim.imu import SimulatedImu
from nova.sim.metrics import compute_metrics, markdown_table
from nova.sim.runner import Clock, _Contacts, _diagnostics, _noisy_attitude, frame_identity, make_mission_world
from nova.sim.vehicle import flight_vehicle
from nova.sitl.px4_modes import Px4FlightModes

__all__ = ["Sitl", "SitlFaults", "SitlResult"]

_log = logging.getLogger(__name__)
_PENDING_S = 3.0  # a frame without a report after this long counts as not accepted


@dataclass(frozen=True)
class SitlFaults:
    """Faults injected at simulation times (s); None: not injected."""

    hide_target: Optional[Tuple[float, float]] = None
    """[start, end) during which the target is not in the camera's images."""
    camera_stop_s: Optional[float] = None
    """The camera server stops (its socket closes) at this time; the plant keeps flying."""
    heartbeat_stop_s: Optional[float] = None
    """The flight controller stops sending HEARTBEAT at this time (the rest of its messages go on)."""
    fc_imu_stop_s: Optional[float] = None
    """The flight controller stops sending HIGHRES_IMU at this time (its attitude and the camera stream go on)."""

    def __post_init__(self) -> None:
        if self.hide_target is not None:
            a, b = self.hide_target
            if not (math.isfinite(a) and math.isfinite(b) and 0 <= a < b):
                raise ValueError(f"hide_target must be (start, end) with 0 ≤ start < end s, got {self.hide_target}")
        for name in ("camera_stop_s", "heartbeat_stop_s", "fc_imu_stop_s"):
            v = getattr(self, name)
            if v is not None and not (math.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be a time ≥ 0 s, got {v}")

    @staticmethod
    def parse(specs: List[str]) -> "SitlFaults":
        """From ``hide-target@START:END``, ``camera-stop@T``, ``heartbeat-stop@T`` strings (``--inject``)."""
        kw: Dict[str, Any] = {}
        for spec in specs:
            name, sep, arg = spec.partition("@")
            try:
                if name == "hide-target" and sep:
                    a, _, b = arg.partition(":")
                    kw["hide_target"] = (float(a), float(b))
                elif name in ("camera-stop", "heartbeat-stop", "fc-imu-stop") and sep:
                    kw[name.replace("-", "_") + "_s"] = float(arg)
                else:
                    raise ValueError
            except ValueError:
                raise ValueError(f"--inject {spec!r}: expected hide-target@START:END, camera-stop@T, "
                                 "heartbeat-stop@T or fc-imu-stop@T (seconds of simulation time)") from None
        return SitlFaults(**kw)


@dataclass
class SitlResult:
    metrics: Dict[str, float]
    extra: Dict[str, Any] = field(default_factory=dict)
    trace: Dict[str, np.ndarray] = field(default_factory=dict)
    """The ground-truth log at the record rate (50 Hz) with the flight controller's command to the rate loop."""

    def write(self, out_dir: Path, name: str) -> None:
        """DIR/metrics.json, DIR/table.md, DIR/sitl.json, DIR/trace.npz."""
        out_dir = Path(out_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
        if self.trace:
            np.savez_compressed(out_dir / "trace.npz", **self.trace)
        (out_dir / "metrics.json").write_text(json.dumps(self.metrics, indent=2) + "\n")
        (out_dir / "table.md").write_text(markdown_table([(name, self.metrics)]))
        (out_dir / "sitl.json").write_text(json.dumps(self.extra, indent=2) + "\n")


def mission_config_updates(base: NovaConfig, mission: NovaConfig, d_safe_m: float, vertical_offset_m: float,
                           tuned_ukf_noise: bool) -> Dict[str, Any]:
    """What the companion's configuration must change to fly this mission as ``nova sim`` flies it: the
    mission's d_safe and height, a tilted camera's extrinsics and reference ramp, and (by default) the simulator's
    tuned UKF noise. A real flight gives these in its configuration file."""
    upd: Dict[str, Any] = {"pipeline": {"d_safe_m": float(d_safe_m), "vertical_offset_m": float(vertical_offset_m)}}
    m, b = mission.model_dump(mode="json"), base.model_dump(mode="json")
    if m["extrinsics"] != b["extrinsics"]:
        upd["extrinsics"] = m["extrinsics"]
    if m["control"]["reference"]["ramp_s"] != b["control"]["reference"]["ramp_s"]:
        upd["control"] = {"reference": {"ramp_s": m["control"]["reference"]["ramp_s"]}}
    if tuned_ukf_noise:
        known = {k: v for k, v in SIM_UKF_NOISE.items() if k in b["estimation"]["ukf"]}
        upd["estimation"] = {"ukf": known}
    return upd


class _Telemetry:
    """The companion's reports and status messages, kept for the scoring."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.reports: Dict[float, dict] = {}
        self.stale = False
        self.v_W_est: List[Tuple[float, List[float]]] = []
        self.t_acquired: Optional[float] = None
        self.actions: List[Tuple[float, str]] = []

    def __call__(self, msg: Dict[str, Any]) -> None:
        kind = msg.get("type")
        with self.lock:
            if kind == "report":
                self.reports[round(float(msg["t"]), 6)] = msg
            elif kind == "status":
                self.stale = bool(msg.get("stale", False))
                if msg.get("v_W_est") is not None and msg.get("t") is not None:
                    self.v_W_est.append((float(msg["t"]), msg["v_W_est"]))
                if msg.get("t_acquired") is not None and self.t_acquired is None:
                    self.t_acquired = float(msg["t_acquired"])
                action = msg.get("action")
                if action and (not self.actions or self.actions[-1][1] != action):
                    self.actions.append((float(msg.get("t", 0.0)), str(action)))


_BARO_ALT_STD_M = 0.3
_BARO_CLIMB_STD_MPS = 0.05
"""The noise on the height and climb rate the stand-in reports (VFR_HUD): PX4's EKF2 vertical estimate from its
barometer and IMU, white here."""


class Sitl:
    """One SITL vehicle (module docstring). ``standin``: the flight controller's settings; by default it has no
    local position estimate, as the drone NOVA is built for (PX4 then refuses Land and Hold: docs/runtime.md).
    ``fc_address`` / ``camera_address`` are where a companion connects
    (``nova run --fc udpout:HOST:PORT --camera sitl:HOST:PORT``; with ``companion`` set, the stand-in also sends to
    that address first, as PX4 SITL sends to port 14540 for ``--fc udp:HOST:14540``)."""

    def __init__(self, scenario: str, seed: int = 0, fast: bool = True, duration_s: Optional[float] = None,
                 config: Optional[NovaConfig] = None, sim: Optional[SimConfig] = None,
                 mavlink_bind: Tuple[str, int] = ("127.0.0.1", 0), companion: Optional[Tuple[str, int]] = None,
                 camera_bind: Tuple[str, int] = ("127.0.0.1", 0), faults: SitlFaults = SitlFaults(),
                 standin: StandInSettings = StandInSettings(local_position=False)) -> None:
        if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
            raise ValueError(f"seed must be an integer ≥ 0, got {seed!r}")
        base = config or NovaConfig()
        self.sim = sim or SimConfig(render=not fast)
        world, mission = make_mission_world(scenario, seed=seed, render=not fast, config=base, render_rgb=False)
        self.world, self.scenario, self.seed = world, scenario, seed
        self.duration_s = float(world.default_duration_s if duration_s is None else duration_s)
        if not self.duration_s > 0:
            raise ValueError(f"duration must be > 0 s, got {self.duration_s}")
        self.config = with_sim_ukf_noise(mission) if self.sim.tuned_ukf_noise else mission
        self.faults = faults
        self.clock = Clock.of(self.config, self.sim)
        rng_plant, rng_imu, self._rng_att, self._rng_baro = (np.random.default_rng(s)
                                                             for s in np.random.SeedSequence(seed).spawn(4))
        p0, yaw0 = world.drone_start()
        model = self.config.control.vehicle
        self.plant, self.inner = flight_vehicle(model, self.sim.plant, self.sim.inner_loop, p0, yaw0, rng_plant)
        self.imu = SimulatedImu(self.sim.imu, self.config.imu.rate_hz, rng_imu)
        self.modes = Px4FlightModes(ThrustModel.from_vehicle(model), model.mass_kg)
        self.telemetry = _Telemetry()
        hello = {"scenario": scenario, "seed": seed, "fast": fast, "duration_s": self.duration_s,
                 "width": self.config.camera.width, "height": self.config.camera.height,
                 "rate_hz": self.config.camera.rate_hz, "imu_rate_hz": self.config.imu.rate_hz,
                 "fc_time": "sensor_clock",
                 "config_updates": mission_config_updates(base, mission, world.d_safe_m, world.vertical_offset_m,
                                                          self.sim.tuned_ukf_noise)}
        self.camera_server = CameraStreamServer(camera_bind, hello=hello, on_telemetry=self.telemetry)
        try:
            self.standin = Px4StandIn(companion=companion, settings=standin, bind=mavlink_bind)
        except OSError as exc:
            self.camera_server.close()
            raise ValueError(f"nova sitl: cannot bind the MAVLink port {mavlink_bind[0]}:{mavlink_bind[1]} "
                             f"({exc})") from exc
        self._stop = threading.Event()
        self.lag_s_max = 0.0
        self.injected: List[Tuple[float, float, str]] = []
        """(simulation time, time.monotonic(), what) of each injected fault, as it happened."""

    @property
    def fc_address(self) -> Tuple[str, int]:
        return self.standin.address

    @property
    def camera_address(self) -> Tuple[str, int]:
        return self.camera_server.address

    def stop(self) -> None:
        """End the run early (from another thread); :meth:`run` returns its result."""
        self._stop.set()

    def run(self, realtime: bool = True, wait_for_client_s: float = 0.0) -> SitlResult:
        """Fly for ``duration_s`` of simulation time, paced to the wall clock (``realtime``), and score it. With
        ``wait_for_client_s`` the clock starts only once a camera client connected (at most that long)."""
        self.standin.start()
        self.camera_server.start()
        try:
            if wait_for_client_s > 0:
                self.camera_server.wait_for_client(wait_for_client_s)
            return self._fly(realtime)
        finally:
            self.camera_server.close()
            self.standin.close()

    # ---- the loop ---------------------------------------------------------------------------------------------
    def _fly(self, realtime: bool) -> SitlResult:
        clock, world, plant, sim, f = self.clock, self.world, self.plant, self.sim, self.faults
        n_steps = int(round(self.duration_s * clock.plant_hz))
        contacts = _Contacts(sim.plant)
        log: Dict[str, list] = {k: [] for k in ("t", "p_W", "v_W", "a_W", "q_WB", "target_p_W", "target_v_W",
                                                "stale", "clearance_m", "thrust_N", "rates_B", "armed")}
        captured: List[float] = []
        seg_of: Dict[float, np.ndarray] = {}
        frames_out: List[dict] = []
        k_cam, next_cam = 0, 0
        camera_on = heartbeat_on = fc_imu_on = True
        cmd = (0.0, np.zeros(3), False)
        wall0 = time.monotonic()
        i = 0
        while not self._stop.is_set():
            t = i * clock.dt
            st = plant.state
            if camera_on and f.camera_stop_s is not None and t >= f.camera_stop_s:
                camera_on = False
                self.camera_server.close()
                self.injected.append((t, time.monotonic(), "camera-stop"))
                _log.warning("sitl: camera server stopped at %.2f s (injected)", t)
            if heartbeat_on and f.heartbeat_stop_s is not None and t >= f.heartbeat_stop_s:
                heartbeat_on = self.standin.heartbeats_enabled = False
                self.injected.append((t, time.monotonic(), "heartbeat-stop"))
                _log.warning("sitl: flight-controller heartbeat stopped at %.2f s (injected)", t)
            if fc_imu_on and f.fc_imu_stop_s is not None and t >= f.fc_imu_stop_s:
                fc_imu_on = False
                self.injected.append((t, time.monotonic(), "fc-imu-stop"))
                _log.warning("sitl: flight-controller HIGHRES_IMU stopped at %.2f s (injected)", t)
            if i % clock.imu == 0:
                sample = self.imu.sample(t, st)
                if camera_on:
                    self.camera_server.send_imu(sample)
                if fc_imu_on and self.standin.imu_requested:  # the same sample as PX4's HIGHRES_IMU, once asked
                    self.standin.set_imu(fr.frd_from_flu(sample.accel_B), fr.frd_from_flu(sample.gyro_B),
                                         time_usec=round(t * 1e6))
                sp = self.standin.latest_setpoint
                mode, armed = self.standin.mode, self.standin.armed
                if self.modes.auto_disarm(t, st, mode, armed):
                    self.standin.disarm("landed, COM_DISARM_LAND")
                    armed = False
                cmd = self.modes.command(t, st, mode, armed, sp)
            if i % clock.attitude == 0:
                q = _noisy_attitude(st.q_WB, sim.imu.attitude_noise_rad, self._rng_att)
                self.standin.set_attitude(fr.q_NF_from_q_WB(q), fr.frd_from_flu(st.w_B), time_boot_ms=round(t * 1000))
                self.standin.set_landed_state("on_ground" if st.on_ground else "in_air")
                # PX4's barometric height and climb rate (VFR_HUD), which it has without any position aiding
                self.standin.set_vertical(float(st.p_W[2]) + _BARO_ALT_STD_M * self._rng_baro.standard_normal(),
                                          float(st.v_W[2]) + _BARO_CLIMB_STD_MPS * self._rng_baro.standard_normal())
            if i == next_cam:
                frame = world.observe(t, st.p_W, st.q_WB)
                if f.hide_target is not None and f.hide_target[0] <= t < f.hide_target[1]:
                    if not any(w == "hide-target" for _, _, w in self.injected):
                        self.injected.append((t, time.monotonic(), "hide-target"))
                    frame = _without_target(frame)
                captured.append(t)
                seg_of[round(t, 6)] = frame.sim_truth.seg.astype(np.uint8)
                if camera_on:
                    self.camera_server.send_frame(frame)
                k_cam += 1
                next_cam = clock.camera_tick(k_cam)
            if i % clock.clearance == 0:
                contacts.check(float(world.clearance(st.p_W, t)), st)
            if i % clock.record == 0:
                tg = world.target_state(t)
                with self.telemetry.lock:
                    stale = self.telemetry.stale
                for k, v in (("t", t), ("p_W", st.p_W), ("v_W", st.v_W), ("a_W", st.a_W), ("q_WB", st.q_WB),
                             ("target_p_W", np.asarray(tg.p_W, float)), ("target_v_W", np.asarray(tg.v_W, float)),
                             ("stale", stale), ("clearance_m", contacts.last_clearance_m), ("thrust_N", cmd[0]),
                             ("rates_B", np.asarray(cmd[1], float)), ("armed", cmd[2])):
                    log[k].append(v)
                self._score_reports(t, seg_of, frames_out)
            if i >= n_steps:
                break
            nxt = min((i // clock.imu + 1) * clock.imu, next_cam if next_cam > i else n_steps, n_steps)
            plant.advance(nxt - i, clock.dt, self.inner, cmd[0], cmd[1], armed=cmd[2])
            i = nxt
            if realtime:
                lag = time.monotonic() - (wall0 + i * clock.dt)
                self.lag_s_max = max(self.lag_s_max, lag)
                if lag < 0:
                    time.sleep(-lag)
        wall = time.monotonic() - wall0
        time.sleep(0.2)  # the last reports in flight
        self._score_reports(math.inf, seg_of, frames_out)
        return self._result(log, frames_out, contacts, i * clock.dt, wall, captured)

    def _score_reports(self, t_now: float, seg_of: Dict[float, np.ndarray], out: List[dict]) -> None:
        """Frames with a report, or older than _PENDING_S: their record for the metrics (identity from the truth)."""
        with self.telemetry.lock:
            reports = self.telemetry.reports
            done = [k for k in seg_of if k in reports or t_now - k > _PENDING_S]
            picked = [(k, reports.pop(k, None)) for k in done]
        for k, rep in picked:
            seg = seg_of.pop(k)
            accepted = bool(rep and rep.get("accepted"))
            box = rep.get("box") if rep else None
            identity = None
            if accepted and box is not None:
                identity = frame_identity(_SegFrame(seg.astype(np.int32)), box)
            out.append({"t": k, "accepted": accepted, "identity": identity, "reported": rep is not None,
                        "reason": rep.get("reason", "") if rep else "not processed"})

    def _result(self, log, frames_out, contacts, sim_s: float, wall: float, captured: List[float]) -> SitlResult:
        arr = {k: np.asarray(v) for k, v in log.items()}
        tel = self.telemetry
        t_start = math.inf
        if self.sim.metrics_start == "start":
            t_start = 0.0
        elif tel.t_acquired is not None:
            t_start = tel.t_acquired + self.sim.settle_s
        frames_out.sort(key=lambda r: r["t"])
        min_clear = contacts.min_clearance_m
        metrics = compute_metrics(arr, frames_out, self.world.d_safe_m, sim_s, wall,
                                  self.clock.record * self.clock.dt, contacts.collisions,
                                  min_clear if math.isfinite(min_clear) else float("nan"), t_start,
                                  ground_strikes=contacts.ground_strikes)
        t0 = self.standin._t0
        extra = {
            "scenario": self.scenario, "seed": self.seed, "frames_captured": len(captured),
            "frames_reported": sum(1 for r in frames_out if r["reported"]),
            "frame_reasons_by_second": _reasons_by_second(frames_out),
            "frames_dropped_by_server": self.camera_server.frames_dropped,
            "t_acquired": tel.t_acquired, "lag_s_max": round(self.lag_s_max, 4),
            "diagnostics": _velocity_diagnostics(arr, tel.v_W_est, t_start),
            "companion_actions": tel.actions,
            "standin_events": [(round(e.t_s - t0, 3), e.text) for e in self.standin.events],
            "standin_commands": self.standin.commands,
            "faults": {k: v for k, v in vars(self.faults).items() if v is not None},
            "injected": [(round(t, 3), w) for t, _, w in self.injected],
        }
        return SitlResult(metrics, extra, trace=arr)


def _velocity_diagnostics(log: Dict[str, np.ndarray], estimates: List[Tuple[float, List[float]]],
                          t_start: float) -> Dict[str, Any]:
    """``nova sim``'s ``v_W_rmse_mps`` (profile.json) for a SITL run: the companion's v_W estimate of each control
    tick (its telemetry, on the sensor clock) against the true velocity interpolated at that time."""
    if not estimates or len(log["t"]) < 2:
        return {}
    t = np.array([e[0] for e in estimates])
    v = np.array([e[1] for e in estimates], dtype=float)
    truth = np.column_stack([np.interp(t, log["t"], log["v_W"][:, k]) for k in range(3)])
    rows = {"t": t, "v_W_est": v, "v_W": truth}
    return _diagnostics(rows, t_start)


def _reasons_by_second(records: List[dict]) -> Dict[str, Dict[str, int]]:
    """{second: {the pipeline's reason for the frame: count}} (a frame the companion never processed: "not
    processed")."""
    out: Dict[str, Dict[str, int]] = {}
    for r in records:
        d = out.setdefault(str(int(r["t"])), {})
        d[r["reason"]] = d.get(r["reason"], 0) + 1
    return out


class _SegFrame:
    """A frame with only the segmentation, for :func:`nova.sim.runner.frame_identity` (metrics only)."""

    def __init__(self, seg: np.ndarray) -> None:
        self.sim_truth = SimTruth(depth_m=np.zeros((0, 0), np.float32), seg=seg)


def _without_target(frame):
    """The frame with the target out of sight of the simulated detector: its segmentation label cleared (its
    depth pixels stay: an obstacle the detector does not recognise, as behind a wall of the same shape)."""
    truth = frame.sim_truth
    mask = truth.seg == 1
    seg = np.where(mask, 0, truth.seg).astype(truth.seg.dtype)
    return replace(frame, sim_truth=replace(truth, seg=seg))
