"""`nova sitl`: a simulated drone behind MAVLink (UDP, PX4's semantics) and a camera server (TCP)."""

from __future__ import annotations

import argparse
import json
import os

__all__ = ["add_parser", "run"]

SCENARIOS = ("urban-maze", "forest-trail", "building-transition", "elevated-tracking")


def _host_port(text: str, what: str):
    host, sep, port = text.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 <= int(port) <= 65535:
        raise ValueError(f"{what} {text!r} must be HOST:PORT, e.g. 127.0.0.1:14580")
    return host, int(port)


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "sitl", help="software in the loop: a simulated drone on MAVLink + a camera server, paced to the wall clock",
        description="Fly a mission's world, plant and PX4-like rate loop in real time behind a PX4-like MAVLink "
                    "endpoint (UDP) and a camera server (TCP: IMU + frames). Connect `nova run --camera "
                    "sitl:HOST:PORT --fc udp:HOST:PORT`. Writes DIR/metrics.json (the fields of `nova sim`), "
                    "DIR/table.md and DIR/sitl.json at the end.")
    p.add_argument("--scenario", choices=SCENARIOS, required=True, help="mission to fly")
    p.add_argument("--seed", type=int, default=0, help="random seed of the world, plant and sensors")
    p.add_argument("--fast", action="store_true", help="no rendering: geometry-only depth and segmentation")
    p.add_argument("--duration", type=float, default=None, metavar="SECONDS",
                   help="simulated seconds (default: the mission's length)")
    p.add_argument("--out", default="sitl_out", metavar="DIR", help="output folder (default: sitl_out)")
    p.add_argument("--mavlink", default="127.0.0.1:14580", metavar="HOST:PORT",
                   help="the flight controller's MAVLink UDP port (default 127.0.0.1:14580, PX4 SITL's)")
    p.add_argument("--companion", default="127.0.0.1:14540", metavar="HOST:PORT",
                   help="where the flight controller sends (PX4 SITL: the companion's port 14540); 'none': to the "
                        "last sender")
    p.add_argument("--camera", default="127.0.0.1:14600", metavar="HOST:PORT",
                   help="the camera server's TCP port (default 127.0.0.1:14600)")
    p.add_argument("--wait", type=float, default=30.0, metavar="SECONDS",
                   help="start the clock when a camera client connects, waiting at most this long (default 30)")
    p.add_argument("--inject", action="append", default=[], metavar="FAULT",
                   help="hide-target@START:END, camera-stop@T, heartbeat-stop@T or fc-imu-stop@T (simulation seconds; repeatable)")
    p.add_argument("--config", default=None, help="YAML configuration of the stack (rates, vehicle)")
    p.add_argument("--local-position", action="store_true",
                   help="the flight controller has a local position estimate (GPS, optical flow, vision), so it "
                        "accepts Land and Hold; by default it has none, as NOVA's own drone, and refuses them")
    p.add_argument("--log", default=None, metavar="DIR",
                   help="also write DIR/sitl.mcap: the ground truth (poses, velocities, clearance, the rate loop's "
                        "command) and the injected faults, for Foxglove beside nova run's DIR/run.mcap")
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    os.environ.setdefault("MUJOCO_GL", "egl")
    from nova.config import load_config
    from nova.runtime.px4_standin import StandInSettings
    from nova.sitl import Sitl, SitlFaults

    if args.seed < 0:
        raise ValueError(f"--seed must be ≥ 0, got {args.seed}")
    if args.duration is not None and not args.duration > 0:
        raise ValueError(f"--duration must be > 0 s, got {args.duration}")
    faults = SitlFaults.parse(args.inject)
    companion = None if args.companion == "none" else _host_port(args.companion, "--companion")
    sitl = Sitl(args.scenario, seed=args.seed, fast=args.fast, duration_s=args.duration,
                config=load_config(args.config), mavlink_bind=_host_port(args.mavlink, "--mavlink"),
                companion=companion, camera_bind=_host_port(args.camera, "--camera"), faults=faults,
                standin=StandInSettings(local_position=args.local_position))
    (h, fp), (ch, cp) = sitl.fc_address, sitl.camera_address
    fc = f"udp:{companion[0]}:{companion[1]}" if companion else f"udpout:{h}:{fp}"
    print(f"nova sitl: {args.scenario} seed {args.seed}{' (fast)' if args.fast else ''}: MAVLink udp {h}:{fp}, "
          f"camera server tcp {ch}:{cp}; connect with `nova run --camera sitl:{ch}:{cp} --fc {fc}`", flush=True)
    result = sitl.run(realtime=True, wait_for_client_s=args.wait)
    result.write(args.out, args.scenario + (" (sitl, fast)" if args.fast else " (sitl)"))
    if args.log:
        from pathlib import Path

        from nova.runtime.mcap_log import write_trace_log

        write_trace_log(Path(args.log) / "sitl.mcap", result.trace,
                        {"scenario": args.scenario, "seed": args.seed, "fast": bool(args.fast),
                         "metrics": result.metrics}, tuple(result.extra.get("injected", ())))
    print(json.dumps(result.metrics, indent=2))
    return 0
