"""How much of the braking problem is the target-acceleration estimate's (docs/control.md, "The target's
acceleration: what an exact one would give"): one whole fast mission, with the controller's feed-forward as
configured or, with ``--oracle target|all``, its target part replaced by the simulator's true target acceleration
(a diagnostic stand-in that no drone has: never a mode of the stack). Prints one JSON line: distance min, min
clearance, detection, and over the run after 5 s (horizontal, RMS) the UKF's v_T error, the observer's
target-part error d̂_T + a_target, the same while the target accelerates (|a| > 0.5 m/s²), and the RMS of the
fed-forward a_dist_T.

    PYTHONPATH=python MUJOCO_GL=egl python scripts/target_accel_oracle.py forest-trail 0 [--oracle target|all] \\
        [KEY=VALUE ...]

e.g. ``control.vehicle.rotor_drag=[0.3,0.3,0.1] control.rate_command_lead_s=0.2
control.reference.disturbance_feedforward=all``; ``--sim-ukf vision_depth_noise_coeff=0.002`` changes an entry of
the simulator's UKF noise (``nova.sim.config.SIM_UKF_NOISE``, which ``nova sim`` lays over the configuration). The
truth is read by this script only.
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

import nova.control.controller as controller
from nova.config import NovaConfig, parse_overrides
from nova.sim.config import SimConfig, parse_sim_ukf_noise
from nova.sim.runner import make_mission_world, run_mission


def main(argv) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("scenario")
    ap.add_argument("seed", type=int)
    ap.add_argument("--oracle", choices=("target", "all"), default=None,
                    help="feed forward the true target acceleration (all: plus the observer's drone part)")
    ap.add_argument("--sim-ukf", action="append", default=[], metavar="KEY=VALUE",
                    help="an entry of nova.sim.config.SIM_UKF_NOISE changed, as nova sim --sim-ukf (repeatable)")
    ap.add_argument("overrides", nargs="*", metavar="KEY=VALUE")
    args = ap.parse_intermixed_args(argv)
    rows = []
    world_box = {}
    command, update = controller.NmpcController.command, controller.NmpcController._update_disturbance

    def recording(self, inp):
        out = command(self, inp)
        ob = self.observer
        rows.append((inp.t, inp.v_T.copy(), self.a_dist_T.copy(), ob.d_target.copy()))
        return out

    def with_oracle(self, inp, a_drag=None):
        d = update(self, inp, a_drag)
        if args.oracle is not None and self._observer is not None:
            a = -np.array(world_box["world"].target_state(inp.t).a_W, dtype=float)
            a[2] = 0.0
            base = self._observer.d_drone_clipped() if args.oracle == "all" else np.zeros(3)
            self.a_dist_T = base + a
            self._target_feedforward_T = a
        return d

    controller.NmpcController.command = recording
    controller.NmpcController._update_disturbance = with_oracle
    try:
        config = NovaConfig().updated(parse_overrides(args.overrides))
        world, config = make_mission_world(args.scenario, args.seed, render=False, config=config)
        world_box["world"] = world
        res = run_mission(world, args.seed, None, config,
                          SimConfig(render=False, ukf_noise=parse_sim_ukf_noise(args.sim_ukf)))
    finally:
        controller.NmpcController.command, controller.NmpcController._update_disturbance = command, update
    log = res.log
    lt = np.asarray(log["t"])
    rel_v = np.asarray(log["v_W"]) - np.asarray(log["target_v_W"])
    t = np.array([r[0] for r in rows])
    idx = np.searchsorted(lt, t).clip(0, len(lt) - 1)
    v_err = np.array([r[1] for r in rows]) - rel_v[idx]
    a_tgt = np.array([world.target_state(ti).a_W for ti in t])
    a_dist = np.array([r[2] for r in rows])
    d_err = np.array([r[3] for r in rows]) + a_tgt
    after = t > 5.0
    accel = after & (np.linalg.norm(a_tgt[:, :2], axis=1) > 0.5)

    def rms(x, m):
        return round(float(np.sqrt(np.mean(np.sum(x[m][:, :2] ** 2, axis=1)))), 3) if m.any() else None

    m = res.metrics
    print(json.dumps({"scenario": args.scenario, "seed": args.seed, "oracle": args.oracle, "sim_ukf": args.sim_ukf,
                      "overrides": args.overrides,
                      "distance_m_min": round(m["distance_m_min"], 2), "collisions": m["collisions"],
                      "min_clearance_m": round(m["min_clearance_m"], 2), "detection_rate": round(m["detection_rate"], 3),
                      "v_T_error_rms": rms(v_err, after), "v_T_error_rms_accelerating": rms(v_err, accel),
                      "d_target_error_rms": rms(d_err, after), "d_target_error_rms_accelerating": rms(d_err, accel),
                      "a_dist_rms": rms(a_dist, after)}))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
