"""The seed's four missions, generated procedurally and deterministically from a seed.

Each generator returns a :class:`Mission`: the target's trajectory, the static obstacles (true geometry), the decoys
and the lighting. Sizes are scaled to run on a laptop; docs/simulation-world.md lists them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Dict, List, Tuple

import numpy as np

from nova.sim.world.path import Trajectory, curvature_path
from nova.sim.world.primitives import PrimitiveBuilder, Primitives

__all__ = ["Mission", "MISSIONS", "target_primitives", "mannequin_primitives", "TARGET_Z_REF"]

# Target = ATV (2.0 × 1.1 m, wheels to 0.95 m) carrying a 1.8 m mannequin standing on its rear: 0 … 2.75 m.
TARGET_HEIGHT = 2.75
TARGET_Z_REF = 0.5 * TARGET_HEIGHT  # reference point: centre of the bounding volume

GREY = (0.55, 0.56, 0.57, 1.0)
CONCRETE = (0.62, 0.62, 0.6, 1.0)
BARK = (0.36, 0.25, 0.16, 1.0)
LEAF = (0.2, 0.38, 0.15, 1.0)
SKIN = (0.85, 0.67, 0.52, 1.0)
SHIRT = (0.1, 0.35, 0.85, 1.0)
PANTS = (0.15, 0.15, 0.2, 1.0)



def _winding_segments(rng: np.random.Generator, first_m: float, min_length_m: float,
                      radius_m: Tuple[float, float], angle_rad: Tuple[float, float],
                      straight_m: Tuple[float, float]) -> List[Tuple[float, float]]:
    """(length, curvature) segments: a straight of `first_m`, then alternating left/right arcs (random radius and
    angle) each followed by a random straight, until the path is at least `min_length_m` long."""
    segs: List[Tuple[float, float]] = [(first_m, 0.0)]
    total = first_m
    sign = rng.choice([-1.0, 1.0])
    while total < min_length_m:
        R = float(rng.uniform(*radius_m))
        ang = float(rng.uniform(*angle_rad))
        segs.append((R * ang, sign / R))
        sign = -sign
        straight = float(rng.uniform(*straight_m))
        segs.append((straight, 0.0))
        total += R * ang + straight
    return segs

def mannequin_primitives(b: PrimitiveBuilder, x: float, y: float, z0: float, category: str) -> None:
    """A 1.8 m mannequin standing at (x, y, z0): legs, torso, head (vertical cylinders)."""
    b.cylinder(x, y, 0.16, z0, z0 + 0.85, PANTS, category=category)
    b.cylinder(x, y, 0.23, z0 + 0.85, z0 + 1.5, SHIRT, category=category)
    b.cylinder(x, y, 0.12, z0 + 1.5, z0 + 1.8, SKIN, category=category)


def target_primitives() -> Primitives:
    """The target in its own frame: origin on the ground below the reference point, x forward."""
    b = PrimitiveBuilder()
    red = (0.8, 0.12, 0.08, 1.0)
    black = (0.08, 0.08, 0.08, 1.0)
    b.box((0.0, 0.0, 0.65), (1.0, 0.55, 0.3), 0.0, red, category="target")
    for sx in (-0.7, 0.7):
        for sy in (-0.6, 0.6):
            b.box((sx, sy, 0.3), (0.3, 0.12, 0.3), 0.0, black, category="target")
    b.box((0.75, 0.0, 1.05), (0.08, 0.4, 0.1), 0.0, black, category="target")
    mannequin_primitives(b, -0.3, 0.0, 0.95, "target")
    return b.build()


@dataclass(frozen=True)
class DecoyWalk:
    """A decoy mannequin that stands at ``start_xy`` (m, W) until ``t_start``, walks at ``v_xy`` (m/s) until
    ``t_end`` (s), then stands where it got to (a bystander crossing the street)."""

    start_xy: Tuple[float, float]
    v_xy: Tuple[float, float]
    t_start: float
    t_end: float

    def __post_init__(self) -> None:
        vals = [*self.start_xy, *self.v_xy, self.t_start, self.t_end]
        if len(self.start_xy) != 2 or len(self.v_xy) != 2 or not all(math.isfinite(float(v)) for v in vals):
            raise ValueError(f"a decoy walk needs finite start_xy (2), v_xy (2), t_start, t_end; got {self}")
        if self.t_end < self.t_start:
            raise ValueError(f"a decoy walk ends before it starts: t_start {self.t_start}, t_end {self.t_end}")

    def offset(self, t: float) -> Tuple[float, float]:
        """Displacement (m, W) from ``start_xy`` at time t."""
        tau = min(max(float(t) - self.t_start, 0.0), self.t_end - self.t_start)
        return self.v_xy[0] * tau, self.v_xy[1] * tau


@dataclass
class Mission:
    name: str
    d_safe_m: float
    vertical_offset_m: float
    trajectory: Trajectory
    obstacles: Primitives
    decoys_xy: List[Tuple[float, float]] = field(default_factory=list)
    walking_decoys: List[DecoyWalk] = field(default_factory=list)
    """Decoys that move (after the static ones in the segmentation labels); none in the generated missions."""
    illumination: Callable[[np.ndarray], float] = lambda p: 1.0
    ground_rgba: Tuple[float, float, float, float] = (0.35, 0.33, 0.3, 1.0)
    summary: Dict[str, float] = field(default_factory=dict)


def _lead_in(xy: np.ndarray, hd: np.ndarray, d_safe_m: float) -> np.ndarray:
    """Samples (10, 2) of the stretch the drone flies first: from 2 m behind its launch point (d_safe behind the
    target's start, on the path's initial heading) to 1 m before the path's first point. The generators keep it
    as free as the path itself: before 2026-12-19 they did not, and on 17 of 50 forest seeds a trunk stood within
    0.35 m of the launch point (the take-off collisions of issue 24), on building-transition seed 33 a parked car."""
    back = np.array([np.cos(hd[0]), np.sin(hd[0])])
    return xy[0] - np.outer(np.linspace(d_safe_m + 2.0, 1.0, 10), back)


def _dist_to_polyline(pts: np.ndarray, path_xy: np.ndarray, reach: float = 30.0) -> np.ndarray:
    """Horizontal distance (m) from points (M, 2) to the nearest path sample, exact up to `reach` (inf beyond).

    Path samples are binned in `reach`-sized cells; each cell's samples are compared only with the points
    within `reach` of the cell, so a 1 km path costs milliseconds.
    """
    out = np.full(pts.shape[0], np.inf)
    cell = np.floor(path_xy / reach).astype(np.int64)
    keys, inv = np.unique(cell, axis=0, return_inverse=True)
    inv = inv.ravel()
    for k in range(keys.shape[0]):
        samp = path_xy[inv == k]
        lo = keys[k] * reach - reach
        hi = keys[k] * reach + 2 * reach
        sel = np.nonzero((pts[:, 0] >= lo[0]) & (pts[:, 0] < hi[0]) & (pts[:, 1] >= lo[1]) & (pts[:, 1] < hi[1]))[0]
        if sel.size == 0:
            continue
        d = pts[sel, None, :] - samp[None, :, :]
        out[sel] = np.minimum(out[sel], np.sqrt((d * d).sum(axis=2).min(axis=1)))
    return out


def _box_dist_to_path(centre: np.ndarray, half: np.ndarray, yaw: np.ndarray, path_xy: np.ndarray,
                      chunk: int = 256) -> np.ndarray:
    """Horizontal distance (m) from each box footprint to the nearest path sample (every 0.5 m)."""
    out = np.empty(centre.shape[0])
    sub = path_xy[::2]
    for i in range(0, centre.shape[0], chunk):
        c = centre[i:i + chunk, None, :2]
        h = half[i:i + chunk, None, :]
        cs, sn = np.cos(yaw[i:i + chunk])[:, None], np.sin(yaw[i:i + chunk])[:, None]
        d = sub[None, :, :] - c
        lx = np.abs(cs * d[..., 0] + sn * d[..., 1]) - h[..., 0]
        ly = np.abs(-sn * d[..., 0] + cs * d[..., 1]) - h[..., 1]
        dist = np.hypot(np.maximum(lx, 0), np.maximum(ly, 0)) + np.minimum(np.maximum(lx, ly), 0)
        out[i:i + chunk] = dist.min(axis=1)
    return out


# ------------------------------------------------------------------ urban maze
def urban_maze(seed: int) -> Mission:
    """Container yard: 12 m corridors with sharp 90° turns (R 5 m), stacked grey containers, poles, a wreck."""
    rng = np.random.default_rng([seed, 1])
    half_w = 6.0
    segs: List[Tuple[float, float]] = [(30.0, 0.0)]
    heading = 0  # in quarter turns: 0 east, +1 north, −1 south; staying in {−1, 0, 1} keeps the path monotone in x
    R = 5.0
    for _ in range(6):
        turn = rng.choice([-1, 1]) if heading == 0 else -heading
        heading += turn
        segs.append((0.5 * np.pi * R, turn / R))
        segs.append((float(rng.uniform(28.0, 45.0)), 0.0))
    xy, hd, kap = curvature_path((0.0, 0.0), 0.0, segs, smooth_m=4.0)
    traj = Trajectory(xy, hd, kap, v_max=6.0, a_lat=2.5, a_long=1.5, z_ref=TARGET_Z_REF)

    b = PrimitiveBuilder()
    # Container walls: rows along both sides of every straight, extended past its ends to close the corners, a
    # second row behind; anything that would intrude into a corridor is removed.
    L, W, H = 12.2, 2.44, 2.6
    straight = np.abs(kap) < 1e-9
    edges = np.flatnonzero(np.diff(np.r_[0, straight.astype(int), 0]))
    cents, yaws = [], []
    for i0, i1 in zip(edges[::2], edges[1::2]):
        if (i1 - i0) * 0.25 < 5.0:
            continue
        u = np.array([np.cos(hd[i0]), np.sin(hd[i0])])
        nrm = np.array([-u[1], u[0]])
        for off in (half_w + 0.5 * W + 0.1, half_w + 1.5 * W + 0.4):
            for side in (-1.0, 1.0):
                for a_ in np.arange(-16.0, (i1 - i0) * 0.25 + 16.0, L + 0.5):
                    cents.append(xy[i0] + (a_ + 0.5 * L) * u + side * off * nrm)
                    yaws.append(hd[i0])
    cents_a = np.array(cents)
    yaws_a = np.array(yaws)
    halves_a = np.tile([0.5 * L, 0.5 * W], (cents_a.shape[0], 1))
    dist = _box_dist_to_path(np.c_[cents_a, np.zeros(len(cents))], halves_a, yaws_a, xy)
    keep = dist > half_w
    # Drop near-duplicates where the rows of two straights meet.
    kept: List[np.ndarray] = []
    for i in np.flatnonzero(keep):
        if any(np.hypot(*(cents_a[i] - c)) < 2.0 for c in kept):
            keep[i] = False
        else:
            kept.append(cents_a[i])
    palette = [GREY, GREY, GREY, (0.55, 0.22, 0.15, 1), (0.15, 0.3, 0.5, 1), (0.25, 0.42, 0.3, 1)]
    n_cont = 0
    for (cx_, cy_), (hx, hy), yw in zip(cents_a[keep], halves_a[keep], yaws_a[keep]):
        col = palette[int(rng.integers(len(palette)))]
        levels = 2 if rng.random() < 0.45 else 1
        b.box((cx_, cy_, 0.5 * H * levels), (hx, hy, 0.5 * H * levels), float(yw), col, category="container",
              low_texture=col is GREY)
        n_cont += levels
    # Poles along the corridor edges (thin), and one wreck partly in a corridor.
    s_idx = np.arange(int(20 / 0.25), xy.shape[0] - 40, int(18 / 0.25))
    n_pole = 0
    for i in s_idx:
        side = rng.choice([-1.0, 1.0])
        nrm = np.array([-np.sin(hd[i]), np.cos(hd[i])])
        p = xy[i] + side * (half_w - 0.6) * nrm
        if np.min(np.hypot(*(xy - p).T)) > half_w - 0.8:
            b.cylinder(p[0], p[1], 0.12, 0.0, 6.0, (0.7, 0.7, 0.72, 1), category="pole", thin=True)
            n_pole += 1
    # Wreck: a burnt car on a straight, 1 m into the corridor (the target passes beside it).
    straight = [i for i in range(200, xy.shape[0] - 200) if abs(kap[i]) < 1e-6]
    i = straight[len(straight) // 2]
    side = rng.choice([-1.0, 1.0])
    nrm = np.array([-np.sin(hd[i]), np.cos(hd[i])])
    p = xy[i] + side * (half_w - 1.0) * nrm
    b.box((p[0], p[1], 0.75), (2.2, 0.9, 0.75), hd[i] + 0.2, (0.2, 0.18, 0.17, 1), category="wreck")
    obstacles = b.build()
    return Mission("urban-maze", 6.0, 0.0, traj, obstacles, ground_rgba=(0.4, 0.4, 0.4, 1.0),
                   summary={"path_m": traj.length_m, "corridor_width_m": 2 * half_w, "turn_radius_m": R,
                            "containers": n_cont, "container_boxes": int(keep.sum()), "poles": n_pole,
                            "wrecks": 1})


# ---------------------------------------------------------------- forest trail
def forest_trail(seed: int) -> Mission:
    """≥ 1.1 km trail through a forest: trunks on a jittered 3.5 m grid up to 28 m off the trail, branches over it."""
    rng = np.random.default_rng([seed, 2])
    segs = _winding_segments(rng, 60.0, 1150.0, (90.0, 180.0), (0.3, 0.8), (80.0, 180.0))
    xy, hd, kap = curvature_path((0.0, 0.0), 0.0, segs, smooth_m=20.0)
    traj = Trajectory(xy, hd, kap, v_max=15.0, a_lat=2.5, a_long=2.0, z_ref=TARGET_Z_REF)

    clear = 4.5  # trail half width free of trunks (m)
    d_safe = 8.0
    spacing = 3.5
    lo = xy.min(axis=0) - 30.0
    hi = xy.max(axis=0) + 30.0
    gx, gy = np.meshgrid(np.arange(lo[0], hi[0], spacing), np.arange(lo[1], hi[1], spacing))
    pts = np.stack([gx.ravel(), gy.ravel()], axis=1) + rng.uniform(-0.45, 0.45, (gx.size, 2)) * spacing
    d = _dist_to_polyline(pts, xy[::4])
    r = rng.uniform(0.15, 0.4, pts.shape[0])
    keep = (d > clear + r + 0.5) & (d < 28.0) & (rng.random(pts.shape[0]) < 0.8)
    b = PrimitiveBuilder()
    pts, r, d = pts[keep], r[keep], d[keep]
    heights = rng.uniform(8.0, 16.0, pts.shape[0])
    # The clearing also covers the lead-in (_lead_in). Trunks there are dropped after the draws, so the rest of each
    # seed's forest is unchanged.
    on_lead_in = _dist_to_polyline(pts, _lead_in(xy, hd, d_safe)) <= clear + r + 0.5
    for (x, y), ri, h, drop in zip(pts, r, heights, on_lead_in):
        if not drop:
            b.cylinder(x, y, ri, 0.0, h, BARK, category="tree")
    n_trees = int(np.count_nonzero(~on_lead_in))
    # Overhanging branches from the trunks nearest the trail: thin horizontal boxes pointing over it, 3.4–4.8 m up.
    near = np.nonzero(d < clear + 2.5)[0]
    n_br = 0
    for j in near[rng.random(near.shape[0]) < 0.35]:
        k = int(np.argmin(np.hypot(*(xy[::4] - pts[j]).T))) * 4
        to_path = xy[k] - pts[j]
        yaw = float(np.arctan2(to_path[1], to_path[0]))
        length = float(rng.uniform(2.0, 3.5))
        z = float(rng.uniform(3.4, 4.8))
        if on_lead_in[j]:  # its trunk was dropped (after the draws: the other branches stay as they were)
            continue
        c = pts[j] + 0.5 * length * np.array([np.cos(yaw), np.sin(yaw)])
        b.box((c[0], c[1], z), (0.5 * length, 0.07, 0.07), yaw, BARK, category="branch", thin=True)
        n_br += 1
    obstacles = b.build()
    return Mission("forest-trail", d_safe, 0.0, traj, obstacles, ground_rgba=(0.3, 0.36, 0.2, 1.0),
                   summary={"path_m": traj.length_m, "trail_clear_half_width_m": clear, "trees": n_trees,
                            "branches": n_br, "target_speed_max_kmh": 3.6 * traj.v_max_reached})


# ---------------------------------------------------------- building transition
def building_transition(seed: int) -> Mission:
    """Open lot (parked cars, light poles) → 50 × 30 × 10 m hangar (dark inside) → outside; 2 decoys past the exit."""
    rng = np.random.default_rng([seed, 3])
    bend = float(rng.uniform(0.25, 0.45)) * rng.choice([-1.0, 1.0])
    R = 40.0
    segs = [(35.0, 0.0), (R * abs(bend), np.sign(bend) / R), (25.0, 0.0), (R * abs(bend), -np.sign(bend) / R),
            (30.0, 0.0)]
    xy0, hd0, _ = curvature_path((0.0, 0.0), 0.0, segs, smooth_m=10.0)
    # The hangar starts 25 m after the lot; its axis is the path's final heading (0 after the S-bend).
    door_s = xy0.shape[0] - 1
    hangar_len, hangar_w, hangar_h, door_w, door_h = 50.0, 30.0, 10.0, 14.0, 8.0
    segs += [(hangar_len + 10.0, 0.0), (30.0, 0.0), (R * 0.5, rng.choice([-1.0, 1.0]) / R), (40.0, 0.0)]
    xy, hd, kap = curvature_path((0.0, 0.0), 0.0, segs, smooth_m=10.0)
    traj = Trajectory(xy, hd, kap, v_max=5.0, a_lat=2.0, a_long=1.2, z_ref=TARGET_Z_REF)
    x_in = xy0[door_s, 0] + 5.0  # hangar entry wall plane (path heading is +x here)
    y_c = xy0[door_s, 1]
    x_out = x_in + hangar_len

    b = PrimitiveBuilder()
    t = 0.4  # wall thickness
    # End walls with a door: two side panels and a lintel each.
    for xw in (x_in, x_out):
        side = 0.5 * (hangar_w - door_w)
        for sgn in (-1.0, 1.0):
            b.box((xw, y_c + sgn * (0.5 * door_w + 0.5 * side), 0.5 * hangar_h), (t / 2, 0.5 * side, 0.5 * hangar_h),
                  0.0, CONCRETE, category="wall", low_texture=True)
        b.box((xw, y_c, 0.5 * (door_h + hangar_h)), (t / 2, 0.5 * door_w, 0.5 * (hangar_h - door_h)), 0.0, CONCRETE,
              category="wall", low_texture=True)
    for sgn in (-1.0, 1.0):  # long walls
        b.box((0.5 * (x_in + x_out), y_c + sgn * 0.5 * hangar_w, 0.5 * hangar_h), (0.5 * hangar_len, t / 2,
              0.5 * hangar_h), 0.0, CONCRETE, category="wall", low_texture=True)
    b.box((0.5 * (x_in + x_out), y_c, hangar_h + 0.2), (0.5 * hangar_len, 0.5 * hangar_w, 0.2), 0.0, GREY,
          category="roof", low_texture=True)
    # Inside: pillars and crate stacks along the walls (leave the central 14 m free).
    n_in = 0
    for xp in np.arange(x_in + 10.0, x_out - 5.0, 10.0):
        for sgn in (-1.0, 1.0):
            b.cylinder(xp, y_c + sgn * 8.5, 0.3, 0.0, hangar_h, GREY, category="pillar", low_texture=True)
            n_in += 1
            if rng.random() < 0.6:
                b.box((xp + 4.0, y_c + sgn * float(rng.uniform(10.5, 13.0)), 1.0), (1.2, 1.0, 1.0),
                      float(rng.uniform(0, np.pi)), (0.5, 0.4, 0.25, 1), category="crate")
                n_in += 1
    # Open lot: parked cars and light poles beside the approach (≥ 7 m from the path and its lead-in).
    n_lot = 0
    lead_in = _lead_in(xy0, hd0, 8.0)
    for _ in range(40):
        p = np.array([rng.uniform(-10.0, x_in - 8.0), rng.uniform(y_c - 40.0, y_c + 40.0)])
        if np.min(np.hypot(*(xy0 - p).T)) < 7.5:
            continue
        yaw = float(rng.choice([0.0, np.pi / 2]) + rng.normal(0, 0.05))
        rgba = tuple(rng.uniform(0.2, 0.8, 3)) + (1.0,)
        if np.min(np.hypot(*(lead_in - p).T)) < 7.5:  # after the draws: the other cars stay where they were
            continue
        b.box((p[0], p[1], 0.75), (2.2, 0.9, 0.75), yaw, rgba, category="car")
        n_lot += 1
    for xp in np.arange(0.0, x_in - 10.0, 20.0):
        for sgn in (-1.0, 1.0):
            p = np.array([xp, float(np.interp(xp, xy0[:, 0], xy0[:, 1])) + sgn * 9.0])
            if np.min(np.hypot(*(xy0 - p).T)) > 7.0:
                b.cylinder(p[0], p[1], 0.1, 0.0, 8.0, (0.7, 0.7, 0.7, 1), category="pole", thin=True)
                n_lot += 1
    obstacles = b.build()
    # Two decoy mannequins just outside the exit, beside the path.
    decoys = [(x_out + 6.0, y_c + 4.5), (x_out + 11.0, y_c - 5.0)]

    def illumination(p: np.ndarray) -> float:
        """1 outside, 0.12 inside the hangar; 4 m ramps at the doors."""
        inside_x = min(p[0] - x_in, x_out - p[0])
        inside_y = 0.5 * hangar_w - abs(p[1] - y_c)
        depth = min(inside_x, inside_y)
        f = float(np.clip((depth + 1.0) / 4.0, 0.0, 1.0))
        return 1.0 - 0.88 * f

    return Mission("building-transition", 8.0, 0.0, traj, obstacles, decoys_xy=decoys, illumination=illumination,
                   ground_rgba=(0.42, 0.42, 0.42, 1.0),
                   summary={"path_m": traj.length_m, "hangar_m": (hangar_len, hangar_w, hangar_h),
                            "door_m": (door_w, door_h), "inside_obstacles": n_in, "lot_obstacles": n_lot,
                            "decoys": 2, "x_in": x_in, "x_out": x_out})


# ------------------------------------------------------------ elevated tracking
def elevated_tracking(seed: int) -> Mission:
    """Mixed terrain (grass with bushes, a rocky field, a copse, low walls, a shed); the drone flies 6 m higher."""
    rng = np.random.default_rng([seed, 4])
    segs = _winding_segments(rng, 40.0, 450.0, (35.0, 70.0), (0.5, 1.2), (30.0, 70.0))
    xy, hd, kap = curvature_path((0.0, 0.0), 0.0, segs, smooth_m=10.0)
    traj = Trajectory(xy, hd, kap, v_max=8.0, a_lat=2.5, a_long=1.5, z_ref=TARGET_Z_REF)
    b = PrimitiveBuilder()
    counts = {"bushes": 0, "rocks": 0, "trees": 0, "walls": 0, "sheds": 0}
    n = xy.shape[0]
    zone = (np.arange(n) * 4 // n)  # four terrain zones along the path
    for i in range(0, n, 12):  # every 3 m of path, a few things either side
        nrm = np.array([-np.sin(hd[i]), np.cos(hd[i])])
        for _ in range(2):
            off = float(rng.uniform(4.0, 25.0)) * rng.choice([-1.0, 1.0])
            p = xy[i] + off * nrm + rng.normal(0, 1.0, 2)
            dmin = float(np.min(np.hypot(*(xy[::4] - p).T)))
            z = zone[i]
            if z == 0 and dmin > 3.0:  # grass: bushes
                b.cylinder(p[0], p[1], float(rng.uniform(0.4, 1.1)), 0.0, float(rng.uniform(0.5, 1.4)), LEAF,
                           category="bush")
                counts["bushes"] += 1
            elif z == 1 and dmin > 3.0:  # rocky field
                s = rng.uniform(0.3, 1.1, 3)
                b.box((p[0], p[1], s[2]), tuple(s), float(rng.uniform(0, np.pi)), (0.5, 0.48, 0.45, 1),
                      category="rock")
                counts["rocks"] += 1
            elif z == 2 and dmin > 8.0 and rng.random() < 0.6:  # copse: tall trees away from the track
                b.cylinder(p[0], p[1], float(rng.uniform(0.2, 0.4)), 0.0, float(rng.uniform(8.0, 13.0)), BARK,
                           category="tree")
                counts["trees"] += 1
            elif z == 3 and dmin > 6.0 and rng.random() < 0.15:  # farmyard: low walls
                yaw = float(hd[i] + rng.normal(0, 0.2))
                b.box((p[0], p[1], 0.6), (float(rng.uniform(2.0, 5.0)), 0.2, 0.6), yaw, CONCRETE, category="wall",
                      low_texture=True)
                counts["walls"] += 1
    # A shed beside the farmyard.
    i = int(0.85 * n)
    nrm = np.array([-np.sin(hd[i]), np.cos(hd[i])])
    p = xy[i] + 14.0 * nrm
    b.box((p[0], p[1], 2.0), (4.0, 3.0, 2.0), float(hd[i]), (0.5, 0.35, 0.25, 1), category="shed")
    counts["sheds"] = 1
    obstacles = b.build()
    return Mission("elevated-tracking", 8.0, 6.0, traj, obstacles, ground_rgba=(0.33, 0.38, 0.25, 1.0),
                   summary={"path_m": traj.length_m, **counts})


MISSIONS: Dict[str, Callable[[int], Mission]] = {
    "urban-maze": urban_maze,
    "forest-trail": forest_trail,
    "building-transition": building_transition,
    "elevated-tracking": elevated_tracking,
}
