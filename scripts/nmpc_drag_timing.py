"""NMPC solve time with and without rotor drag in the model (same closed loop, interleaved)."""
import numpy as np
from nova.config import NovaConfig
from nova.control import nmpc_from_config, rk4_step, QuadrotorParams

rng = np.random.default_rng(0)
cfgs = {"seed": NovaConfig(), "drag": NovaConfig().updated({"control": {"vehicle": {"rotor_drag": [0.3, 0.3, 0.1]}}})}
mpcs = {k: nmpc_from_config(c) for k, c in cfgs.items()}
plant = QuadrotorParams(drag_xy=0.3, drag_z=0.1)
pts = np.column_stack([rng.uniform(-4, 4, 10), rng.uniform(-4, 4, 10), rng.uniform(0, 4, 10)]) + [3.0, 0, 0]
times = {k: [] for k in mpcs}
for k, mpc in mpcs.items():
    x = np.zeros(13); x[0:3] = [-8.0, 0.5, 2.0]; x[6] = 1.0
    ref = np.zeros((1, 13)); ref[0, 0:3] = [-8.0, 0.0, 2.0]; ref[0, 6] = 1.0
    if k == "drag":
        mpc.set_air_velocity([6.0, 0.0, 0.0])
    for i in range(400):
        r = mpc.solve(x, ref, pts)
        times[k].append(r.solve_time_us)
        x = rk4_step(x, r.u0, 0.02, plant); x[6:10] /= np.linalg.norm(x[6:10])
for k, t in times.items():
    t = np.array(t[50:])
    print(f"{k}: median {np.median(t):.0f} µs, p99 {np.percentile(t, 99):.0f} µs")
