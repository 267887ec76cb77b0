"""What the controller flies on in a whole mission (docs/control.md, "The controller alone on another vehicle"):
the pitch's dominant frequency, the UKF's p_T / v_T errors and lag against the simulator's truth, and the
disturbance observer's target acceleration against the true one, per control tick.

    PYTHONPATH=python MUJOCO_GL=egl python scripts/controller_inputs.py urban-maze 0 30 [KEY=VALUE ...]

e.g. ``control.rate_command_lead_s=0.2``. Fast mode. The truth is read after the run, never by the stack.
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
    if len(argv) < 3:
        print(__doc__, file=sys.stderr)
        return 2
    scenario, seed, duration = argv[0], int(argv[1]), float(argv[2])
    rows = []
    command = controller.NmpcController.command

    def recording(self, inp):
        out = command(self, inp)
        o = self.observer
        rows.append((inp.t, inp.q_TB.copy(), inp.p_T.copy(), inp.v_T.copy(),
                     None if o is None else o.d_target.copy(), inp.t_last_update))
        return out

    controller.NmpcController.command = recording
    try:
        config = NovaConfig().updated(parse_overrides(argv[3:]))
        world, config = make_mission_world(scenario, seed, render=False, config=config)
        res = run_mission(world, seed, duration, config, SimConfig(render=False))
    finally:
        controller.NmpcController.command = command
    t = np.array([r[0] for r in rows])
    from nova.rotations import rotation_matrix

    pitch = np.array([math.degrees(math.asin(max(-1.0, min(1.0, -rotation_matrix(r[1])[2, 0])))) for r in rows])
    p_T, v_T = np.array([r[2] for r in rows]), np.array([r[3] for r in rows])
    late = t > 5.0
    x = pitch[late] - pitch[late].mean()
    f = np.fft.rfftfreq(len(x), t[1] - t[0])
    power = np.abs(np.fft.rfft(x)) ** 2
    band = (f > 0.2) & (f < 5.0)
    print(f"{scenario} seed {seed}, {duration:g} s, {argv[3:]}: pitch max {res.metrics['pitch_deg_max']:.1f}°, "
          f"std {pitch[late].std():.2f}°, dominant {f[band][np.argmax(power[band])]:.2f} Hz")
    log = res.log
    rel_v = np.asarray(log["v_W"]) - np.asarray(log["target_v_W"])
    rel_p = np.asarray(log["p_W"]) - np.asarray(log["target_p_W"])
    for name, est, truth in (("v_T", v_T, rel_v), ("p_T", p_T, rel_p)):
        tru = np.column_stack([np.interp(t, np.asarray(log["t"]), truth[:, j]) for j in range(3)])
        e, tr = est[late], tru[late]
        lag = min(range(30), key=lambda n: np.mean(np.square(e[n:, 0] - tr[: len(tr) - n, 0])))
        print(f"  {name} error RMS x/y/z {np.sqrt(((e - tr) ** 2).mean(0)).round(2)}, lag of x {lag * 0.02:.2f} s")
    if rows[0][4] is not None:
        fresh = np.array([r[5] is not None and r[0] - r[5] < 0.1 for r in rows]) & late
        d_T = np.array([r[4] for r in rows])[fresh]
        a = np.array([world.target_state(ti).a_W for ti in t[fresh]])
        err = np.sqrt(((d_T + a)[:, :2] ** 2).sum(1).mean())
        print(f"  target acceleration: true RMS {np.sqrt((a[:, :2] ** 2).sum(1).mean()):.2f} m/s², the observer's "
              f"error RMS {err:.2f} m/s² (horizontal)")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
