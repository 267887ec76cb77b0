"""The error of the target fixes the UKF is given, against the simulator's truth, beside the noise the UKF assumes
for them (docs/estimation.md, "How wrong the fixes are, and what the UKF assumes"). One whole mission; every fix
the pipeline hands the UKF (accepted or not) against the true drone-to-target-centre vector at the fix's time:
per range bin the error along the line of sight (mean, std, and the frame-to-frame part: std of its first
difference / √2), across it (RMS), and the UKF's σ along the line of sight (its range model, mean over the bin).

    PYTHONPATH=python MUJOCO_GL=egl python scripts/fix_noise.py forest-trail 0 [--render] [--sensing realistic] \\
        [--duration S] [KEY=VALUE ...]

The truth is read by this script only, after the run.
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

import nova.pipeline.native as native
from nova.config import NovaConfig, parse_overrides
from nova.estimation import VisionNoiseModel
from nova.sim.config import SimConfig, parse_sim_ukf_noise
from nova.sim.runner import make_mission_world, run_mission

BINS_M = ((2, 5), (5, 8), (8, 10), (10, 12), (12, 15), (15, 20), (20, 30))


def main(argv) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("scenario")
    ap.add_argument("seed", type=int)
    ap.add_argument("--render", action="store_true", help="rendered (MuJoCo) mode instead of fast")
    ap.add_argument("--sensing", default="ideal", help="ideal (default) or realistic")
    ap.add_argument("--duration", type=float, default=None)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--sim-ukf", action="append", default=[], metavar="KEY=VALUE",
                    help="an entry of nova.sim.config.SIM_UKF_NOISE (repeatable)")
    ap.add_argument("overrides", nargs="*", metavar="KEY=VALUE")
    args = ap.parse_intermixed_args(argv)
    fixes = []
    update = native.UkfEstimator.update_position

    def recording(self, t, p_T, depth_m):  # the covariance the UKF's update gives this fix (its range model)
        R = np.asarray(self.ukf.position_noise(p_T, float(depth_m), VisionNoiseModel.range), dtype=float)
        fixes.append((float(t), np.array(p_T, dtype=float), R))
        return update(self, t, p_T, depth_m)

    native.UkfEstimator.update_position = recording
    try:
        config = NovaConfig().updated(parse_overrides(args.overrides))
        world, config = make_mission_world(args.scenario, args.seed, render=args.render, config=config)
        res = run_mission(world, args.seed, args.duration, config,
                          SimConfig(render=args.render, sensing=args.sensing,
                                    ukf_noise=parse_sim_ukf_noise(args.sim_ukf)))
    finally:
        native.UkfEstimator.update_position = update
    log = res.log
    lt = np.asarray(log["t"])
    rel = np.asarray(log["p_W"]) - np.asarray(log["target_p_W"])
    t = np.array([f[0] for f in fixes])
    truth = np.column_stack([np.interp(t, lt, rel[:, i]) for i in range(3)])
    err = np.array([f[1] for f in fixes]) - truth
    r = np.linalg.norm(truth, axis=1)
    u = truth / r[:, None]
    e_los = np.sum(err * u, axis=1)
    e_perp = np.linalg.norm(err - e_los[:, None] * u, axis=1)
    sigma_ukf = np.sqrt(np.einsum("ki,kij,kj->k", u, np.array([f[2] for f in fixes]), u))
    rows = []
    for lo, hi in BINS_M:
        m = (r >= lo) & (r < hi)
        if m.sum() < 10:
            continue
        rows.append({"range_m": f"{lo}-{hi}", "fixes": int(m.sum()), "los_mean_m": round(float(e_los[m].mean()), 3),
                     "los_std_m": round(float(e_los[m].std()), 3),
                     "los_frame_to_frame_m": round(float(np.diff(e_los[m]).std() / np.sqrt(2)), 3),
                     "perp_rms_m": round(float(np.sqrt(np.mean(e_perp[m] ** 2))), 3),
                     "ukf_sigma_los_m": round(float(sigma_ukf[m].mean()), 3)})
    out = {"scenario": args.scenario, "seed": args.seed, "render": args.render, "sensing": args.sensing,
           "fixes": len(fixes), "bins": rows}
    if args.json:
        print(json.dumps(out))
        return 0
    print(f"{args.scenario} seed {args.seed}, {'rendered' if args.render else 'fast'}, {args.sensing}: {len(fixes)} fixes")
    print("| range m | fixes | LOS error mean m | LOS std m | frame to frame m | across RMS m | UKF σ along LOS m |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    for b in rows:
        print(f"| {b['range_m']} | {b['fixes']} | {b['los_mean_m']:+.2f} | {b['los_std_m']:.2f} | "
              f"{b['los_frame_to_frame_m']:.2f} | {b['perp_rms_m']:.2f} | {b['ukf_sigma_los_m']:.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
