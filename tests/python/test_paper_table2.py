"""`nova paper table2` (issue 20): the indoor–outdoor course and the trials beside the paper's Table II."""

import json

import numpy as np
import pytest

from nova.cli import main
from nova.config import NovaConfig
from nova.paper.course import LAYOUTS, course_name, course_world
from nova.paper.data import TABLE_II, TABLE_II_COLUMNS
from nova.paper.table2 import table2_json, table2_markdown
from nova.sim.metrics import METRIC_FIELDS


@pytest.fixture(scope="module", params=LAYOUTS)
def worlds(request):
    return {d: course_world(d, 0, False, NovaConfig(), layout=request.param) for d in ("forward", "reverse")}


def test_reverse_is_the_forward_path_the_other_way(worlds):
    f, r = (worlds[d].mission.trajectory for d in ("forward", "reverse"))
    assert np.allclose(r.xy, f.xy[::-1])
    assert np.allclose(np.cos(r.heading), -np.cos(f.heading[::-1]), atol=1e-9)
    assert worlds["forward"].d_safe_m == worlds["reverse"].d_safe_m == 8.0


def test_course_names():
    assert course_name("through", "forward") == "indoor-outdoor-forward"
    assert course_name("corner", "reverse") == "indoor-outdoor-corner-reverse"
    with pytest.raises(ValueError, match="layout must be one of through, corner"):
        course_world("forward", 0, False, NovaConfig(), layout="spiral")


def test_the_course_goes_indoors_and_out(worlds):
    w = worlds["forward"]
    xy = w.mission.trajectory.xy
    light = np.array([w.illumination(np.array([x, y, 1.4])) for x, y in xy[::8]])
    assert light[0] == 1.0 and light[-1] == 1.0 and light.min() == pytest.approx(0.12)
    # the hall's roof is over the middle of the path and nowhere near its ends
    clear_up = [w.clearance(np.array([x, y, 7.0])) for x, y in xy[::8]]
    assert min(clear_up) < 1.5 and clear_up[0] > 5.0 and clear_up[-1] > 5.0


def test_the_path_and_the_launch_point_are_clear(worlds):
    for w in worlds.values():
        assert min(w.clearance(np.array([x, y, 1.4])) for x, y in w.mission.trajectory.xy[::4]) > 4.0
        assert w.clearance(w.drone_start()[0]) > 4.0


def _metrics(**over):
    m = {k: 1.0 for k in METRIC_FIELDS}
    m.update(collisions=0, target_detection_rate=0.99, distance_m_min=8.7, rel_speed_mps_mean=0.15,
             rel_speed_mps_max=0.6)
    m.update(over)
    return m


def test_each_trial_sits_beside_the_papers_trial_of_its_direction():
    trials = [{"trial": 1, "direction": "forward", "seed": 0, "metrics": _metrics()},
              {"trial": 2, "direction": "reverse", "seed": 0, "metrics": _metrics(distance_m_min=8.5)},
              {"trial": 3, "direction": "reverse", "seed": 1, "metrics": _metrics()},
              {"trial": 4, "direction": "reverse", "seed": 2, "metrics": _metrics()}]
    data = table2_json(trials, "cmd")
    assert [r["paper_trial"] for r in data["trials"]] == [1, 3, 4, None]
    assert data["trials"][1]["paper"] == TABLE_II[2][2]
    assert data["trials"][0]["goals"] == {"relative velocity mean ≤ 0.2 m/s": True,
                                          "relative velocity max ≤ 0.5 m/s": False, "distance min ≥ 8.6 m": True}
    assert data["trials"][1]["goals"]["distance min ≥ 8.6 m"] is False
    lines = table2_markdown(data).splitlines()
    assert lines[2] == "| 1 | forward | NOVA, seed 0 | 1.0 | 8.70 | 0.15 | 0.60 |"
    assert lines[3] == "|  |  | paper, trial 1 | 9.9 | 8.9 | 0.1 | 0.5 |"
    assert lines[9] == "|  |  | paper (no such trial) | — | — | — | — |"


def test_bad_seeds_exit_2(capsys):
    assert main(["paper", "table2", "--seeds", "1-0"]) == 2
    assert "is empty" in capsys.readouterr().err


def test_the_short_course_table(tmp_path, capsys):
    """One seed, 3 simulated seconds per trial, fast mode: forward then reverse, beside the paper's trials 1 and 3."""
    assert main(["paper", "table2", "--seeds", "0", "--fast", "--duration", "3", "--json", "--out", str(tmp_path),
                 "--plots", "--no-progress"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert [c["key"] for c in data["columns"]] == [c.key for c in TABLE_II_COLUMNS]
    assert [(r["trial"], r["direction"], r["paper_trial"]) for r in data["trials"]] == [(1, "forward", 1),
                                                                                          (2, "reverse", 3)]
    for r, paper in zip(data["trials"], (TABLE_II[0][2], TABLE_II[2][2])):
        assert r["paper"] == paper
        m = json.loads((tmp_path / "s0" / f"indoor-outdoor-{r['direction']}" / "metrics.json").read_text())
        assert r["nova"]["rel_speed_mps_max"] == m["rel_speed_mps_max"]
    text = (tmp_path / "table2.md").read_text()
    assert text.splitlines()[0] == "| trial | direction | source | " + " | ".join(
        c.header for c in TABLE_II_COLUMNS) + " |"
    assert "|  |  | paper, trial 3 | 9.1 | 8.9 | 0.1 | 0.5 |" in text
    assert (tmp_path / "table2.png").stat().st_size > 10_000


def test_an_unmeasured_trial_value_is_null_and_printed_as_a_dash():
    trials = [{"trial": 1, "direction": "forward", "seed": 0, "metrics": _metrics(rel_speed_mps_max=float("nan"))}]
    data = table2_json(trials, "cmd")
    assert data["trials"][0]["nova"]["rel_speed_mps_max"] is None
    json.dumps(data, allow_nan=False)
    assert table2_markdown(data).splitlines()[2] == "| 1 | forward | NOVA, seed 0 | 1.0 | 8.70 | 0.15 | – |"
