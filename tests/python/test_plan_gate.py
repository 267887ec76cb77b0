"""The plan gate (control.nmpc.plan_gate_m, issue 24): only the obstacle points that the reference or the current
straight-line motion passes within cbf_radius + the gate get CBF rows."""

import numpy as np
import pytest

from nova._core import geometry as g
from nova.config import NovaConfig
from nova.control import ControlInput, NmpcController


def controller(gate):
    cfg = NovaConfig(control={"nmpc": {"plan_gate_m": gate}})
    return NmpcController(cfg, d_safe_m=6.0, vertical_offset_m=0.0)


def tick(c, points, velocities=None):
    # Following 6 m behind the target along −x of T, at rest relative to it; the static world streams by at
    # w = (−15, 0, 0) in T (the drone flies at 15 m/s over the ground).
    p = np.array([-6.0, 0.0, 0.0])
    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    vel = np.tile([-15.0, 0.0, 0.0], (len(pts), 1)) if velocities is None else np.asarray(velocities, dtype=float)
    return c.command(ControlInput(0.0, p, np.zeros(3), g.yaw_quat(0.0), np.zeros(3), obstacles_T=pts,
                                  obstacle_velocities_T=vel, t_last_update=0.0))


def test_points_the_path_clears_are_left_out_and_points_on_it_kept():
    c = controller(0.5)
    # Static points 20 m ahead of the drone: one 3 m aside (cleared), one 0.4 m aside (on the path), one far above.
    tick(c, [[14.0, 3.0, 0.0], [14.0, 0.4, 0.0], [14.0, 0.0, 6.0]])
    assert c.gated_points == 2
    # A point that moves with the target (w = 0 in T) 3 m ahead of the drone stays 3 m away: left out.
    tick(c, [[-3.0, 0.0, 0.0]], velocities=[[0.0, 0.0, 0.0]])
    assert c.gated_points == 1
    # Behind the drone and moving away: left out; beside the drone within the radius + gate: kept.
    tick(c, [[-9.0, 0.0, 0.0], [-6.0, 1.2, 0.0]])
    assert c.gated_points == 1


def test_a_gap_between_nodes_is_not_a_hole_in_the_gate():
    c = controller(0.5)
    # At 15 m/s the relative path moves 3 m between nodes (0.2 s): a point midway between two nodes, on the
    # path, must be kept (the segments are tested, not the nodes alone).
    tick(c, [[-6.0 + 1.5 + 3.0 * 3, 0.3, 0.0]])
    assert c.gated_points == 0


def test_without_a_gate_every_point_gets_rows():
    c = controller(None)
    tick(c, [[14.0, 3.0, 0.0], [14.0, 0.4, 0.0]])
    assert c.gated_points == 0


def test_the_gate_is_validated():
    with pytest.raises(ValueError, match="plan_gate_m"):
        NovaConfig(control={"nmpc": {"plan_gate_m": -1.0}})
