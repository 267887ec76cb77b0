"""`nova run`: the onboard runtime against a camera source and a PX4 flight controller."""

from __future__ import annotations

import argparse
import json
import logging
import math
import sys
import time
from pathlib import Path
from typing import Any, Callable, Optional

__all__ = ["add_parser", "add_replay_parser", "open_camera", "replay_log", "run"]


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "run", help="the onboard runtime: camera → pipeline → PX4 offboard, with the failsafes",
        description="Run NOVA's pipeline in real time on a camera source and fly a PX4 flight controller in "
                    "OFFBOARD (body rates + thrust over MAVLink). Without --arm it never switches the mode or "
                    "arms: it streams idle setpoints and reports. docs/runtime.md.")
    p.add_argument("--camera", required=True, metavar="SOURCE",
                   help="sitl[:HOST:PORT] (the camera server of `nova sitl`, default 127.0.0.1:14600), "
                        "replay:LOG (a run log in real time), realsense (the only D455 connected), "
                        "realsense:SERIAL or realsense:FILE.db3 (a librealsense recording in real time)")
    p.add_argument("--fc", required=True, metavar="ADDRESS",
                   help="udp:HOST:PORT (listen, PX4 SITL sends to 14540), udpout:HOST:PORT, serial:DEVICE:BAUD, or "
                        "'replay' with --camera replay:LOG (the log's attitude; nothing is sent to a vehicle)")
    p.add_argument("--config", default=None, help="YAML configuration of the stack (runtime.failsafe among it)")
    p.add_argument("--arm", action="store_true", help="switch to OFFBOARD and arm, after a confirmation line")
    p.add_argument("--yes", action="store_true", help="answer the arming confirmation (scripts, tests)")
    p.add_argument("--duration", type=float, default=None, metavar="SECONDS",
                   help="run this long (default: until the camera stream has ended and the flight controller is "
                        "disarmed or silent, or Ctrl-C)")
    p.add_argument("--detector", default=None, metavar="simulated|onnx|onnx:PATH",
                   help="the target detector (sets perception.detector): a real camera needs a network, NOVA's "
                        "shipped ONNX model (onnx) or a YOLOv8/11 ONNX file")
    p.add_argument("--prompt", default=None, metavar="most-confident|index:K|pixel:X,Y",
                   help="which box of the whole-frame prompt is the target: the most confident (default, the seed's "
                        "rule), the K-th by decreasing confidence (0: the most confident), or the smallest holding "
                        "full-image pixel X,Y (sets perception.prompt; docs/detector.md, \"The prompt\")")
    p.add_argument("--depth", default=None, metavar="none|onnx|onnx:PATH",
                   help="the monocular relative-disparity network that completes a real camera's stereo depth: none "
                        "(the stereo alone; what the default, the simulator's stand-in, means for a real camera), "
                        "NOVA's shipped network (onnx) or a fixed-size ONNX file (sets perception.depth_network)")
    p.add_argument("--imu", default=None, choices=("camera", "fc"),
                   help="the IMU the pipeline runs on: the camera source's own (camera, default) or the flight "
                        "controller's HIGHRES_IMU, asked for at imu.rate_hz (fc; sets runtime.imu_source)")
    p.add_argument("--log", default=None, metavar="DIR",
                   help="write DIR/run.mcap (sensors, detections, estimate, plan, commands, failsafe events: "
                        "Foxglove opens it, `nova replay` re-runs it; runtime.log in the configuration) and "
                        "DIR/run.json (the summary)")
    p.set_defaults(func=run)
    return p


def open_camera(spec: str, timeout_s: float = 10.0, config=None):
    """The camera source of ``--camera``; ValueError for what is not a source (or a source that fails its checks,
    before anything arms)."""
    from nova.runtime.camera_stream import CameraStreamClient

    if spec == "sitl" or spec.startswith("sitl:"):
        return CameraStreamClient(spec[5:] if spec.startswith("sitl:") else "127.0.0.1:14600", timeout_s).connect()
    if spec.startswith("replay:"):
        from nova.runtime.replay_source import ReplaySource

        path = Path(spec[7:])
        return ReplaySource(path / "run.mcap" if path.is_dir() else path)
    if spec == "realsense" or spec.startswith("realsense:"):
        from nova.config import NovaConfig
        from nova.runtime.realsense import open_realsense

        return open_realsense(spec, config if config is not None else NovaConfig())
    raise ValueError(f"--camera {spec!r} must be sitl[:HOST:PORT], replay:LOG or realsense[:SERIAL|:FILE]")


