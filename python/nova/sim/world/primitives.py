"""The true geometry of a world: vertical cylinders and yaw-rotated boxes, with analytic distance and ray casting.

Every obstacle, the target and the decoys are made of these two primitives, so the MuJoCo scene, the fast-mode ray
caster and the clearance check all use the same shapes. World frame W: ENU, z up, ground plane z = 0.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import List, Optional, Sequence, Tuple

import numpy as np

__all__ = ["ClearanceIndex", "Primitives", "PrimitiveBuilder", "cast_rays", "pair_rays"]

CYLINDER = 0
BOX = 1


@dataclass
class Primitives:
    """A set of primitives in one flat table (index i is the primitive id).

    kind: 0 vertical cylinder (centre (x, y, (z0+z1)/2), radius = half[0], half-height = half[2]),
    1 box (centre, half extents, yaw about z).
    """

    kind: np.ndarray  # (N,) int8
    centre: np.ndarray  # (N, 3) m
    half: np.ndarray  # (N, 3) m: box half extents; cylinder (r, r, half height)
    yaw: np.ndarray  # (N,) rad (boxes only; 0 for cylinders)
    rgba: np.ndarray  # (N, 4) float32
    low_texture: np.ndarray  # (N,) bool: stereo matching fails often (grey walls)
    thin_m: np.ndarray  # (N,) float32: width of a thin structure (m), 0 if not thin
    category: List[str] = field(default_factory=list)  # per primitive: "container", "tree", ...

    def __len__(self) -> int:
        return int(self.kind.shape[0])

    @property
    def radius_xy(self) -> np.ndarray:
        """Radius of the footprint's bounding circle (m)."""
        return np.where(self.kind == CYLINDER, self.half[:, 0], np.hypot(self.half[:, 0], self.half[:, 1]))

    def transformed(self, p_W: np.ndarray, yaw: float) -> "Primitives":
        """The same primitives moved by a rigid yaw rotation + translation (for the moving target)."""
        c, s = np.cos(yaw), np.sin(yaw)
        R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        return Primitives(
            self.kind, self.centre @ R.T + p_W, self.half, self.yaw + yaw, self.rgba, self.low_texture,
            self.thin_m, self.category,
        )

    def subset(self, idx: np.ndarray, with_category: bool = False) -> "Primitives":
        cat = [self.category[i] for i in np.asarray(idx).ravel()] if (with_category and self.category) else []
        return Primitives(
            self.kind[idx], self.centre[idx], self.half[idx], self.yaw[idx], self.rgba[idx], self.low_texture[idx],
            self.thin_m[idx], cat,
        )

    # ---------------------------------------------------------------- distances
    def distance(self, p_W: np.ndarray, idx: Optional[np.ndarray] = None) -> np.ndarray:
        """Signed distance (m) from the point (3,) to every primitive's surface (negative inside). (N,)

        With `idx`, only to those primitives (same order as idx)."""
        p = np.asarray(p_W, dtype=np.float64).reshape(3)
        if idx is None:
            centre, half, yaw, kind = self.centre, self.half, self.yaw, self.kind
        else:
            centre, half, yaw, kind = self.centre[idx], self.half[idx], self.yaw[idx], self.kind[idx]
        d = p - centre
        c, s = np.cos(yaw), np.sin(yaw)
        # Box: point in the box frame.
        lx = c * d[:, 0] + s * d[:, 1]
        ly = -s * d[:, 0] + c * d[:, 1]
        q = np.stack([np.abs(lx), np.abs(ly), np.abs(d[:, 2])], axis=1) - half
        box = np.linalg.norm(np.maximum(q, 0.0), axis=1) + np.minimum(q.max(axis=1), 0.0)
        # Vertical cylinder.
        dr = np.hypot(d[:, 0], d[:, 1]) - half[:, 0]
        dz = np.abs(d[:, 2]) - half[:, 2]
        cyl = np.hypot(np.maximum(dr, 0.0), np.maximum(dz, 0.0)) + np.minimum(np.maximum(dr, dz), 0.0)
        return np.where(kind == CYLINDER, cyl, box)

    def corners(self) -> np.ndarray:
        """The 8 corners of each primitive's bounding box (cylinders: their square prism). (N, 8, 3)"""
        sx = np.array([-1, 1, -1, 1, -1, 1, -1, 1], dtype=np.float64)
        sy = np.array([-1, -1, 1, 1, -1, -1, 1, 1], dtype=np.float64)
        sz = np.array([-1, -1, -1, -1, 1, 1, 1, 1], dtype=np.float64)
        hx, hy, hz = self.half[:, 0:1], self.half[:, 1:2], self.half[:, 2:3]
        lx, ly, lz = hx * sx, hy * sy, hz * sz
        c, s = np.cos(self.yaw)[:, None], np.sin(self.yaw)[:, None]
        x = c * lx - s * ly + self.centre[:, 0:1]
        y = s * lx + c * ly + self.centre[:, 1:2]
        z = lz + self.centre[:, 2:3]
        return np.stack([x, y, z], axis=2)

    @staticmethod
    def concat(parts: Sequence["Primitives"]) -> "Primitives":
        parts = [p for p in parts if len(p) > 0]
        if not parts:
            return PrimitiveBuilder().build()
        cat: List[str] = []
        for p in parts:
            cat.extend(p.category)
        return Primitives(
            np.concatenate([p.kind for p in parts]), np.concatenate([p.centre for p in parts]),
            np.concatenate([p.half for p in parts]), np.concatenate([p.yaw for p in parts]),
            np.concatenate([p.rgba for p in parts]), np.concatenate([p.low_texture for p in parts]),
            np.concatenate([p.thin_m for p in parts]), cat,
        )


