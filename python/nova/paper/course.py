"""The indoor–outdoor repeatability course of the paper's Table II, built with the world's public API
(:class:`nova.sim.world.missions.Mission`, :class:`~nova.sim.world.path.Trajectory`,
:class:`~nova.sim.world.primitives.PrimitiveBuilder`, :class:`nova.sim.world.World`), as nova.sim.trials builds
its worlds; no world code is changed.

The paper gives only "indoor–outdoor course, d_safe 8 m" and the trials' figures; the layouts below are NOVA's own
(docs/paper.md, "Table II"). Both start with 40 m east across an open yard and a 10 m wide, 6 m high door into a
dark 30 × 30 × 8 m hall:

* ``through`` (the default): straight across the hall, out through the door opposite, 10 m on, a 90° left turn of
  radius 12 m in the open and 30 m north;
* ``corner``: a 90° left turn of radius 8 m inside the hall, out through a door in its north wall, 40 m north.

The target (the ATV with its rider) drives at up to 2 m/s, about a brisk walk; "reverse" is the same path the
other way. The geometry has no random part: the seed only draws the noise (stereo, IMU, gusts, detector), so two
seeds are two trials of one course.
"""

from __future__ import annotations

from typing import Any, Tuple

import numpy as np

__all__ = ["COURSE", "DIRECTIONS", "LAYOUTS", "course_mission", "course_name", "course_world"]

COURSE = "indoor-outdoor"
DIRECTIONS = ("forward", "reverse")
LAYOUTS = ("through", "corner")
D_SAFE_M = 8.0
V_MAX_MPS = 2.0

_APPROACH_M, _HALL_M, _HALL_H_M, _DOOR_W_M, _DOOR_H_M, _WALL_T_M = 40.0, 30.0, 8.0, 10.0, 6.0, 0.4
_CORNER_R_M, _CORNER_EXIT_M = 8.0, 40.0  # corner: the turn inside, the leg after the north door
_THROUGH_OUT_M, _THROUGH_R_M, _THROUGH_EXIT_M = 10.0, 12.0, 30.0  # through: after the east door, the turn, north


def course_name(layout: str, direction: str) -> str:
    """The run's name: ``indoor-outdoor-forward`` (the default layout), ``indoor-outdoor-corner-reverse``, …"""
    return "-".join([COURSE] + ([] if layout == LAYOUTS[0] else [layout]) + [direction])


def _path(layout: str, direction: str) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    from nova.sim.world.path import curvature_path

    if layout == "corner":
        inside_straight = 0.5 * _HALL_M - _CORNER_R_M  # door → turn and turn → door, metres
        segs = [(_APPROACH_M + inside_straight, 0.0), (0.5 * np.pi * _CORNER_R_M, 1.0 / _CORNER_R_M),
                (inside_straight + _CORNER_EXIT_M, 0.0)]
    else:
        segs = [(_APPROACH_M + _HALL_M + _THROUGH_OUT_M, 0.0), (0.5 * np.pi * _THROUGH_R_M, 1.0 / _THROUGH_R_M),
                (_THROUGH_EXIT_M, 0.0)]
    xy, hd, kap = curvature_path((0.0, 0.0), 0.0, segs, smooth_m=6.0)
    if direction == "reverse":
        xy, hd, kap = xy[::-1].copy(), hd[::-1] + np.pi, -kap[::-1]
    return xy, hd, kap


def _wall_with_door(b: Any, along_x: bool, at: float, lo: float, hi: float, door_c: float, rgba) -> None:
    """A wall from lo to hi (m) along x (at y = at) or along y (at x = at), with a door centred at door_c."""
    t, h = _WALL_T_M, _HALL_H_M
    pieces = [(lo, door_c - 0.5 * _DOOR_W_M, 0.0, h), (door_c + 0.5 * _DOOR_W_M, hi, 0.0, h),
              (door_c - 0.5 * _DOOR_W_M, door_c + 0.5 * _DOOR_W_M, _DOOR_H_M, h)]
    for a, c, z0, z1 in pieces:
        mid, half = 0.5 * (a + c), 0.5 * (c - a)
        centre = (mid, at, 0.5 * (z0 + z1)) if along_x else (at, mid, 0.5 * (z0 + z1))
        size = (half, t / 2, 0.5 * (z1 - z0)) if along_x else (t / 2, half, 0.5 * (z1 - z0))
        b.box(centre, size, 0.0, rgba, category="wall", low_texture=True)