def build_pipeline(config, hello: dict, tap: bool = False):
    """The pipeline for a camera source: a SITL camera gets the simulator's sensors (the simulated detector and
    mono-depth, which read the frames' simulated truth, or the configured network), seeded from the SITL's seed;
    a real camera the configured networks (``perception.detector.backend: onnx``; ``perception.depth_network``, else
    the stereo depth alone). ``tap``: the controller wrapped in a
    :class:`~nova.runtime.mcap_log.ControllerTap` (the log's NMPC plan; the commands are the same)."""
    from nova.pipeline import Pipeline
    from nova.sim.runner import default_sensors

    if "seed" in hello:
        detector, mono = default_sensors(None, config, int(hello["seed"]))
    elif config.perception.detector.backend == "onnx":
        from nova.depth import depth_network
        from nova.detection import neural_detector

        # The configured depth network (--depth onnx:PATH); the simulated one reads the simulator's true depth, so a
        # real camera without a network has the stereo depth alone, without completion.
        dn = config.perception.depth_network
        detector = neural_detector(config.perception.detector)
        mono = depth_network(dn) if dn.backend != "simulated" else None
    else:
        raise ValueError("a real camera needs a real detector: --detector onnx[:PATH] (perception.detector."
                         "backend: onnx); the simulated one reads the simulator's labels")
    pipeline = Pipeline(config, detector, mono)
    if tap:
        from nova.runtime.mcap_log import ControllerTap

        pipeline.controller = ControllerTap(pipeline.controller)
    return pipeline


def open_log(log_dir, config, hello: dict, camera_spec: str):
    """A started :class:`~nova.runtime.mcap_log.RunLog` at ``log_dir/run.mcap`` with what replay needs to rebuild
    the pipeline: the resolved configuration and the camera source's hello."""
    from nova import __version__
    from nova.runtime.mcap_log import RunLog

    meta = {"version": __version__, "config": config.model_dump(mode="json"), "source": hello,
            "camera": camera_spec, "created_unix_s": time.time()}
    return RunLog(Path(log_dir) / "run.mcap", config.runtime.log, meta, camera=config.camera).start()


def _confirm(yes: bool) -> Callable[[str], bool]:
    if yes:
        return lambda prompt: True

    def ask(prompt: str) -> bool:
        if not sys.stdin.isatty():
            print("nova run: no terminal to confirm arming on; pass --yes to confirm from a script",
                  file=sys.stderr)
            return False
        return input(prompt + "[type 'yes'] ").strip() == "yes"

    return ask


