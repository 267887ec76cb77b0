"""A forced detector blackout and what the re-acquisition has to go on (docs/detector.md, "The prompt"): how far
the last accepted position and the UKF's coasted prediction are from the truth 1, 2 and 3 s into the blackout, and
which object the first accepted frame after it is. Fast mode and the simulated detector unless --render /
--detector; the blackout is the campaigns' ``detector-blackout`` fault, at --onset.

    PYTHONPATH=python python scripts/reprompt_trace.py urban-maze 0 --onset 10 [--blackout 3] [--render]
        [--detector onnx] [--config F]
"""

from __future__ import annotations

import argparse

import numpy as np

from nova.campaigns.faults import FaultyPipeline, activate, parse_faults
from nova.config import load_config
from nova.detection.factory import with_detector
from nova.pipeline import Pipeline
from nova.sim.config import SimConfig
from nova.sim.runner import make_mission_world, run_mission


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("scenario")
    p.add_argument("seed", type=int)
    p.add_argument("--onset", type=float, required=True, help="blackout start (sim s)")
    p.add_argument("--blackout", type=float, default=3.0, help="blackout length (s)")
    p.add_argument("--after", type=float, default=5.0, help="simulated seconds flown after the blackout")
    p.add_argument("--render", action="store_true")
    p.add_argument("--detector", default=None, help="simulated | onnx | onnx:PATH (onnx renders RGB)")
    p.add_argument("--config", default=None)
    a = p.parse_args()
    config = with_detector(load_config(a.config), a.detector)
    neural = config.perception.detector.backend != "simulated"
    render = a.render or neural
    world, config = make_mission_world(a.scenario, seed=a.seed, render=render, config=config, render_rgb=neural)
    duration = a.onset + a.blackout + a.after
    frac = a.onset / duration
    active = activate(parse_faults(f"detector-blackout:duration_s={a.blackout}:onset_frac={frac}/{frac}"),
                      a.seed, duration)
    res = run_mission(world, seed=a.seed, duration_s=duration, config=config, sim=SimConfig(render=render),
                      pipeline_factory=lambda c, det, mono, s: FaultyPipeline(Pipeline(c, det, mono, s), active))
    t, p_est = np.asarray(res.log["t"]), np.asarray(res.log["p_T_est"])
    frames, onset = res.frames, active[0].onset_s
    before = [f for f in frames if f["accepted"] and f["t"] < onset]
    if not before:
        raise SystemExit("the target was never accepted before the blackout: choose a later --onset")
    last = before[-1]
    print(f"{a.scenario} seed {a.seed}, blackout {onset:.2f}–{onset + a.blackout:.2f} s "
          f"({'rendered' if render else 'fast'}, detector {config.perception.detector.backend})")
    print("into the blackout s   |last accepted − truth| m   |UKF prediction − truth| m   target moved m")
    for dt in np.arange(1.0, a.blackout + 1e-9, 1.0):
        f = min(frames, key=lambda fr: abs(fr["t"] - (onset + dt)))
        i = min(int(np.searchsorted(t, f["t"])), len(t) - 1)
        truth = np.asarray(f["p_T_true"])
        print(f"{dt:20.0f}   {np.linalg.norm(last['p_T_measured'] - truth):25.2f}   "
              f"{np.linalg.norm(p_est[i] - truth):26.2f}   {np.linalg.norm(truth - last['p_T_true']):13.2f}")
    back = [f for f in frames if f["t"] >= onset + a.blackout and f["accepted"]]
    if back:
        print(f"re-acquired {back[0]['t'] - onset - a.blackout:.3f} s after the blackout, identity "
              f"{back[0]['identity']} (1: the target), identity switches {res.metrics['identity_switches']}, "
              f"re-prompt frames {res.counters.get('reprompts', 0)}")
    else:
        print("not re-acquired")


if __name__ == "__main__":
    main()
