"""Cost of observing the simulated world: `python -m nova.sim.world.bench [--frames N] [--no-render]`.

A camera d_safe behind the target follows it along each mission; the table gives ms per frame in the fast mode
(native ray casting; `--numpy` for the numpy reference implementation) and in render mode (MuJoCo, three passes: RGB, depth, segmentation), with the pool's use.
"""

from __future__ import annotations

import argparse
import os
import time
from typing import List, Optional

import numpy as np

from nova.sim.world import SCENARIOS, make_world


def _follow(w, t: float):
    st = w.target_state(t)
    back = np.array([np.cos(st.yaw), np.sin(st.yaw), 0.0])
    p = st.p_W - w.d_safe_m * back
    p[2] += w.vertical_offset_m
    if w.vertical_offset_m > 0:
        pitch = np.arctan2(w.vertical_offset_m, w.d_safe_m)
        cy, sy, cp, sp = np.cos(st.yaw / 2), np.sin(st.yaw / 2), np.cos(pitch / 2), np.sin(pitch / 2)
        q = np.array([cy * cp, -sy * sp, cy * sp, sy * cp])
    else:
        q = np.array([np.cos(st.yaw / 2), 0.0, 0.0, np.sin(st.yaw / 2)])
    return p, q


def bench(names, frames: int, render: bool, render_scale: float = 1.0, render_rgb: bool = True,
          numpy_reference: bool = False) -> List[dict]:
    rows = []
    for name in names:
        t0 = time.perf_counter()
        fast = make_world(name, 0, render=False)
        build_s = time.perf_counter() - t0
        if numpy_reference:
            fast._native = fast.stereo._native = False
        tr = fast.mission.trajectory
        ts = np.linspace(tr.wait_s + 1.0, tr.duration_s - 2.0, frames)
        c0 = time.process_time()
        for t in ts:
            fast.observe(float(t), *_follow(fast, float(t)))
        cpu_fast = 1e3 * (time.process_time() - c0) / frames
        row = {"scenario": name, "obstacles": len(fast.obstacles), "build_s": build_s, "fast_cpu_ms": cpu_fast, **{
            k: v for k, v in fast.render_stats.items() if k.startswith("fast")}}
        if render:
            w = make_world(name, 0, render=True, render_scale=render_scale, render_rgb=render_rgb)
            w.observe(float(ts[0]), *_follow(w, float(ts[0])))  # warm-up (GL context, shaders)
            w.reset_stats()
            c0 = time.process_time()
            for t in ts:
                w.observe(float(t), *_follow(w, float(t)))
            row["render_cpu_ms"] = 1e3 * (time.process_time() - c0) / frames
            row.update({k: v for k, v in w.render_stats.items() if k not in ("mode", "frames", "primitives")})
        rows.append(row)
    return rows


def main(argv: Optional[list] = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m nova.sim.world.bench", description=__doc__)
    ap.add_argument("--frames", type=int, default=60, help="frames per scenario (default 60)")
    ap.add_argument("--scenario", choices=SCENARIOS, action="append", help="only these (repeatable)")
    ap.add_argument("--no-render", action="store_true", help="fast mode only")
    ap.add_argument("--render-scale", type=float, choices=(1.0, 0.5, 0.25), default=1.0,
                    help="MuJoCo draws at this fraction of 640×480 (default 1)")
    ap.add_argument("--no-rgb", action="store_true", help="skip the RGB pass (depth + segmentation only)")
    ap.add_argument("--numpy", action="store_true",
                    help="fast mode through the numpy reference implementation instead of the native ray caster")
    args = ap.parse_args(argv)
    if args.frames < 1:
        ap.error("--frames must be ≥ 1")
    os.environ.setdefault("MUJOCO_GL", "egl")
    render = not args.no_render
    if render:
        from nova.sim.world.render import egl_available

        ok, why = egl_available()
        if not ok:
            print(f"render mode skipped: {why}")
            render = False
    rows = bench(args.scenario or SCENARIOS, args.frames, render, args.render_scale, not args.no_rgb, args.numpy)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"{args.frames} frames per scenario along the follow path, 640×480, {os.cpu_count()} CPUs, "
          f"load average {load:.1f} (CPU ms = this process's CPU time per frame, all threads); fast mode: "
          f"{'numpy reference' if args.numpy else 'native'}"
          + (f"; render scale {args.render_scale}, rgb {'off' if args.no_rgb else 'on'}" if render else ""))
    head = "| scenario | obstacles | build s | fast ms (median / mean) | fast CPU ms |"
    sep = "|---|---:|---:|---:|---:|"
    if render:
        head += (" render ms (median / mean) | render CPU ms | GL ms | pool bodies | pool used (mean / max) |"
                 " overflow frames |")
        sep += "---:|---:|---:|---:|---:|---:|"
    print(head)
    print(sep)
    for r in rows:
        line = (f"| {r['scenario']} | {r['obstacles']} | {r['build_s']:.2f} | {r['fast_ms_median']:.1f} / "
                f"{r['fast_ms_mean']:.1f} | {r['fast_cpu_ms']:.1f} |")
        if render:
            line += (f" {r['render_ms_median']:.1f} / {r['render_ms_mean']:.1f} | {r['render_cpu_ms']:.1f} | "
                     f"{r['gl_ms_mean']:.1f} | "
                     f"{r['bodies']} | {r['pool_used_mean']:.0f} / {r['pool_used_max']} | "
                     f"{r['pool_overflow_frames']} |")
        print(line)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
