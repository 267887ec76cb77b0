"""`nova sim`: fly a mission (or all four) in the simulator and write metrics, a table and plots."""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

__all__ = ["add_parser", "run", "sensing_config"]


def add_parser(subparsers) -> argparse.ArgumentParser:
    from nova.config.control import VehicleConfig
    from nova.sim.config import PlantConfig
    from nova.sim.sensing import SensingConfig

    try:
        from nova.sim.world import SCENARIOS
    except ImportError:  # the world package is not installed: keep `nova` usable, fail at run time
        SCENARIOS = ("urban-maze", "forest-trail", "building-transition", "elevated-tracking")

    p = subparsers.add_parser("sim", help="closed-loop simulation of a mission (metrics, table, plots)",
                              description="Fly the onboard pipeline in a simulated mission. Writes DIR/metrics.json, "
                                          "DIR/table.md, DIR/profile.json and PNG plots; a run that collides or "
                                          "comes closer than the CBF radius also DIR/postmortem.{json,md,png}.")
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--scenario", choices=SCENARIOS, help="mission to fly")
    g.add_argument("--all", action="store_true", help="fly the four missions and print the Markdown table")
    p.add_argument("--seed", type=int, default=0, help="random seed (runs are deterministic per seed)")
    p.add_argument("--duration", type=float, default=None, metavar="SECONDS",
                   help="simulated seconds (default: the mission's length)")
    p.add_argument("--out", default="sim_out", metavar="DIR", help="output folder (default: sim_out)")
    p.add_argument("--fast", action="store_true", help="no rendering: geometry-only depth and segmentation")
    p.add_argument("--rgb", action="store_true",
                   help="rendered mode: also draw the RGB image (on with --video; off otherwise: the simulated detector and "
                        "mono-depth read the segmentation and true depth, and the RGB pass is over half of the rendering cost)")
    p.add_argument("--render-scale", type=float, choices=(1.0, 0.5, 0.25), default=1.0,
                   help="rendered mode: MuJoCo draws at this fraction of 640×480 and the images are upsampled by "
                        "repetition (default 1: full resolution; 0.5 is ~4× less fill cost but blockier depth)")
    p.add_argument("--camera-hz", type=float, choices=(30.0, 60.0), default=None,
                   help="camera rate (Hz): sets camera.rate_hz (default: the configuration's, 30)")
    p.add_argument("--control-hz", type=float, default=None,
                   help="control rate (Hz): sets control.rate_hz, the tick and the NMPC's warm-start shift (default: "
                        "the configuration's, 50)")
    p.add_argument("--latency", type=float, default=0.04, metavar="SECONDS", help="perception latency (s)")
    p.add_argument("--plant", choices=tuple(PlantConfig.PROFILES), default=None, metavar="PROFILE",
                   help="the simulated vehicle, a plant profile: " + ", ".join(PlantConfig.PROFILES)
                        + " (default: nominal; docs/simulation.md, \"Plant differences\")")
    p.add_argument("--vehicle", choices=tuple(VehicleConfig.PROFILES), default=None, metavar="PROFILE",
                   help="the controller's vehicle model, a vehicle profile: " + ", ".join(VehicleConfig.PROFILES)
                        + " (sets control.vehicle; default: the configuration's)")
    p.add_argument("--detector", default=None, metavar="simulated|onnx|onnx:PATH",
                   help="the target detector: the simulator's stand-in (default), NOVA's shipped ONNX model, or an "
                        "ONNX model file (YOLOv8/11 layout); a network needs rendered mode and turns --rgb on "
                        "(sets perception.detector; docs/detector.md, \"In the loop\")")
    p.add_argument("--prompt", default=None, metavar="most-confident|index:K|pixel:X,Y",
                   help="which box of the whole-frame prompt is the target: the most confident (default, the seed's "
                        "rule), the K-th by decreasing confidence (0: the most confident), or the smallest holding "
                        "full-image pixel X,Y (sets perception.prompt; docs/detector.md, \"The prompt\")")
    p.add_argument("--depth", default=None, metavar="simulated|none|onnx|onnx:PATH",
                   help="the monocular relative-disparity network that completes the stereo depth: the simulator's "
                        "stand-in (default), none (the stereo alone), NOVA's shipped network (onnx) or a fixed-size "
                        "ONNX file (e.g. a Depth-Anything-V2 export); a network needs rendered mode and turns --rgb on "
                        "(sets "
                        "perception.depth_network; docs/perception.md, \"A monocular network\")")
    p.add_argument("--sensing", default="ideal", metavar="PROFILE|FILE",
                   help="the simulated sensors (issue 15): a sensing profile, " + ", ".join(SensingConfig.PROFILES)
                        + ", or a YAML file of the sensing section (default: ideal, the sensors of every result so "
                          "far; docs/simulation.md, \"Sensing profiles (issue 15)\")")
    p.add_argument("--config", default=None, help="YAML configuration of the stack")
    p.add_argument("--seed-ukf-noise", action="store_true",
                   help="fly with the configuration's UKF noise as is (default: the simulator's tuned noise)")
    p.add_argument("--sim-ukf", action="append", default=[], metavar="KEY=VALUE",
                   help="an entry of the simulator's tuned UKF noise (nova.sim.config.SIM_UKF_NOISE) changed, e.g. "
                        "vision_depth_noise_coeff=0.002 (repeatable; docs/estimation.md, \"How wrong the fixes "
                        "are\")")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.add_argument("--video", action="store_true",
                   help="also write DIR/onboard.gif: the onboard view with the zoom crop and boxes (every 3rd frame)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    os.environ.setdefault("MUJOCO_GL", "egl")
    from nova.config import load_config
    from nova.depth.factory import with_depth
    from nova.detection.factory import with_detector, with_prompt
    from nova.sim.config import PlantConfig, SimConfig, parse_sim_ukf_noise
    from nova.sim.metrics import markdown_table
    from nova.sim.postmortem import FlightRecorder, write_postmortem
    from nova.sim.runner import make_mission_world, run_mission
    from nova.sim.world import SCENARIOS

    if args.duration is not None and not args.duration > 0:
        raise ValueError(f"--duration must be > 0 s, got {args.duration}")
    if (args.control_hz is not None and not args.control_hz > 0) or args.latency < 0:
        raise ValueError("--control-hz must be > 0 and --latency >= 0")
    config = with_depth(with_prompt(with_detector(_stack_config(load_config(args.config), args.camera_hz,
                                                                args.control_hz, args.vehicle), args.detector),
                                    args.prompt), args.depth)
    neural = config.perception.detector.backend != "simulated" or config.perception.depth_network.backend == "onnx"
    if neural and args.fast:
        raise ValueError("--fast renders no RGB image, which a neural detector or depth network needs: fly rendered "
                         "(drop --fast) or with --detector simulated and --depth simulated|none")
    sim = SimConfig(perception_latency_s=float(args.latency), render=not args.fast,
                    tuned_ukf_noise=not args.seed_ukf_noise, ukf_noise=parse_sim_ukf_noise(args.sim_ukf),
                    plant=PlantConfig() if args.plant is None else PlantConfig.profile(args.plant),
                    sensing=sensing_config(args.sensing))
    for module in ("nova.perception", "nova.estimation", "nova.control", "nova.detection", "nova.depth"):
        try:
            __import__(module)
        except ImportError as exc:
            raise ValueError(f"nova sim needs {module}, which is not installed or not built ({exc})") from None
    names = list(SCENARIOS) if args.all else [args.scenario]
    out = Path(args.out)
    rows = []
    for name in names:
        # RGB only where something reads it: the simulated sensors read the segmentation and depth.
        world, mission_config = make_mission_world(name, seed=args.seed, render=not args.fast, config=config,
                                                   render_rgb=args.rgb or args.video or neural,
                                                   render_scale=args.render_scale)
        target = out / name if args.all else out
        video = None
        if args.video:
            from nova.sim.video import OnboardVideo

            video = OnboardVideo(target / "onboard.gif")
        result = run_mission(world, seed=args.seed, duration_s=args.duration, config=mission_config, sim=sim,
                             progress=not args.no_progress, frame_callback=None if video is None else video.add,
                             recorder=FlightRecorder())
        result.write(target, plots=not args.no_plots)
        for line in write_postmortem(result.recording, target, plots=not args.no_plots):  # collisions explained
            print(f"{name}: {line}")
        if video is not None:
            video.save()
        rows.append((name + (" (fast)" if args.fast else ""), result.metrics))
        if not args.all:
            print(json.dumps(result.metrics, indent=2))
    table = markdown_table(rows)
    if args.all:
        (out / "table.md").write_text(table)
    print(table, end="")
    return 0


def sensing_config(spec: str):
    """``--sensing``: a profile name, or a YAML file holding the sensing section (a mapping or a profile name)."""
    from pydantic import ValidationError

    from nova.config.base import ConfigError, load_yaml
    from nova.sim.sensing import SensingConfig

    if spec in SensingConfig.PROFILES:
        return SensingConfig.profile(spec)
    path = Path(spec)
    if not path.is_file():
        raise ValueError(f"--sensing {spec!r} is neither a sensing profile ({', '.join(SensingConfig.PROFILES)}) "
                         "nor a YAML file")
    try:
        return SensingConfig.model_validate(load_yaml(path.read_text()) or {})
    except ValidationError as exc:
        raise ConfigError.from_validation(exc) from None


def _stack_config(config, camera_hz, control_hz, vehicle=None):
    """The stack's configuration with the camera and control rates and the vehicle profile of the command line
    (None: keep)."""
    changes = {}
    if camera_hz is not None:
        changes["camera"] = {"rate_hz": float(camera_hz)}
    control = {}
    if control_hz is not None:
        control["rate_hz"] = float(control_hz)
    if vehicle is not None:
        control["vehicle"] = vehicle
    if control:
        changes["control"] = control
    return config.updated(changes) if changes else config
