"""`nova bench ukf`: native µs of one IMU prediction / one vision update, and accuracy on the synthetic chase."""

from __future__ import annotations

import argparse
import json

NAME = "ukf"
HELP = "target-centric UKF: predict/update µs and accuracy on the synthetic chase"

GOALS = {"predict_us": 10.0, "update_us": 25.0, "position_rmse_m": 0.15, "velocity_rmse_mps": 0.3}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", default=None, help="YAML configuration (defaults: the seed's values)")
    parser.add_argument("--vision-model", choices=["range", "constant", "config"], default="range",
                        help="vision noise model of the filter (default range; config: as configured)")
    parser.add_argument("--seed", type=int, default=0, help="chase realisation")
    parser.add_argument("--duration", type=float, default=60.0, help="chase length (s)")
    parser.add_argument("--repeats", type=int, default=3000, help="timed calls per hot path")


def measure(config=None, vision_model: str = "range", seed: int = 0, duration: float = 60.0,
            repeats: int = 3000) -> dict:
    """All numbers of the benchmark (the JSON keys plus details)."""
    from nova._core.estimation import STATE_DIM, time_ukf
    from nova.config import NovaConfig, load_config
    from nova.estimation import chase, chi2_quantile, settings_from_config, ukf_from_config

    if not duration >= 10.0:
        raise ValueError(f"--duration must be >= 10 s (5 s warm-up excluded), got {duration}")
    if not 1 <= repeats <= 1_000_000:
        raise ValueError(f"--repeats must lie in [1, 1e6], got {repeats}")
    cfg = config if isinstance(config, NovaConfig) else load_config(config)
    if vision_model != "config":
        data = cfg.model_dump()
        data["estimation"]["ukf"]["vision_noise_model"] = vision_model
        cfg = NovaConfig.from_dict(data)
    settings = settings_from_config(cfg)
    timing = time_ukf(settings, repeats)
    scenario = chase.generate(chase.ChaseConfig(duration_s=duration, seed=seed))
    acc = chase.run_filter(scenario, ukf_from_config(cfg))
    return {
        "predict_us": round(timing["predict_us"], 3),
        "update_us": round(timing["update_us"], 3),
        "position_rmse_m": round(acc["position_rmse_m"], 4),
        "velocity_rmse_mps": round(acc["velocity_rmse_mps"], 4),
        "nees_mean": round(acc["nees_pv_mean"], 3),
        "state_dim": int(STATE_DIM),
        "details": {
            "vision_noise_model": cfg.estimation.ukf.vision_noise_model,
            "nees_dim": 6,
            "nees_band_95": [round(chi2_quantile(0.025, 6), 3), round(chi2_quantile(0.975, 6), 3)],
            "nees_full_state_mean": round(acc["nees_mean"], 3),
            "attitude_rmse_rad": acc["attitude_rmse_rad"],
            "attitude_update_us": round(timing["attitude_update_us"], 3),
            "delayed_update_us": round(timing["delayed_update_us"], 3),
            "max_target_speed_mps": acc["max_target_speed_mps"],
            "mean_range_m": round(acc["mean_range_m"], 3),
            "vision_statuses": acc["vision_statuses"],
            "counters": acc["counters"],
        },
    }


def run(args: argparse.Namespace) -> int:
    out = measure(args.config, args.vision_model, args.seed, args.duration, args.repeats)
    details = out.pop("details")
    if args.json:
        print(json.dumps(out))
        return 0
    lo, hi = details["nees_band_95"]
    print(f"UKF, state_dim {out['state_dim']} (error state), vision model {details['vision_noise_model']}; "
          f"chase {args.duration:g} s, seed {args.seed}, target up to {details['max_target_speed_mps']:.1f} m/s, "
          f"mean range {details['mean_range_m']:.1f} m")
    for key, goal in GOALS.items():
        ok = "ok" if out[key] <= goal else "MISSED"
        print(f"  {key:<20} {out[key]:>10.4f}   goal <= {goal:g}  {ok}")
    ok = "ok" if lo <= out["nees_mean"] <= hi else "MISSED"
    print(f"  {'nees_mean (p,v; 6-D)':<20} {out['nees_mean']:>10.3f}   χ²₆ 95 % band [{lo:.2f}, {hi:.2f}]  {ok}")
    print(f"  attitude update {details['attitude_update_us']:.2f} µs, 40 ms delayed vision update "
          f"{details['delayed_update_us']:.2f} µs, full 18-D NEES {details['nees_full_state_mean']:.3g} "
          "(accel bias absorbs the target's acceleration: see docs/estimation.md)")
    print(f"  vision: {details['vision_statuses']}")
    print("  (µs: native medians, no Python call overhead; machine load makes them noisy)")
    return 0
