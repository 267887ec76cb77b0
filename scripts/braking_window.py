"""The controller's inputs against the simulator's truth over a window of a whole mission, every 0.5 s: the
horizontal distance (true / estimated), the relative velocity's x (true / the UKF's v_T), the target's true
acceleration against the feed-forward a_dist_T, the drone's velocity over the ground (true / v_W) and the NMPC's
air velocity c (docs/control.md, "Rotor drag in the model": the forest's braking target).

    PYTHONPATH=python MUJOCO_GL=egl python scripts/braking_window.py forest-trail 0 80 96 [KEY=VALUE ...]

e.g. ``control.vehicle.rotor_drag=[0.3,0.3,0.1]``. Fast mode, the whole mission. The truth is read after the run,
never by the stack.
"""

from __future__ import annotations

import math
import sys

import numpy as np

import nova.control.controller as controller
from nova.config import NovaConfig, parse_overrides
from nova.sim.config import SimConfig
from nova.sim.runner import make_mission_world, run_mission


def main(argv) -> int:
    if len(argv) < 4:
        print(__doc__, file=sys.stderr)
        return 2
    scenario, seed, t0, t1 = argv[0], int(argv[1]), float(argv[2]), float(argv[3])
    rows = []
    command = controller.NmpcController.command

    def recording(self, inp):
        out = command(self, inp)
        rows.append((inp.t, inp.p_T.copy(), inp.v_T.copy(), self.a_dist_T.copy(),
                     None if inp.v_W is None else np.array(inp.v_W, dtype=float), self.nmpc.air_velocity.copy()))
        return out

    controller.NmpcController.command = recording
    try:
        config = NovaConfig().updated(parse_overrides(argv[4:]))
        world, config = make_mission_world(scenario, seed, render=False, config=config)
        res = run_mission(world, seed, None, config, SimConfig(render=False))
    finally:
        controller.NmpcController.command = command
    log = res.log
    t = np.array([r[0] for r in rows])
    lt = np.asarray(log["t"])
    rel_p = np.asarray(log["p_W"]) - np.asarray(log["target_p_W"])
    rel_v = np.asarray(log["v_W"]) - np.asarray(log["target_v_W"])
    v_W = np.asarray(log["v_W"])
    print(f"{scenario} seed {seed}, {argv[4:]}: distance min {res.metrics['distance_m_min']:.2f} m")
    print("t s | d true / est m | v_T,x true / est m/s | target a_x,a_y true | a_dist_T x,y | v_W,x true / est | c_x")
    for ti in np.arange(t0, t1 + 1e-9, 0.5):
        k, j = int(np.argmin(abs(t - ti))), int(np.argmin(abs(lt - ti)))
        _, p_T, v_T, a_dist, v_W_est, c = rows[k]
        a = world.target_state(ti).a_W
        v_est = math.nan if v_W_est is None else v_W_est[0]
        print(f"{ti:5.1f} | {math.hypot(rel_p[j, 0], rel_p[j, 1]):5.2f} / {math.hypot(p_T[0], p_T[1]):5.2f} | "
              f"{rel_v[j, 0]:+5.2f} / {v_T[0]:+5.2f} | {a[0]:+5.2f}, {a[1]:+5.2f} | {a_dist[0]:+5.2f}, {a_dist[1]:+5.2f} | "
              f"{v_W[j, 0]:+5.2f} / {v_est:+5.2f} | {c[0]:+5.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
