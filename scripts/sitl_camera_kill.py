"""The camera server killed mid-chase in the real-time SITL, the runtime wired as `nova run --camera sitl` wires it:
how far the drone goes after the kill (docs/runtime.md, "Failsafes").

    PYTHONPATH=python python scripts/sitl_camera_kill.py SCENARIO SEED KILL_S DURATION_S [off]

`off`: the level hold (runtime.failsafe.brake_accel_mps2 = 0)."""
import sys, time, threading, numpy as np
from nova.config import NovaConfig
from nova.runtime import OffboardSettings, Px4Offboard, ThrustModel
from nova.runtime.camera_stream import CameraStreamClient
from nova.runtime.cli import build_pipeline
from nova.runtime.runner import Runtime
from nova.sitl import Sitl, SitlFaults

scenario, seed, t_kill, dur = sys.argv[1], int(sys.argv[2]), float(sys.argv[3]), float(sys.argv[4])
changes = {"runtime": {"failsafe": {"fault_land_s": 3.0, **({"brake_accel_mps2": 0.0} if len(sys.argv) > 5 and sys.argv[5] == "off" else {})}}}
fs = NovaConfig().updated(changes).runtime.failsafe
settings = OffboardSettings(heartbeat_timeout_s=fs.heartbeat_timeout_s)
thrust = ThrustModel.from_vehicle(NovaConfig().control.vehicle)
sitl = Sitl(scenario, seed=seed, fast=True, duration_s=dur, faults=SitlFaults(camera_stop_s=t_kill))
out = {}
th = threading.Thread(target=lambda: out.setdefault("r", sitl.run(realtime=True, wait_for_client_s=10.0)), daemon=True)
th.start()
host, port = sitl.camera_address
cam = CameraStreamClient(f"{host}:{port}").connect()
config = NovaConfig().updated(cam.hello["config_updates"]).updated(changes)
pipe = build_pipeline(config, cam.hello)
fh, fp = sitl.fc_address
link = Px4Offboard(f"udpout:{fh}:{fp}", thrust, settings).start()
rt = Runtime(config, pipe, cam, link, fc_time_is_sensor_clock=cam.hello.get("fc_time") == "sensor_clock").start()
end = time.monotonic() + 10
while time.monotonic() < end:
    st = link.status()
    if not st.heartbeat_lost and st.stream_s >= 1.25 and st.landed_state == "on_ground":
        break
    time.sleep(0.02)
rt.arm(lambda p: True)
th.join(timeout=dur + 60)
rt.stop(); link.close(); cam.close()
res = out["r"]
tr = res.trace
t = tr["t"]; p = tr["p_W"]; v = tr["v_W"]; cl = tr["clearance_m"]
i = np.searchsorted(t, t_kill)
after = slice(i, len(t))
sp = np.linalg.norm(v[:, :2], axis=1)
j_stop = i + int(np.argmax(sp[after] < 0.5)) if np.any(sp[after] < 0.5) else None
travel = np.linalg.norm(p[-1, :2] - p[i, :2])
t0 = rt.supervisor.events[0].t_s if rt.supervisor.events else 0
tk = next(w for _, w, n in sitl.injected if n == "camera-stop")
print(f"{scenario} s{seed} kill@{t_kill}: speed {sp[i]:.2f} m/s, z {p[i,2]:.2f}; travelled {travel:.1f} m by the end; "
      f"stopped (<0.5 m/s) at {t[j_stop] - t_kill if j_stop else None}; min clearance after {np.nanmin(cl[after]):.2f}; "
      f"collisions {res.metrics['collisions']}; z min/max after {p[after,2].min():.2f}/{p[after,2].max():.2f}")
print("  brake std", rt.brake.std, "v", rt.brake.velocity)
print("  decisions:", [(round(e.t_s - tk, 2), e.action, e.reason[:50]) for e in rt.supervisor.events if e.t_s >= tk - 1])
for tt in np.arange(t_kill - 0.5, min(dur, t_kill + 5), 0.5):
    k = np.searchsorted(t, tt)
    if k < len(t):
        print(f"   t={t[k]:.1f} p={np.round(p[k],1)} v={np.round(v[k],1)} clear={cl[k]:.2f}")
