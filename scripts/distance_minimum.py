"""Where a mission's closest approach to the target happens, and what the target did then (docs/detector.md, "In
the loop"): one whole mission; prints the horizontal distance minimum (after 3 s) and, every 0.5 s from 4 s
before it to 2 s after, the distance, the target's speed and acceleration and the drone's speed (simulator truth,
read after the run).

    PYTHONPATH=python MUJOCO_GL=egl python scripts/distance_minimum.py building-transition 0 [--render] \\
        [--detector onnx] [--sim-ukf KEY=VALUE ...]
"""

from __future__ import annotations

import argparse
import sys

import numpy as np


def main(argv) -> int:
    from nova.config import NovaConfig
    from nova.sim.config import SimConfig, parse_sim_ukf_noise
    from nova.sim.runner import make_mission_world, run_mission

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("scenario")
    ap.add_argument("seed", type=int)
    ap.add_argument("--render", action="store_true", help="rendered (MuJoCo) mode instead of fast")
    ap.add_argument("--detector", default=None, help="simulated (default) or onnx[:PATH] (rendered only)")
    ap.add_argument("--sim-ukf", action="append", default=[], metavar="KEY=VALUE",
                    help="an entry of nova.sim.config.SIM_UKF_NOISE (repeatable)")
    args = ap.parse_args(argv)
    from nova.detection.factory import with_detector

    config = with_detector(NovaConfig(), args.detector)
    neural = config.perception.detector.backend != "simulated"
    if neural and not args.render:
        raise SystemExit("a neural detector needs --render (fast mode renders no RGB)")
    world, config = make_mission_world(args.scenario, args.seed, render=args.render, config=config,
                                       render_rgb=neural)
    res = run_mission(world, args.seed, None, config,
                      SimConfig(render=args.render, ukf_noise=parse_sim_ukf_noise(args.sim_ukf)))
    log = res.log
    t = np.asarray(log["t"])
    rel = np.asarray(log["p_W"]) - np.asarray(log["target_p_W"])
    d = np.hypot(rel[:, 0], rel[:, 1])
    v_drone = np.linalg.norm(np.asarray(log["v_W"])[:, :2], axis=1)
    k = int(np.argmin(np.where(t > 3.0, d, np.inf)))
    print(f"{args.scenario} seed {args.seed} ({'rendered' if args.render else 'fast'}, detector "
          f"{args.detector or 'simulated'}, sim UKF {args.sim_ukf or 'default'}): distance min "
          f"{res.metrics['distance_m_min']:.2f} m; horizontal minimum {d[k]:.2f} m at t = {t[k]:.2f} s")
    print("t s | distance m | target speed m/s | target accel x, y m/s² | drone speed m/s")
    for tt in np.arange(max(0.0, t[k] - 4.0), t[k] + 2.01, 0.5):
        j = int(np.argmin(abs(t - tt)))
        ts = world.target_state(float(tt))
        print(f"{tt:6.2f} | {d[j]:5.2f} | {np.linalg.norm(ts.v_W[:2]):5.2f} | {ts.a_W[0]:+5.2f}, {ts.a_W[1]:+5.2f} | "
              f"{v_drone[j]:5.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