def run(args: argparse.Namespace) -> int:
    from nova.config import load_config
    from nova.runtime.transport import parse_fc_address

    if args.duration is not None and not args.duration > 0:
        raise ValueError(f"--duration must be > 0 s, got {args.duration}")
    if args.yes and not args.arm:
        raise ValueError("--yes answers the arming confirmation: it needs --arm")
    if args.fc == "replay":
        if not args.camera.startswith("replay:"):
            raise ValueError("--fc replay plays a log's attitude: it needs --camera replay:LOG")
    else:
        parse_fc_address(args.fc)  # a bad address fails before anything opens
    if args.log and (Path(args.log) / "run.mcap").exists():
        raise ValueError(f"--log {args.log}: {Path(args.log) / 'run.mcap'} exists; a run log is never overwritten")
    from nova.depth.factory import with_depth
    from nova.detection.factory import with_detector, with_prompt

    config = with_depth(with_prompt(with_detector(load_config(args.config), args.detector), args.prompt), args.depth)
    if args.imu is not None:
        config = config.updated({"runtime": {"imu_source": "flight_controller" if args.imu == "fc" else "camera"}})
    if args.fc == "replay" and args.imu == "fc":
        raise ValueError("--fc replay plays the log's IMU samples as the camera source's: leave --imu fc out")
    code, summary = fly(args.camera, args.fc, config, args.arm, args.yes, args.duration, log_dir=args.log)
    if args.log:
        out = Path(args.log)
        out.mkdir(parents=True, exist_ok=True)
        (out / "run.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(json.dumps(summary, indent=2))
    return code


def fly(camera_spec: str, fc: str, config, arm: bool, yes: bool, duration_s: Optional[float],
        log_dir: Optional[str] = None):
    """Open the camera and the link, run the runtime (arming only with ``arm``), end it; (exit code, summary).
    Exit code 3: arming refused (nothing armed). ``log_dir``: write ``log_dir/run.mcap`` (:func:`open_log`)."""
    from nova.runtime import OffboardSettings, Px4Offboard, ThrustModel
    from nova.runtime.runner import Runtime

    camera = open_camera(camera_spec, config=config)
    log = None
    try:
        config = config.updated(camera.hello.get("config_updates", {}))
        pipeline = build_pipeline(config, camera.hello, tap=log_dir is not None)
        fs = config.runtime.failsafe
        if fc == "replay":
            from nova.runtime.replay_source import ReplayLink

            link = ReplayLink(camera).start()
        else:
            link = Px4Offboard(fc, ThrustModel.from_vehicle(config.control.vehicle),
                               OffboardSettings(heartbeat_timeout_s=fs.heartbeat_timeout_s,
                                                stream_rate_hz=config.runtime.setpoint_stream_hz)).start()
        try:
            log = open_log(log_dir, config, camera.hello, camera_spec) if log_dir is not None else None
        except Exception:
            link.close()
            raise
    except Exception:
        camera.close()
        raise
    sensor_clock = camera.hello.get("fc_time") == "sensor_clock" or fc == "replay"
    if fc == "replay" and config.runtime.imu_source == "flight_controller":  # a log made with the FC's IMU
        config = config.updated({"runtime": {"imu_source": "camera"}})  # its samples come back from the log
    runtime = Runtime(config, pipeline, camera, link, fc_time_is_sensor_clock=sensor_clock, log=log).start()
    streams = StreamRequests(link, config).start() if fc != "replay" else None
    code = 0
    try:
        if arm:
            code = _arm(runtime, link, config, yes, streams)
        else:
            print("nova run: not arming (no --arm): idle setpoints only; the flight controller keeps its mode",
                  flush=True)
        if code == 0:
            _wait(runtime, link, camera, duration_s)
    except KeyboardInterrupt:
        print("nova run: interrupted", file=sys.stderr)
    finally:
        if streams is not None:
            streams.stop()
        _finish(runtime, link, camera)
        if log is not None:
            log.close()
    summary = runtime.summary()
    summary["fc_streams"] = None if streams is None else dict(streams.results)
    return code, summary


class StreamRequests:
    """What ``nova run`` asks the flight controller to stream, once its heartbeat is heard (a thread, so that
    nothing waits for it): ATTITUDE_QUATERNION at ``runtime.attitude_rate_hz`` (a refusal is a warning: PX4
    streams it to a companion anyway) and, with ``runtime.imu_source: flight_controller``, HIGHRES_IMU at
    ``imu.rate_hz`` (a refusal is an error, and arming is refused without IMU samples). :attr:`results`: message
    name → "accepted" or the refusal's text."""

    def __init__(self, link, config) -> None:
        import threading

        self.link = link
        self.wanted = []
        if config.runtime.attitude_rate_hz > 0:
            self.wanted.append(("ATTITUDE_QUATERNION", float(config.runtime.attitude_rate_hz)))
        self.fc_imu = config.runtime.imu_source == "flight_controller"
        if self.fc_imu:
            self.wanted.append(("HIGHRES_IMU", float(config.imu.rate_hz)))
        self.results: dict = {}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="nova-fc-streams", daemon=True)

    def start(self) -> "StreamRequests":
        if self.wanted:
            self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=3.0)

    def _run(self) -> None:
        from nova.runtime.px4_offboard import FlightControllerRefused

        while not self._stop.is_set() and not self.link.wait_for_heartbeat(0.2):
            pass
        for name, rate in self.wanted:
            if self._stop.is_set():
                return
            try:
                self.link.request_message_interval(name, rate)
                self.results[name] = "accepted"
            except (FlightControllerRefused, RuntimeError) as exc:
                self.results[name] = str(exc)
                level = logging.ERROR if name == "HIGHRES_IMU" else logging.WARNING
                logging.getLogger(__name__).log(level, "nova run: %s at %g Hz not set: %s", name, rate, exc)


