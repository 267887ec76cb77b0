"""Issue 24: the whole stack (fast-mode simulator, perception, UKF, NMPC with its CBFs) flies a straight forest
trail at speed past one obstacle placed where the forest's margins are thinnest (``nova.sim.trials``), and keeps
the distance the CBF promises: the drone's centre ``control.nmpc.cbf_radius_m`` from the obstacle's surface.
"""

from __future__ import annotations

import pytest

from nova.config import NovaConfig
from nova.sim.trials import branch_across, fly_past, trail_world, tree_beside

CBF_RADIUS_M = NovaConfig().control.nmpc.cbf_radius_m


@pytest.mark.parametrize("seed", [0, 1])
def test_a_tree_beside_the_trail_at_60_kmh_keeps_the_cbf_radius(seed):
    # The trunk's surface 1.5 m from the trail's centre line: the drone's tracking error and the NMPC's corner
    # cutting are what could bring it inside the radius.
    tr = fly_past(trail_world(17.0, 0.0, tree_beside(1.5)), seed)
    assert tr.speed_abreast_mps * 3.6 >= 57.0, f"passed the tree at {tr.speed_abreast_mps * 3.6:.1f} km/h, not ≈ 60"
    assert tr.result.metrics["collisions"] == 0
    # Where gusts push the drone toward the trunk the soft CBF holds it at the radius (seed 1: 1.03 m, seed 0 stays
    # on the trail: 1.48 m). It is enforced at the plan's 0.2 s nodes on re-measured points, so the realised
    # distance can sit a few cm either side of the radius on another machine's rounding; the test allows 0.1 m
    # below it, so a pass at the radius is not decided by rounding.
    assert tr.centre_distance_m >= CBF_RADIUS_M - 0.1, f"centre {tr.centre_distance_m:.2f} m from the trunk"


# Issue 24, open: the TTC selector keeps only points inside the seed's corridor, a Q_x × Q_y = 0.4 × 0.2 m tube
# around the optical axis, and the camera looks down at the target 8 m ahead, so at 2–9 m a branch at the drone's
# height lies outside it (docs/simulation.md, "One obstacle at a time"). Until the selection follows the drone's
# path, this test records the failure (strict: it must fail; `python -m nova.sim.trials branch --out DIR` explains).
# The opt-in plan corridor + plan gate (docs/simulation.md, "Plan corridor and plan gate") avoids it on 3 of seeds
# 0-4 (not on 2: 0.39 m; 3: a collision), so the default stays the seed's and this test stays an xfail.
@pytest.mark.xfail(strict=True, reason="issue 24: the optical-axis corridor misses a branch at the drone's height")
@pytest.mark.parametrize("seed", [0, 1])
def test_a_branch_over_the_trail_at_the_drones_height_is_avoided(seed):
    # The target is 2.75 m tall; the drone flies 2.5 m above its reference (1.375 m), and its field-of-view climb
    # lifts it to 4.5–4.6 m on this trail. A 0.14 m branch from a trunk 4 m to the left reaches 0.5 m past the
    # trail's centre line at 4.5 m.
    tr = fly_past(trail_world(15.0, 2.5, branch_across(4.5)), seed)
    assert tr.speed_abreast_mps * 3.6 >= 45.0, f"passed the branch at {tr.speed_abreast_mps * 3.6:.1f} km/h"
    assert tr.result.metrics["collisions"] == 0
    assert tr.centre_distance_m >= CBF_RADIUS_M, f"centre {tr.centre_distance_m:.2f} m from the branch"


@pytest.mark.parametrize("args", [["tree", "--seed", "-1"], ["branch", "--speed-kmh", "0"], ["tree", "--k", "-3"],
                                  ["tree", "--q", "0"], ["rock"], ["corner", "--gap", "6"], ["corner", "--gap", "0"],
                                  ["tree", "--set", "control.nmpc.cbf_form=square"], ["tree", "--set", "novalue"]])
def test_the_trials_command_rejects_bad_arguments(args, capsys):
    from nova.sim.trials import main

    with pytest.raises(SystemExit) as e:
        main(args)
    assert e.value.code == 2
    assert "error:" in capsys.readouterr().err


def test_points_trace_lists_the_ticks_with_points_and_their_height_above_the_ground():
    """`python -m nova.sim.trials ... --points`: one line per control tick whose NMPC got points."""
    import numpy as np

    from nova.sim.trials import points_trace

    tick = {"t": 12.0, "nmpc": {"obstacles_T": np.array([[-4.37, 0.15, -0.67]]), "max_slack": 169.0,
                                "ground_z_T": -1.19}}
    empty = {"t": 12.02, "nmpc": {"obstacles_T": np.zeros((0, 3)), "max_slack": 0.0, "ground_z_T": -1.19}}
    none = {"t": 12.04, "nmpc": None}
    unknown = {"t": 12.06, "nmpc": {"obstacles_T": [[1.0, 2.0, 3.0], [0.0, 0.0, 0.5]], "max_slack": 1.5,
                                    "ground_z_T": None}}
    lines = points_trace([tick, empty, none, unknown])
    assert len(lines) == 2
    assert lines[0].startswith("t  12.00 s  points  1  max slack   169.00")
    assert "(-4.37, 0.15, -0.67) up 0.52" in lines[0]
    assert "points  2" in lines[1] and lines[1].count("up –") == 2
