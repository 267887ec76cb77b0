"""Where the world-velocity filter's horizontal error comes from, and whether its std says so (docs/estimation.md,
"Vertical measurements and the ground's slope"): one fast mission; every 4 s the horizontal error beside the
filter's horizontal std, split into what the IMU prediction and each kind of update added (depth odometry, the
ground plane's tilt measurement, the target-on-the-ground pseudo-measurement); then the ground-plane
measurement's error against the exact tilt error of the attitude it was given, averaged over windows of 0.5–40 s
(a systematic part does not average away).

    PYTHONPATH=python MUJOCO_GL=egl python scripts/world_velocity_diagnosis.py elevated-tracking 48 \
        --sensing realistic --config imu.yaml --to 40 [--set KEY=VALUE ...]

The truth (the plant's attitude and velocity, the flight controller's attitude) is read by this script's recorder
for the report only; the stack never sees it.
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from nova.config import NovaConfig, load_config, parse_overrides
from nova.rotations import rotation_matrix
from nova.sim.cli import sensing_config
from nova.sim.config import SimConfig
from nova.sim.runner import make_mission_world, run_mission

E_Z = np.array([0.0, 0.0, 1.0])


class _Recorder:
    """The run_mission recorder interface (attach, on_control, on_clearance): wraps the filter's updates to
    record what each one changed in v_W, and records the truth at each control tick."""

    def __init__(self) -> None:
        self.rows, self.changes, self.tilt, self.truth, self.frames, self.tilt_gap = [], [], [], [], {}, []

    def attach(self, pipeline, world, config, sim) -> None:
        self.pipeline = pipeline
        wv = pipeline.world_velocity
        for name in ("update_odometry", "update_tilt_bias", "update_vertical"):
            setattr(wv, name, self._wrapped(wv, name, getattr(wv, name)))
        gp = pipeline.ground_plane
        if gp is not None:
            measure = gp.measure

            def measured(depth, q_TB, *args, **kwargs):
                m = measure(depth, q_TB, *args, **kwargs)
                if m is not None:
                    self.tilt.append((wv.t, np.asarray(q_TB, dtype=float), m.bias_T_mps2,
                                      math.sqrt(0.5 * float(np.trace(m.covariance_T)))))
                return m

            gp.measure = measured

    def _wrapped(self, wv, name, update):
        def call(*args, **kwargs):
            v0 = wv.v.copy()
            out = update(*args, **kwargs)
            self.changes.append((wv.t, name, wv.v[:2] - v0[:2]))
            return out
        return call

    def on_control(self, t, state, cmd) -> None:
        self.truth.append((t, np.asarray(state.q_WB, dtype=float)))
        q_fc = self.pipeline.attitude.q_TB_fc
        if q_fc is None:
            return
        R_err = rotation_matrix(q_fc) @ rotation_matrix(np.asarray(state.q_WB)).T  # W → T, tilt and heading error
        wv = self.pipeline.world_velocity
        self.rows.append((t, (wv.v - R_err @ np.asarray(state.v_W))[:2], wv.horizontal_std()))
        if self.pipeline.acquired:  # the UKF's tilt error beside the flight controller's (what b_t models)
            R_ukf = rotation_matrix(self.pipeline.estimator.state()[2]) @ rotation_matrix(np.asarray(state.q_WB)).T
            self.tilt_gap.append(9.81 * ((R_ukf - R_err) @ E_Z)[:2])

    def on_clearance(self, *args) -> None:
        pass


def _frame_times(rec: _Recorder):
    return lambda frame, report: rec.frames.setdefault(round(rec.pipeline.world_velocity.t or 0.0, 6), frame.t)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("scenario")
    p.add_argument("seed", type=int)
    p.add_argument("--sensing", default="ideal")
    p.add_argument("--config", default=None)
    p.add_argument("--to", type=float, default=40.0, help="simulated seconds")
    p.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE")
    a = p.parse_args()
    config = (NovaConfig() if a.config is None else load_config(a.config)).updated(parse_overrides(a.set))
    world, config = make_mission_world(a.scenario, a.seed, render=False, config=config)
    rec = _Recorder()
    res = run_mission(world, a.seed, a.to, config, SimConfig(render=False, sensing=sensing_config(a.sensing)),
                      recorder=rec, frame_callback=_frame_times(rec))
    m = res.metrics
    print(f"{a.scenario} seed {a.seed}, {a.sensing}, {a.to:g} s: collisions {m['collisions']}, detection "
          f"{100 * m['detection_rate']:.1f} %")
    kinds = {"update_odometry": "odometry", "update_tilt_bias": "ground plane", "update_vertical": "target z"}
    print("   t   error x, y m/s   std m/s | added by: odometry   ground plane   target z      IMU prediction")
    next_t = 0.0
    for t, err, std in rec.rows:
        if t + 1e-9 < next_t:
            continue
        next_t = t + 4.0
        added = {k: np.zeros(2) for k in kinds.values()}
        for tc, name, dv in rec.changes:
            if tc <= t:
                added[kinds[name]] += dv
        rest = err - sum(added.values())
        cols = "  ".join(f"{np.round(added[k], 2).tolist()!s:13s}" for k in kinds.values())
        print(f"{t:5.1f}  {np.round(err, 2).tolist()!s:15s} {std:5.2f}  |  {cols} {np.round(rest, 2).tolist()}")
    if rec.tilt_gap:
        gap = np.array(rec.tilt_gap)
        print(f"the UKF's attitude against the flight controller's: tilt difference × g, rms "
              f"{np.sqrt((gap ** 2).mean(0)).round(3).tolist()} m/s²")
    _ground_plane_errors(rec)


def _ground_plane_errors(rec: _Recorder) -> None:
    """Each ground-plane measurement against g · (R_q R_trueᵀ e_z)_xy at the frame's capture time (the true attitude
    interpolated between control ticks)."""
    if not rec.tilt or len(rec.truth) < 2:
        return
    tt = np.array([t for t, _ in rec.truth])
    qs = np.array([q for _, q in rec.truth])
    errs, stds, times = [], [], []
    for tw, q, z, std in rec.tilt:
        tc = rec.frames.get(round(tw, 6))
        if tc is None or not tt[0] <= tc <= tt[-1]:
            continue
        k = min(int(np.searchsorted(tt, tc)), len(tt) - 1)
        k0 = max(k - 1, 0)
        w = 0.0 if tt[k] == tt[k0] else (tc - tt[k0]) / (tt[k] - tt[k0])
        q_true = (1 - w) * qs[k0] + w * (qs[k] if qs[k] @ qs[k0] >= 0 else -qs[k])  # nlerp over one tick
        q_true /= np.linalg.norm(q_true)
        b_true = 9.81 * (rotation_matrix(q) @ rotation_matrix(q_true).T @ E_Z)[:2]
        errs.append(np.asarray(z) - b_true)
        stds.append(std)
        times.append(tc)
    e, s, ts = np.array(errs), np.array(stds), np.array(times)
    print(f"ground plane: {len(e)} measurements, error rms {np.sqrt((e ** 2).mean(0)).round(3).tolist()} m/s², mean "
          f"{e.mean(0).round(3).tolist()}, claimed std median {np.median(s):.3f}, normalised rms "
          f"{np.sqrt(((e / s[:, None]) ** 2).mean()):.2f}")
    for window in (0.5, 2.0, 5.0, 10.0, 20.0, 40.0):
        bins = np.floor(ts / window).astype(int)
        means = np.array([e[bins == b].mean(0) for b in np.unique(bins) if np.count_nonzero(bins == b) >= 3])
        if len(means):
            print(f"  mean over {window:4.1f} s windows: rms {np.sqrt((means ** 2).mean(0)).round(3).tolist()} "
                  f"({len(means)} windows)")


if __name__ == "__main__":
    main()
