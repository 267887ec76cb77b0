"""`nova bench runtime`: fly `nova run` against a `nova sitl` process on loopback and report the latency camera
frame → command, the control tick's jitter and the mission's metrics (docs/runtime.md)."""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Optional, Sequence

NAME = "runtime"
HELP = "nova run against a nova sitl process: latency frame → command, control-tick jitter, mission metrics"

_ADDR = re.compile(r"MAVLink udp ([\d.]+):(\d+), camera server tcp ([\d.]+):(\d+)")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scenario", default="urban-maze",
                        choices=("urban-maze", "forest-trail", "building-transition", "elevated-tracking"))
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--duration", type=float, default=20.0, metavar="SECONDS",
                        help="simulated seconds of the SITL (the runtime runs until it ends)")
    parser.add_argument("--rendered", action="store_true", help="the SITL renders with MuJoCo (default: fast mode)")
    parser.add_argument("--out", default=None, metavar="DIR", help="keep the SITL's metrics.json / sitl.json here")
    parser.add_argument("--log", default=None, metavar="DIR",
                        help="nova run writes its run log to DIR/run.mcap (the logging's cost: compare with a run "
                             "without)")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="a configuration value of nova run, e.g. runtime.tick_on_frame=true (repeatable)")


def measure(scenario: str, seed: int, duration_s: float, fast: bool, out_dir: Path,
            log_dir: Optional[str] = None, overrides: Sequence[str] = ()) -> dict:
    """Start `nova sitl` (ephemeral ports), fly `nova run --arm --yes` against it until it ends; the runtime's
    summary, the SITL's metrics and its extras. ``overrides``: KEY=VALUE items for nova run's configuration."""
    from nova.config import NovaConfig, parse_overrides
    from nova.runtime.cli import fly

    if not duration_s > 0:
        raise ValueError(f"--duration must be > 0 s, got {duration_s}")
    config = NovaConfig(**parse_overrides(list(overrides), {}))  # a bad item is a ValueError before any process
    cmd = [sys.executable, "-m", "nova", "sitl", "--scenario", scenario, "--seed", str(seed), "--duration",
           str(duration_s), "--out", str(out_dir), "--mavlink", "127.0.0.1:0", "--camera", "127.0.0.1:0",
           "--companion", "none"] + (["--fast"] if fast else [])
    env = dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)
    try:
        line = ""
        end = time.monotonic() + 120
        while time.monotonic() < end:
            line = proc.stdout.readline()
            m = _ADDR.search(line)
            if m or not line:
                break
        if not m:
            raise RuntimeError(f"nova sitl did not start: {line.strip() or proc.poll()}")
        fc = f"udpout:{m.group(1)}:{m.group(2)}"
        code, summary = fly(f"sitl:{m.group(3)}:{m.group(4)}", fc, config, True, True, duration_s + 30.0,
                            log_dir=log_dir)
        proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            proc.terminate()
            proc.wait(timeout=10)
    if code != 0:
        raise RuntimeError(f"nova run exited with {code} (arming refused?)")
    return {"runtime": summary, "metrics": json.loads((out_dir / "metrics.json").read_text()),
            "sitl": json.loads((out_dir / "sitl.json").read_text())}


def run(args: argparse.Namespace) -> int:
    if args.out:
        out = Path(args.out)
        res = measure(args.scenario, args.seed, args.duration, not args.rendered, out, args.log, args.overrides)
    else:
        with tempfile.TemporaryDirectory() as tmp:
            res = measure(args.scenario, args.seed, args.duration, not args.rendered, Path(tmp), args.log,
                          args.overrides)
    r, m, s = res["runtime"], res["metrics"], res["sitl"]
    if args.json:
        print(json.dumps(res, indent=2))
        return 0
    lat, lc = r["latency_capture_to_command_ms"], r["latency_capture_to_processed_ms"]
    jit, wait, comp = r["control_tick_jitter_ms"], r["control_tick_lock_wait_ms"], r["control_tick_compute_ms"]
    per = r["perception_ms"]
    nan = {"median": float("nan"), "p99": float("nan"), "max": float("nan"), "n": 0}
    per_locked = r.get("perception_locked_ms", nan)
    ac, ap = r["latency_arrival_to_command_ms"], r["latency_arrival_to_processed_ms"]
    print(f"{args.scenario} seed {args.seed}, {args.duration:g} s, {'rendered' if args.rendered else 'fast'}"
          + (f", {' '.join(args.overrides)}" if args.overrides else ""))
    print("| quantity | median ms | p99 ms | max ms | n |")
    print("|---|---:|---:|---:|---:|")
    for name, q in (("capture → command sent", lat), ("capture → frame processed", lc),
                    ("arrival → command sent", ac), ("arrival → frame processed", ap), ("perception", per),
                    ("perception under the pipeline's lock", per_locked),
                    ("control tick jitter (start − deadline)", jit), ("control tick lock wait", wait),
                    ("control tick compute + send", comp)):
        print(f"| {name} | {q['median']:.2f} | {q['p99']:.2f} | {q['max']:.2f} | {q['n']} |")
    print(f"frames: captured {s['frames_captured']}, processed {r['frames_processed']}, dropped by the newest-frame "
          f"rule {r['frames_dropped_newest_only']}, by the server {s['frames_dropped_by_server']}; SITL lag max "
          f"{s['lag_s_max'] * 1000:.0f} ms")
    print(f"mission: collisions {m['collisions']}, detection {100 * m['detection_rate']:.1f} %, distance min "
          f"{m['distance_m_min']:.2f} m (d_safe {m['d_safe_m']:.1f}), lost {m['lost_target_s']:.2f} s")
    print("control ticks:", r.get("control_ticks"))
    print("failsafe events:", [e[1] for e in r["failsafe_events"]])
    if r.get("log"):
        lg = r["log"]
        size = Path(lg["path"]).stat().st_size / 1e6 if Path(lg["path"]).exists() else float("nan")
        print(f"log: {lg['path']} {size:.0f} MB, written {sum(lg['written'].values())} messages, dropped "
              f"{lg['dropped_total']}, queue max {lg['queue_mb_max']} MB, writer busy {lg['writer_busy_s']} s")
    return 0
