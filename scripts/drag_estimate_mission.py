"""The in-flight drag estimate over a whole mission (docs/control.md, "Rotor drag in the model"): d̂_xy every 10 s
and the mission's metrics, with control.drag_estimate.enabled (plus any KEY=VALUE given).

    PYTHONPATH=python MUJOCO_GL=egl python scripts/drag_estimate_mission.py forest-trail 0 [KEY=VALUE ...]

Fast mode; the plant's drag is sim.plant.rotor_drag (0.3 / 0.3 / 0.1 per s by default).
"""

from __future__ import annotations

import sys

import nova.control.controller as controller
from nova.config import NovaConfig, parse_overrides
from nova.sim.config import SimConfig
from nova.sim.runner import make_mission_world, run_mission


def main(argv) -> int:
    if len(argv) < 2:
        print(__doc__, file=sys.stderr)
        return 2
    scenario, seed = argv[0], int(argv[1])
    seen = []
    command = controller.NmpcController.command

    def recording(self, inp):
        out = command(self, inp)
        seen.append((inp.t, self.drag_estimate.drag_xy, self.drag_estimate.fused))
        return out

    controller.NmpcController.command = recording
    try:
        config = NovaConfig().updated(parse_overrides(["control.drag_estimate.enabled=true"] + argv[2:]))
        world, config = make_mission_world(scenario, seed, render=False, config=config)
        res = run_mission(world, seed, None, config, SimConfig(render=False))
    finally:
        controller.NmpcController.command = command
    print(f"{scenario} seed {seed}: " + ", ".join(f"t {t:.0f} s d̂ {d:.3f} ({n} fused)" for t, d, n in seen[::500]))
    m = res.metrics
    print("  " + ", ".join(f"{k} {m[k]:.2f}" for k in ("collisions", "min_clearance_m", "distance_m_min",
                                                       "distance_m_mean", "detection_rate")))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