class ClearanceIndex:
    """Exact nearest-surface distance through a uniform grid of `cell` m squares.

    Each cell lists the primitives whose footprint circle comes within `margin` of it. A query tests only its
    cell's list; any primitive not listed is > margin away horizontally, so a result ≤ margin is exact, and a
    larger one (or an empty cell) falls back to all primitives.
    """

    def __init__(self, prims: Primitives, cell: float = 8.0, margin: float = 8.0) -> None:
        self.prims, self.cell, self.margin = prims, float(cell), float(margin)
        buckets: dict = {}
        r = prims.radius_xy + margin
        lo = np.floor((prims.centre[:, :2] - r[:, None]) / cell).astype(np.int64)
        hi = np.floor((prims.centre[:, :2] + r[:, None]) / cell).astype(np.int64)
        for i in range(len(prims)):
            for ix in range(lo[i, 0], hi[i, 0] + 1):
                for iy in range(lo[i, 1], hi[i, 1] + 1):
                    buckets.setdefault((ix, iy), []).append(i)
        self._buckets = {k: np.array(v, np.int64) for k, v in buckets.items()}

    def __call__(self, p: np.ndarray) -> float:
        if len(self.prims) == 0:
            return float("inf")
        key = (int(np.floor(p[0] / self.cell)), int(np.floor(p[1] / self.cell)))
        idx = self._buckets.get(key)
        if idx is not None:
            d = float(self.prims.distance(p, idx).min())
            if d <= self.margin:
                return d
        return float(self.prims.distance(p).min())


class PrimitiveBuilder:
    """Collects primitives one by one, then :meth:`build` makes the arrays."""

    def __init__(self) -> None:
        self._rows: list = []

    def cylinder(self, x: float, y: float, r: float, z0: float, z1: float, rgba, *, category: str,
                 low_texture: bool = False, thin: bool = False) -> None:
        if not (r > 0 and z1 > z0):
            raise ValueError(f"cylinder needs r > 0 and z1 > z0, got r={r}, z0={z0}, z1={z1}")
        self._rows.append((CYLINDER, (x, y, 0.5 * (z0 + z1)), (r, r, 0.5 * (z1 - z0)), 0.0, rgba, low_texture,
                           2.0 * r if thin else 0.0, category))

    def box(self, centre, half, yaw: float, rgba, *, category: str, low_texture: bool = False,
            thin: bool = False) -> None:
        if min(half) <= 0:
            raise ValueError(f"box half extents must be > 0, got {half}")
        self._rows.append((BOX, tuple(centre), tuple(half), float(yaw), rgba, low_texture,
                           2.0 * float(min(half)) if thin else 0.0, category))

    def __len__(self) -> int:
        return len(self._rows)

    def build(self) -> Primitives:
        n = len(self._rows)
        if n == 0:
            return Primitives(np.zeros(0, np.int8), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0),
                              np.zeros((0, 4), np.float32), np.zeros(0, bool), np.zeros(0, np.float32), [])
        k, c, h, yaw, rgba, lt, thin, cat = zip(*self._rows)
        return Primitives(np.array(k, np.int8), np.array(c, np.float64), np.array(h, np.float64),
                          np.array(yaw, np.float64), np.array(rgba, np.float32), np.array(lt, bool),
                          np.array(thin, np.float32), list(cat))


