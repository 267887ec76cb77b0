"""One fast mission's control ticks in a time window: mode, NMPC status, true tilt, thrust, the body-rate command,
the horizontal distance to the target and the speed (docs/control.md, "Flip guard").

    PYTHONPATH=python MUJOCO_GL=egl python scripts/tilt_trace.py SCENARIO SEED SENSING CONFIG|- DURATION FROM TO [KEY=VALUE ...]

e.g. ``forest-trail 44 realistic step2.yaml 16 13.3 14.3 control.saturation.flip_guard_deg=null``. The truth
(tilt, distance) is read from the run's log after the run, never by the stack.
"""

from __future__ import annotations

import math
import sys

import numpy as np

from nova.config import NovaConfig, load_config, parse_overrides
from nova.rotations import rotation_matrix
from nova.sim.cli import sensing_config
from nova.sim.config import SimConfig
from nova.sim.runner import make_mission_world, run_mission


def main(argv) -> int:
    if len(argv) < 7:
        print(__doc__, file=sys.stderr)
        return 2
    scenario, seed, sensing, cfg_file = argv[0], int(argv[1]), argv[2], argv[3]
    duration, lo, hi = float(argv[4]), float(argv[5]), float(argv[6])
    config = (NovaConfig() if cfg_file == "-" else load_config(cfg_file)).updated(parse_overrides(argv[7:]))
    world, config = make_mission_world(scenario, seed, render=False, config=config)
    res = run_mission(world, seed, duration, config, SimConfig(render=False, sensing=sensing_config(sensing)))
    log = res.log
    t = np.asarray(log["t"])
    m = res.metrics
    print(f"{scenario} seed {seed}, {sensing}, {duration:g} s: collisions {m['collisions']}, detection "
          f"{100 * m['detection_rate']:.1f} %, pitch max {m['pitch_deg_max']:.1f}°, speed max "
          f"{m['speed_kmh_max']:.1f} km/h")
    tilt_max = 0.0
    for i in np.flatnonzero((t >= lo) & (t <= hi)):
        up_z = rotation_matrix(np.asarray(log["q_WB"][i]))[2, 2]
        tilt = math.degrees(math.acos(max(-1.0, min(1.0, up_z))))
        tilt_max = max(tilt_max, tilt)
        d = np.linalg.norm((np.asarray(log["p_W"][i]) - np.asarray(log["target_p_W"][i]))[:2])
        print(f"{t[i]:7.2f} {log['mode'][i]:8s} {log['nmpc_status'][i]:10s} tilt {tilt:5.1f}° thrust "
              f"{log['thrust_N'][i]:5.1f} N rates {np.round(log['rates_cmd'][i], 2)} d {d:5.1f} m "
              f"v {np.linalg.norm(log['v_W'][i]):5.1f} m/s")
    print(f"tilt max in [{lo:g}, {hi:g}] s: {tilt_max:.1f}°")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
