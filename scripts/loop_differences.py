"""Which difference between `nova sitl` + `nova run` and `nova sim` makes urban-maze seed 0 pass close at 59.4 s
(docs/runtime.md, "Measurements")? `nova sim` (fast, 60 s) with one difference at a time, as a pipeline wrapper:

    python scripts/loop_differences.py none [LATENCY_S]   # the reference (perception latency, default 0.04 s)
    python scripts/loop_differences.py attitude-late      # attitude stamped 0-20 ms after the truth (on arrival)
    python scripts/loop_differences.py drop5              # 5 % of the frames never processed
    python scripts/loop_differences.py command-late       # each command one control tick (20 ms) late
    python scripts/loop_differences.py detector-seed K    # no difference but another draw of the simulated detector
"""
import sys
import numpy as np
from nova.pipeline import Pipeline
from nova.sim.config import SimConfig
from nova.sim.runner import make_mission_world, run_mission

kind = sys.argv[1]
rng = np.random.default_rng(1)
detector = None
if kind == "detector-seed":
    from nova.detection import SimulatedDetector

    detector = SimulatedDetector(input_size=(320, 256), seed=int(sys.argv[2]))

def factory(c, det, mono, s):
    p = Pipeline(c, det, mono, s)
    if kind == "attitude-late":  # stamped 0-20 ms after the truth, as on arrival
        orig = p.on_attitude
        p.on_attitude = lambda t, q: orig(t + rng.uniform(0.0, 0.02), q)
    if kind == "drop5":  # 5 % of frames never processed
        orig_f = p.on_frame
        def on_frame(frame):
            if rng.random() < 0.05:
                from nova.pipeline.messages import FrameReport
                return FrameReport(t=frame.t, crop=(0, 0, 1, 1), detections=[], reason="dropped")
            return orig_f(frame)
        p.on_frame = on_frame
    if kind == "command-late":  # the command of the previous tick (20 ms of loop delay more)
        orig_c = p.control
        prev = {}
        def control(t):
            cmd = orig_c(t)
            out = prev.get("c", cmd)
            prev["c"] = cmd
            return out
        p.control = control
    return p

w, cfg = make_mission_world("urban-maze", seed=0, render=False, render_rgb=False)
latency = float(sys.argv[2]) if len(sys.argv) > 2 and kind == "none" else 0.04
sim = SimConfig(render=False, perception_latency_s=latency)
r = run_mission(w, seed=0, duration_s=60, config=cfg, sim=sim, pipeline_factory=factory, detector=detector)
t, c = r.log["t"], r.log["clearance"]
y = r.log["p_W"][np.argmin(abs(t - 58.4)), 1]
sel = (t > 56) & (t < 60)
print(kind, sys.argv[2:], "min clearance 56-60 s: %.2f at %.2f; whole run %.2f; collisions %d; y at 58.4 s %.2f m"
      % (c[sel].min(), t[sel][c[sel].argmin()], r.metrics["min_clearance_m"], r.metrics["collisions"], y))