def _arm(runtime, link, config, yes: bool, streams: Optional[StreamRequests] = None) -> int:
    from nova.runtime.px4_offboard import FlightControllerRefused

    wait = config.runtime.arm_wait_s
    end = time.monotonic() + wait
    fc_imu = streams is not None and streams.fc_imu
    while time.monotonic() < end:
        st = link.status()
        if not st.heartbeat_lost and st.stream_s >= link.settings.prestream_s and st.landed_state != "undefined" \
                and (not fc_imu or runtime.imu_counts["fed"] > 0):
            break
        time.sleep(0.05)
    if fc_imu and runtime.imu_counts["fed"] == 0:
        asked = streams.results.get("HIGHRES_IMU", "no answer yet")
        print(f"nova run: arming refused: no IMU sample from the flight controller within {wait:g} s "
              f"(runtime.imu_source: flight_controller; HIGHRES_IMU at {config.imu.rate_hz:g} Hz: {asked}; "
              f"received {link.imu_received}, before the camera's clock {runtime.imu_counts['fc_before_clock']}); "
              "nothing was sent", file=sys.stderr)
        return 3
    try:
        runtime.arm(_confirm(yes))
    except FlightControllerRefused as exc:
        print(f"nova run: {exc}", file=sys.stderr)
        return 3
    print("nova run: OFFBOARD and armed", flush=True)
    return 0


def _wait(runtime, link, camera, duration_s: Optional[float]) -> None:
    end = math.inf if duration_s is None else time.monotonic() + duration_s
    while time.monotonic() < end:
        st = link.status()
        if camera.ended.is_set() and (not st.armed or st.heartbeat_lost):
            break  # the stream is over and nothing is flying, or the flight controller is gone too
        time.sleep(0.05)


def _finish(runtime: Any, link: Any, camera: Any) -> None:
    """In the air at the end of the run: the lost action first (land), streaming the hold for up to 10 s."""
    st = link.status()
    if runtime.armed and st.armed and st.landed_state != "on_ground" and st.mode == "OFFBOARD":
        print("nova run: ending in flight: landing", flush=True)
        try:
            link.hold()
            link.land()
        except Exception as exc:
            print(f"nova run: land not accepted: {exc}", file=sys.stderr)
    runtime.stop()
    link.close()
    camera.close()


def add_replay_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "replay", help="re-run the pipeline on a run log (nova run --log) and compare its commands",
        description="Rebuild the pipeline from LOG's configuration and camera source, feed it the logged IMU "
                    "samples, attitudes and frames in the order the run took them, and compare each control "
                    "tick's command with the logged one (identical for a deterministic configuration). Exit "
                    "code 1 when the largest difference exceeds --tolerance. docs/runtime.md, \"Replay\".")
    p.add_argument("log", metavar="LOG", help="a run log: DIR/run.mcap or DIR")
    p.add_argument("--tolerance", type=float, default=0.0,
                   help="largest thrust (N) or body-rate (rad/s) difference accepted (default 0: identical)")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.set_defaults(func=replay_log)
    return p


def replay_log(args: argparse.Namespace) -> int:
    from nova.runtime.replay import replay

    if not args.tolerance >= 0:
        raise ValueError(f"--tolerance must be ≥ 0, got {args.tolerance}")
    path = Path(args.log)
    if path.is_dir():
        path = path / "run.mcap"
    res = replay(path)
    d = res.as_dict()
    worst = max(res.max_thrust_diff_N, res.max_rate_diff_radps)
    ok = worst <= args.tolerance and res.mode_mismatches == 0 and (args.tolerance > 0 or
                                                                    res.identical == res.commands)
    if args.json:
        print(json.dumps(dict(d, ok=ok), indent=2))
    else:
        print(f"nova replay {path}: {res.commands} control ticks, {res.identical} identical; largest difference "
              f"thrust {res.max_thrust_diff_N:.3g} N, body rates {res.max_rate_diff_radps:.3g} rad/s; mode "
              f"mismatches {res.mode_mismatches}")
        print(f"inputs: {res.imu} IMU samples, {res.attitudes} attitudes, {res.frames} frames "
              f"({res.frames_missing} without their images); log drops: {res.log_dropped or 'none'}")
        if res.first_difference is not None:
            print("first difference:", json.dumps(res.first_difference))
        for e in res.errors[:5]:
            print("error:", e)
    return 0 if ok else 1
