"""The depth odometry's pairs in one fast mission, against the simulator's truth (docs/simulation.md, "Step 2 by
default"): per 5 s, the pairs' horizontal information eigenvalues (the filter fuses a direction from
``pipeline.world_velocity.min_direction_information``, 1e5 /m²), the odometry's and the guess's velocity error
along the true motion, and the world-velocity filter's along-track error.

    PYTHONPATH=python MUJOCO_GL=egl python scripts/odometry_pairs.py SCENARIO SEED SENSING DURATION [KEY=VALUE ...]

e.g. ``forest-trail 43 realistic 60 pipeline.world_velocity.tilt_bias_std=null
pipeline.world_velocity.ground_plane=false`` (the filter before step 2). The truth is read after the run.
"""

from __future__ import annotations

import collections
import math
import sys

import numpy as np

import nova.pipeline.odometry_schedule as schedule
from nova.config import NovaConfig, parse_overrides
from nova.sim.cli import sensing_config
from nova.sim.config import SimConfig
from nova.sim.runner import make_mission_world, run_mission


def main(argv) -> int:
    if len(argv) < 4:
        print(__doc__, file=sys.stderr)
        return 2
    scenario, seed, sensing, duration = argv[0], int(argv[1]), argv[2], float(argv[3])
    config = NovaConfig().updated(parse_overrides(argv[4:]))
    world, config = make_mission_world(scenario, seed, render=False, config=config)
    pairs = []
    step = schedule.OdometrySchedule.step

    def spied(self, depth_m, t, q_TB1, target_box, wv):
        t0, real = self._prev_t, self.odometry

        class Spy:
            def estimate_next(self, *args):
                r = real.estimate_next(*args)
                pairs.append((t0, float(t), np.array(r.delta_p_T), np.array(args[3]), np.array(r.information_T),
                              wv.v.copy()))
                return r

            def set_last(self, depth):
                return real.set_last(depth)

        self.odometry = Spy()
        try:
            return step(self, depth_m, t, q_TB1, target_box, wv)
        finally:
            self.odometry = real

    schedule.OdometrySchedule.step = spied
    try:
        res = run_mission(world, seed, duration, config, SimConfig(render=False, sensing=sensing_config(sensing)))
    finally:
        schedule.OdometrySchedule.step = step
    log = res.log
    t = np.asarray(log["t"])
    p_W, v_W = np.asarray(log["p_W"]), np.asarray(log["v_W"])
    yaw_err = np.asarray(log["fc_yaw_error"], dtype=float)

    def in_T(vec_W, tt):  # T is W turned by the flight controller's heading error
        y = float(np.interp(tt, t, yaw_err))
        c, s = math.cos(y), math.sin(y)
        return np.array([c * vec_W[0] + s * vec_W[1], -s * vec_W[0] + c * vec_W[1], vec_W[2]])

    def at(arr, tt):
        return np.array([np.interp(tt, t, arr[:, j]) for j in range(3)])

    m = res.metrics
    print(f"{scenario} seed {seed}, {sensing}, {duration:g} s, {argv[4:]}: collisions {m['collisions']}, v_W RMSE "
          f"{res.diagnostics.get('v_W_rmse_mps')} m/s")
    rows = collections.defaultdict(list)
    for t0, t1, dp, guess, info, v_est in pairs:
        if t0 is None or not t1 > t0:
            continue
        dt = t1 - t0
        d_true = in_T(at(p_W, t1) - at(p_W, t0), t1)
        u = d_true / max(np.linalg.norm(d_true), 1e-9)
        lam, vecs = np.linalg.eigh(0.5 * (info + info.T))
        horizontal = lam[np.abs(vecs[2]) < 0.7]
        v_true = in_T(at(v_W, t1), t1)
        rows[int(t1 // 5) * 5].append((horizontal.max() if len(horizontal) else 0.0, (dp - d_true) @ u / dt,
                                       (guess - d_true) @ u / dt, (v_est - v_true) @ u))
    print(" t s  pairs  horizontal information /m² (median of the largest)  error along track m/s: "
          "odometry  guess  filter")
    for k in sorted(rows):
        a = np.array(rows[k])
        print(f"{k:4d}  {len(a):5d}  {np.median(a[:, 0]):12.0f}  {a[:, 1].mean():+8.2f}  {a[:, 2].mean():+6.2f}  "
              f"{a[:, 3].mean():+6.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