def course_mission(direction: str, layout: str = LAYOUTS[0]):
    """The course as a :class:`nova.sim.world.missions.Mission`: ``layout`` (:data:`LAYOUTS`) flown ``direction``
    ("forward" or "reverse")."""
    from nova.sim.world.missions import CONCRETE, GREY, TARGET_Z_REF, Mission
    from nova.sim.world.path import Trajectory
    from nova.sim.world.primitives import PrimitiveBuilder

    if direction not in DIRECTIONS:
        raise ValueError(f"direction must be one of {', '.join(DIRECTIONS)}, got {direction!r}")
    if layout not in LAYOUTS:
        raise ValueError(f"layout must be one of {', '.join(LAYOUTS)}, got {layout!r}")
    xy, hd, kap = _path(layout, direction)
    traj = Trajectory(xy, hd, kap, v_max=V_MAX_MPS, a_lat=1.0, a_long=1.0, z_ref=TARGET_Z_REF)
    x0, x1 = _APPROACH_M, _APPROACH_M + _HALL_M  # hall: x0…x1, y −15…15; west door at y = 0
    y0, y1 = -0.5 * _HALL_M, 0.5 * _HALL_M
    xc = 0.5 * (x0 + x1)
    b = PrimitiveBuilder()
    solid = lambda centre, half: b.box(centre, half, 0.0, CONCRETE, category="wall", low_texture=True)  # noqa: E731
    _wall_with_door(b, False, x0, y0, y1, 0.0, CONCRETE)   # west, the door on the approach
    solid((xc, y0, 0.5 * _HALL_H_M), (0.5 * _HALL_M, _WALL_T_M / 2, 0.5 * _HALL_H_M))  # south
    if layout == "corner":
        _wall_with_door(b, True, y1, x0, x1, xc, CONCRETE)  # north, the door on the exit
        solid((x1, 0.0, 0.5 * _HALL_H_M), (_WALL_T_M / 2, 0.5 * _HALL_M, 0.5 * _HALL_H_M))  # east
        exit_poles = [(xc - 7.0, y1 + 6.0 + 9.0 * k) for k in range(4)]
    else:
        _wall_with_door(b, False, x1, y0, y1, 0.0, CONCRETE)  # east, the door on the exit
        solid((xc, y1, 0.5 * _HALL_H_M), (0.5 * _HALL_M, _WALL_T_M / 2, 0.5 * _HALL_H_M))  # north
        x_north = x1 + _THROUGH_OUT_M + _THROUGH_R_M  # the north leg's line
        exit_poles = [(x_north + 7.0, _THROUGH_R_M + 4.0 + 8.0 * k) for k in range(4)]
    b.box((xc, 0.0, _HALL_H_M + 0.2), (0.5 * _HALL_M, 0.5 * _HALL_M, 0.2), 0.0, GREY, category="roof",
          low_texture=True)
    for px, py in ((x0 + 4.0, y0 + 4.0), (x1 - 4.0, y0 + 4.0), (x1 - 4.0, y1 - 4.0)):  # pillars away from the path
        b.cylinder(px, py, 0.3, 0.0, _HALL_H_M, GREY, category="pillar", low_texture=True)
    poles = [(5.0 + 9.0 * k, 7.0) for k in range(4)] + exit_poles  # light poles 7 m beside the outdoor legs
    for px, py in poles:
        b.cylinder(px, py, 0.1, 0.0, 6.0, (0.7, 0.7, 0.7, 1.0), category="pole", thin=True)

    def illumination(p: np.ndarray) -> float:
        """1 outside, 0.12 inside the hall; 4 m ramps at the walls (as building-transition's hangar)."""
        depth = min(p[0] - x0, x1 - p[0], p[1] - y0, y1 - p[1])
        return 1.0 - 0.88 * float(np.clip((depth + 1.0) / 4.0, 0.0, 1.0))

    return Mission(course_name(layout, direction), D_SAFE_M, 0.0, traj, b.build(), illumination=illumination,
                   ground_rgba=(0.42, 0.42, 0.42, 1.0),
                   summary={"path_m": traj.length_m, "hall_m": (_HALL_M, _HALL_M, _HALL_H_M), "door_m": _DOOR_W_M,
                            "target_speed_max_kmh": 3.6 * traj.v_max_reached})


def course_world(direction: str, seed: int, render: bool, config: Any, layout: str = LAYOUTS[0],
                 render_rgb: bool = False):
    """The course's :class:`nova.sim.world.World` with the stack's camera and extrinsics (rendered mode: RGB only
    with ``render_rgb``)."""
    from nova.sim.world import World

    return World(course_mission(direction, layout), seed, render, config.camera, config.extrinsics,
                 render_rgb=render_rgb)