# -------------------------------------------------------------------- ray casting
def pair_rays(rects: np.ndarray, xs: np.ndarray, ys: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """(ray, primitive) candidate pairs: every grid ray whose pixel lies in the primitive's screen rectangle.

    rects (P, 4) = [u0, u1, v0, v1] pixel bounds per primitive; xs (nx,), ys (ny,) the pixel centres of the grid.
    Ray index = row · nx + col.
    """
    nx = xs.shape[0]
    i0 = np.searchsorted(xs, rects[:, 0], side="left")
    i1 = np.searchsorted(xs, rects[:, 1], side="right")
    j0 = np.searchsorted(ys, rects[:, 2], side="left")
    j1 = np.searchsorted(ys, rects[:, 3], side="right")
    ncol = np.maximum(i1 - i0, 0)
    nrow = np.maximum(j1 - j0, 0)
    counts = ncol * nrow
    total = int(counts.sum())
    if total == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    prim = np.repeat(np.arange(rects.shape[0]), counts)
    starts = np.cumsum(counts) - counts
    local = np.arange(total) - np.repeat(starts, counts)
    nc = ncol[prim]
    col = i0[prim] + local % nc
    row = j0[prim] + local // nc
    return row * nx + col, prim


def cast_rays(o: np.ndarray, D: np.ndarray, prims: Primitives, ray: np.ndarray, prim: np.ndarray,
              t_min: float = 0.05) -> np.ndarray:
    """Hit parameter t of each (ray, primitive) pair (inf if missed); point = o + t·D[ray].

    D rows are scaled so that t is the camera z-depth (the optical-frame direction has z = 1).
    """
    if ray.size == 0:
        return np.zeros(0)
    k = prims.kind[prim]
    if np.any(k[1:] < k[:-1]):  # group the pairs by kind so each group is a slice, not a masked copy
        order = np.argsort(k, kind="stable")
        t = np.empty(ray.shape[0])
        t[order] = cast_rays(o, D, prims, ray[order], prim[order], t_min)
        return t
    split = int(np.searchsorted(k, BOX))
    d = D[ray]
    c = prims.centre[prim]
    h = prims.half[prim]
    rel = o[None, :] - c  # origin relative to the centre
    t = np.full(ray.shape[0], np.inf)

    cyl = slice(0, split)
    if split > 0:
        dc, rc, hc = d[cyl], rel[cyl], h[cyl]
        a = dc[:, 0] ** 2 + dc[:, 1] ** 2
        b = rc[:, 0] * dc[:, 0] + rc[:, 1] * dc[:, 1]
        cc = rc[:, 0] ** 2 + rc[:, 1] ** 2 - hc[:, 0] ** 2
        disc = b * b - a * cc
        with np.errstate(invalid="ignore", divide="ignore"):
            ts = (-b - np.sqrt(disc)) / a
            zs = rc[:, 2] + ts * dc[:, 2]
            side_ok = (disc >= 0) & (a > 1e-12) & (ts > t_min) & (np.abs(zs) <= hc[:, 2])
            best = np.where(side_ok, ts, np.inf)
            # End caps (top and bottom discs).
            for sign in (1.0, -1.0):
                tc = (sign * hc[:, 2] - rc[:, 2]) / dc[:, 2]
                xc = rc[:, 0] + tc * dc[:, 0]
                yc = rc[:, 1] + tc * dc[:, 1]
                ok = (tc > t_min) & (xc * xc + yc * yc <= hc[:, 0] ** 2)
                best = np.where(ok & (tc < best), tc, best)
        t[cyl] = best

    box = slice(split, ray.shape[0])
    if split < ray.shape[0]:
        db, rb, hb = d[box], rel[box], h[box]
        yaw = prims.yaw[prim[box]]
        cs, sn = np.cos(yaw), np.sin(yaw)
        px = cs * rb[:, 0] + sn * rb[:, 1]
        py = -sn * rb[:, 0] + cs * rb[:, 1]
        dx = cs * db[:, 0] + sn * db[:, 1]
        dy = -sn * db[:, 0] + cs * db[:, 1]
        lo = np.full(px.shape, -np.inf)
        hi = np.full(px.shape, np.inf)
        with np.errstate(invalid="ignore", divide="ignore"):
            for p_, d_, h_ in ((px, dx, hb[:, 0]), (py, dy, hb[:, 1]), (rb[:, 2], db[:, 2], hb[:, 2])):
                inv = 1.0 / d_
                ta = (-h_ - p_) * inv
                tb = (h_ - p_) * inv
                near = np.minimum(ta, tb)
                far = np.maximum(ta, tb)
                # A ray parallel to a slab: inside it for all t, or never.
                par = np.abs(d_) < 1e-12
                inside = np.abs(p_) <= h_
                near = np.where(par, np.where(inside, -np.inf, np.inf), near)
                far = np.where(par, np.where(inside, np.inf, -np.inf), far)
                lo = np.maximum(lo, near)
                hi = np.minimum(hi, far)
        ok = (hi >= lo) & (lo > t_min)
        t[box] = np.where(ok, lo, np.inf)
    return t


_EDGES = np.array([[0, 1], [2, 3], [4, 5], [6, 7], [0, 2], [1, 3], [4, 6], [5, 7], [0, 4], [1, 5], [2, 6], [3, 7]])


def screen_rects(corners_W: np.ndarray, p_WC: np.ndarray, R_WC: np.ndarray, fx: float, fy: float, cx: float,
                 cy: float, width: int, height: int, z_near: float = 0.05) -> Tuple[np.ndarray, np.ndarray]:
    """Pixel rectangle [u0, u1, v0, v1] of each primitive's bounding corners and whether it may be visible.

    A box straddling the near plane is clipped by it (its edges' intersections with the plane bound the rest);
    one wholly behind the camera is invisible.
    """
    pc = (corners_W - p_WC) @ R_WC  # (P, 8, 3) in C
    z = pc[..., 2]
    front = z > z_near
    behind = ~front.any(axis=1)
    zs = np.where(front, z, 1.0)
    u = fx * pc[..., 0] / zs + cx
    v = fy * pc[..., 1] / zs + cy
    big = 1e9
    umin = np.where(front, u, big).min(axis=1)
    umax = np.where(front, u, -big).max(axis=1)
    vmin = np.where(front, v, big).min(axis=1)
    vmax = np.where(front, v, -big).max(axis=1)
    straddle = ~behind & ~front.all(axis=1)
    if straddle.any():
        q = pc[straddle]
        a, b = q[:, _EDGES[:, 0]], q[:, _EDGES[:, 1]]  # (S, 12, 3)
        za, zb = a[..., 2] - z_near, b[..., 2] - z_near
        cross = (za * zb) < 0
        with np.errstate(divide="ignore", invalid="ignore"):
            f = np.where(cross, za / (za - zb), 0.0)[..., None]
        pt = a + f * (b - a)
        ue = np.where(cross, fx * pt[..., 0] / z_near + cx, np.nan)
        ve = np.where(cross, fy * pt[..., 1] / z_near + cy, np.nan)
        umin[straddle] = np.fmin(umin[straddle], np.nanmin(np.where(cross, ue, big), axis=1))
        umax[straddle] = np.fmax(umax[straddle], np.nanmax(np.where(cross, ue, -big), axis=1))
        vmin[straddle] = np.fmin(vmin[straddle], np.nanmin(np.where(cross, ve, big), axis=1))
        vmax[straddle] = np.fmax(vmax[straddle], np.nanmax(np.where(cross, ve, -big), axis=1))
    rects = np.stack([umin, umax, vmin, vmax], axis=1)
    rects = np.clip(rects, -2.0, max(width, height) + 2.0)
    visible = ~behind & (rects[:, 1] >= -0.5) & (rects[:, 0] <= width - 0.5) & (rects[:, 3] >= -0.5) & (
        rects[:, 2] <= height - 0.5)
    return rects, visible


def first_hits(n_rays: int, ray: np.ndarray, prim: np.ndarray, t: np.ndarray,
               ground_t: Optional[np.ndarray] = None) -> Tuple[np.ndarray, np.ndarray]:
    """Nearest hit per ray: depth (n_rays,) (inf: nothing) and primitive id (−1: ground or nothing)."""
    best = np.full(n_rays, np.inf) if ground_t is None else ground_t.copy()
    hit = np.full(n_rays, -1, np.int64)
    if ray.size:
        np.minimum.at(best, ray, t)
        win = (t == best[ray]) & np.isfinite(t)
        hit[ray[win]] = prim[win]
    return best, hit
