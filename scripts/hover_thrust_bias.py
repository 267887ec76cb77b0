"""Where the hover-thrust estimate's in-flight error comes from (docs/control.md, "Thrust honesty").

    PYTHONPATH=python MUJOCO_GL=egl python scripts/hover_thrust_bias.py SCENARIO SEED DURATION [PLANT] [KEY=VALUE ...]

Flies one fast mission with ``control.hover_thrust.enabled`` and, at every fused measurement, splits the IMU's
specific force along body z into what the estimator's model says (g c φ_true: the commanded thrust delivered
exactly) and the parts it leaves out, read from the plant (diagnosis only; the stack never sees them):

* ``lag``: the motors' thrust now against the thrust commanded (first-order motor lag on the speeds, thrust ∝ u²,
  and the mixer's clipping),
* ``drag``: the rotor drag along body z, −D_z (Rᵀ(v − wind))_z,
* ``imu``: the rest (the IMU's bias less the velocity filter's estimate of it, which the controller takes off
  f_z; the IMU's noise; its sample's age).

Each is printed as the hover thrust it alone would make the estimate read (θ_true · f_model / (f_model + part)),
averaged over the fused ticks, beside θ̂ at the end.
"""

from __future__ import annotations

import sys

import numpy as np

from nova.config import load_config, parse_overrides
from nova.control import hover_thrust as ht_module
from nova.control.disturbance import GRAVITY_MPS2
from nova.rotations import rotation_matrix
from nova.sim.config import PlantConfig, SimConfig
from nova.sim.runner import make_mission_world, run_mission


def main(argv) -> int:
    if len(argv) < 3:
        print(__doc__, file=sys.stderr)
        return 2
    scenario, seed, duration = argv[0], int(argv[1]), float(argv[2])
    rest = argv[3:]
    plant_name = "nominal"
    if rest and "=" not in rest[0]:
        plant_name, rest = rest[0], rest[1:]
    config = load_config(None).updated({"control": {"hover_thrust": {"enabled": True}}})
    config = config.updated(parse_overrides(rest))
    world, config = make_mission_world(scenario, seed, render=False, config=config)
    plant_cfg = PlantConfig.profile(plant_name)
    holder: dict = {}
    rows: list = []

    class Tap:  # a recorder that only keeps the pipeline, to read its accelerometer-bias estimates
        def attach(self, pipeline, *_):
            holder["pipeline"] = pipeline

        def on_control(self, *_):
            pass

        def on_clearance(self, *_):
            pass

    fuse = ht_module.HoverThrustEstimator._fuse

    def recording_fuse(self, f_z: float, c: float) -> None:
        plant = holder.get("plant")
        if plant is not None:
            st = plant.state
            R = rotation_matrix(np.asarray(st.q_WB))
            u2 = np.asarray(st.u, dtype=float) ** 2
            thrust = float(plant._A[0] @ u2) / plant.mass_kg
            rel = np.asarray(st.v_W) - plant.wind_W
            drag_z = -plant._drag[2] * float(R[:, 2] @ rel)
            commanded = c * config.control.vehicle.thrust_max_N * plant.cfg.thrust_scale / plant.mass_kg
            speed = float(np.linalg.norm(st.v_W))
            pl = holder["pipeline"]
            b_wv = float(pl.world_velocity.accel_bias[2])
            rows.append((self._t, f_z, commanded, thrust, drag_z, speed, self.hover, b_wv))
        fuse(self, f_z, c)

    ht_module.HoverThrustEstimator._fuse = recording_fuse
    try:
        res = run_mission(world, seed, duration, config, SimConfig(render=False, plant=plant_cfg),
                          disturb=lambda t, plant: holder.setdefault("plant", plant), recorder=Tap())
    finally:
        ht_module.HoverThrustEstimator._fuse = fuse
    plant = holder["plant"]
    theta_true = plant.mass_kg * GRAVITY_MPS2 / (config.control.vehicle.thrust_max_N * plant_cfg.thrust_scale)
    a = np.asarray(rows)
    t, f_z, cmd, thrust, drag, speed, theta_hat, b_wv = a.T
    lag = thrust - cmd
    imu = f_z - thrust - drag
    m = res.metrics
    print(f"{scenario} seed {seed}, plant {plant_name}, {duration:g} s: {len(a)} fused; θ true {theta_true:.4f}, "
          f"θ̂ at the end {theta_hat[-1]:.4f} ({100 * (theta_hat[-1] / theta_true - 1):+.1f} %), "
          f"range over the last half {theta_hat[len(a) // 2:].min():.4f}–{theta_hat[len(a) // 2:].max():.4f}; "
          f"collisions {m['collisions']}")
    for name, part in (("lag (motors vs command)", lag), ("drag along body z", drag), ("imu (bias, noise, age)", imu),
                       ("all", f_z - cmd)):
        ratio = cmd / (cmd + part)
        print(f"  {name:26s} mean {part.mean():+.3f} m/s² (std {part.std():.3f}); alone θ would read "
              f"{100 * (np.mean(ratio) - 1):+.2f} % (last half {100 * (np.mean(ratio[len(a) // 2:]) - 1):+.2f} %)")
    print(f"  the velocity filter's accelerometer bias along body z (taken off f_z before the fuse): mean "
          f"{b_wv.mean():+.3f} m/s² (last half {b_wv[len(a) // 2:].mean():+.3f})")
    for lo, hi in ((0, 3), (3, 6), (6, 10)):
        sel = (speed >= lo) & (speed < hi)
        if sel.any():
            print(f"  speed {lo}-{hi} m/s: {sel.sum()} ticks, drag {drag[sel].mean():+.3f}, lag {lag[sel].mean():+.3f},"
                  f" imu {imu[sel].mean():+.3f} m/s²")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
