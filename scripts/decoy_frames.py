"""Each camera frame's detections around a crossing decoy (docs/simulation.md, "Whole missions with a degraded
motor, a crossing decoy"): the mission flown with the campaigns' ``decoy-crossing`` fault, and for every frame from
T0 to T1 s around the fault's onset the detector's boxes with their true identity (1 the target, 2… the decoys, the
walker last), the box's histogram-mode depth as it is, and the depth the pipeline uses (occlusion-aware ranging).

    python scripts/decoy_frames.py building-transition 40 -0.7 -0.2
"""

from __future__ import annotations

import argparse

import nova.pipeline.pipeline as pipeline_module
from nova.campaigns.faults import activate, crossing_walks, parse_faults
from nova.sim.runner import frame_identity, make_mission_world, run_mission
from nova.sim.world import mission_duration_s


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("scenario")
    p.add_argument("seed", type=int)
    p.add_argument("t0", type=float, help="from this many s after the onset")
    p.add_argument("t1", type=float, help="to this many s after the onset")
    p.add_argument("--fault", default="decoy-crossing", help="the fault list (default decoy-crossing)")
    a = p.parse_args()
    faults = parse_faults(a.fault)
    world, config = make_mission_world(
        a.scenario, seed=a.seed, render=False, render_rgb=False,
        walking_decoys=lambda m: crossing_walks(activate(faults, a.seed, mission_duration_s(m)), m))
    onset = activate(faults, a.seed, world.default_duration_s)[0].onset_s
    perceive = pipeline_module.Pipeline.perceive

    def printing(self, frame):
        seen = perceive(self, frame)
        if onset + a.t0 <= frame.t <= onset + a.t1:
            rows = []
            for d, z in seen.ranged:
                z_mode = self.kernels.target_depth(frame.depth_m, seen.completed_depth_m, d.box)
                rows.append((frame_identity(frame, d.box), [round(c) for c in d.box],
                             None if z_mode is None else round(z_mode, 2), None if z is None else round(z, 2)))
            print(f"{frame.t - onset:+.2f} s  (identity, box, depth as it is m, depth used m): {rows}")
        return seen

    pipeline_module.Pipeline.perceive = printing
    print(f"onset {onset:.2f} s")
    run_mission(world, seed=a.seed, duration_s=onset + a.t1 + 0.1, config=config)


if __name__ == "__main__":
    main()
