"""`nova paper table1` (issue 20): the paper's numbers as data, the per-column summary over seeds, and the command
on a shortened configuration (one seed, 2 simulated seconds, fast mode)."""

import json
import re

import pytest

from nova.cli import main
from nova.paper.data import TABLE_I, TABLE_I_COLUMNS, TABLE_II
from nova.paper.table1 import MISSIONS, table1_json, table1_markdown
from nova.sim.metrics import METRIC_FIELDS

PAPER_NAMES = {"Urban Maze": "urban-maze", "Forest Trail": "forest-trail",
               "Building Transition": "building-transition", "Elevated Tracking": "elevated-tracking"}


def _paper_md(repo_root):
    path = repo_root.parent / "shared" / "PAPER.md"
    if not path.is_file():
        pytest.skip(f"{path} (the transcription of the paper) is not beside this checkout")
    return path.read_text()


def test_table_i_is_the_papers(repo_root):
    rows = {}
    for line in _paper_md(repo_root).splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if cells[0] in PAPER_NAMES:
            rows[PAPER_NAMES[cells[0]]] = [float(c) for c in cells[1:]]
    assert set(rows) == set(TABLE_I)
    for mission, values in rows.items():
        assert [TABLE_I[mission][c.key] for c in TABLE_I_COLUMNS] == values


def test_table_ii_is_the_papers(repo_root):
    text = _paper_md(repo_root).split("## Table II")[1].split("##")[0]
    rows = [[c.strip() for c in line.strip().strip("|").split("|")] for line in text.splitlines()
            if re.match(r"^\| \d ", line)]
    assert [(int(r[0]), r[1], [float(v) for v in r[2:]]) for r in rows] == \
        [(trial, direction, list(values.values())) for trial, direction, values in TABLE_II]


def test_every_column_reads_a_metrics_field():
    assert all(c.field in METRIC_FIELDS for c in TABLE_I_COLUMNS)
    assert all(set(row) == {c.key for c in TABLE_I_COLUMNS} for row in TABLE_I.values())


def _metrics(**over):
    m = {k: 1.0 for k in METRIC_FIELDS}
    m.update(collisions=0, d_safe_m=6.0, target_detection_rate=0.99, distance_m_min=6.1, distance_m_mean=8.5,
             pitch_deg_max=10.0)
    m.update(over)
    return m


def test_median_and_range_over_seeds_beside_the_paper():
    runs = {"urban-maze": {0: _metrics(speed_kmh_max=10.0), 1: _metrics(speed_kmh_max=12.0),
                           2: _metrics(speed_kmh_max=20.0, distance_m_min=5.5, collisions=1)}}
    data = table1_json(runs, "cmd")
    cell = data["missions"]["urban-maze"]["nova"]["speed_kmh_max"]
    assert (cell["median"], cell["min"], cell["max"], cell["values"]) == (12.0, 10.0, 20.0, [10.0, 12.0, 20.0])
    assert data["missions"]["urban-maze"]["nova"]["detection_pct"]["median"] == pytest.approx(99.0)
    g = data["goals"]["urban-maze"]
    assert g["collision-free"] == {"met": 2, "runs": 3, "worst": 1.0}
    assert g["distance min ≥ d_safe 6 m"] == {"met": 2, "runs": 3, "worst": 5.5}
    text = table1_markdown(data)
    nova_row, paper_row = text.splitlines()[2:4]
    assert "| 12.0 (10.0–20.0) |" in nova_row and "NOVA, median (range) of 3 seeds" in nova_row
    assert paper_row.endswith("| 5.7 | 14.0 | 10.2 | 32.4 | 2.3 | 15.0 | 8.2 | 6.2 | 6.0 | 98.6 |")


def test_an_unmeasured_value_is_left_out_of_the_median():
    runs = {"forest-trail": {0: _metrics(pitch_deg_mean=float("nan")), 1: _metrics(pitch_deg_mean=4.0)}}
    data = table1_json(runs, "cmd")
    assert data["missions"]["forest-trail"]["nova"]["pitch_deg_mean"]["values"] == [None, 4.0]
    assert data["missions"]["forest-trail"]["nova"]["pitch_deg_mean"]["median"] == 4.0
    assert "| 4.0 [1 n/a] |" in table1_markdown(data)


@pytest.mark.parametrize("argv, message", [
    (["--seeds", "zero"], "--seeds takes integers"),
    (["--seeds", "3-1"], "is empty"),
    (["--duration", "0"], "--duration must be > 0"),
    (["--missions", "moon-base"], "unknown mission(s) moon-base"),
    (["--plots"], "give --out"),
])
def test_bad_arguments_exit_2_with_a_message(argv, message, capsys):
    assert main(["paper", "table1", "--fast", *argv]) == 2
    assert message in capsys.readouterr().err


@pytest.fixture(scope="module")
def short_table(tmp_path_factory):
    """The four missions, seed 0, 2 s each, fast mode, written to --out (table1.json, table1.md, the runs)."""
    out = tmp_path_factory.mktemp("table1")
    assert main(["paper", "table1", "--seeds", "0", "--fast", "--duration", "2", "--out", str(out), "--plots",
                 "--no-progress"]) == 0
    return out


def test_the_short_table_has_the_papers_columns_and_numbers(short_table):
    data = json.loads((short_table / "table1.json").read_text())
    assert [c["key"] for c in data["columns"]] == [c.key for c in TABLE_I_COLUMNS]
    assert list(data["missions"]) == list(MISSIONS)
    text = (short_table / "table1.md").read_text()
    lines = text.splitlines()
    assert lines[0] == "| mission | source | " + " | ".join(c.header for c in TABLE_I_COLUMNS) + " |"
    for i, mission in enumerate(MISSIONS):
        nova_row, paper_row = lines[2 + 2 * i], lines[3 + 2 * i]
        assert nova_row.startswith(f"| {mission} | NOVA, 1 seed |")
        assert paper_row == "|  | paper, one real flight | " + " | ".join(
            f"{TABLE_I[mission][c.key]:.1f}" for c in TABLE_I_COLUMNS) + " |"
        assert data["missions"][mission]["paper"] == TABLE_I[mission]
    assert (short_table / "table1.png").stat().st_size > 10_000
    assert (short_table / "s0" / "urban-maze" / "paths.png").is_file()


def test_the_short_table_is_the_runs_metrics(short_table):
    data = json.loads((short_table / "table1.json").read_text())
    for mission in MISSIONS:
        m = json.loads((short_table / "s0" / mission / "metrics.json").read_text())
        assert m["sim_seconds"] == pytest.approx(2.0)
        for c in TABLE_I_COLUMNS:
            v = m[c.field] * c.scale
            assert data["missions"][mission]["nova"][c.key]["values"] == [v if v == v else None]
        # the paper's effort includes gravity: about g whatever the manoeuvre
        assert 8.0 < data["missions"][mission]["nova"]["effort_mps2_mean"]["median"] < 12.0


def test_the_table_is_deterministic_per_seed(short_table, capsys):
    assert main(["paper", "table1", "--seeds", "0", "--fast", "--duration", "2", "--missions", "urban-maze",
                 "--json", "--no-progress"]) == 0
    again = json.loads(capsys.readouterr().out)
    first = json.loads((short_table / "table1.json").read_text())
    assert again["missions"]["urban-maze"] == first["missions"]["urban-maze"]
    assert again["command"] == "nova paper table1 --seeds 0 --fast --duration 2 --missions urban-maze"


def test_a_goal_a_run_did_not_measure_is_not_met_and_has_no_worst():
    runs = {"urban-maze": {0: _metrics(distance_m_min=float("nan")), 1: _metrics()}}
    data = table1_json(runs, "cmd")
    assert data["goals"]["urban-maze"]["distance min ≥ d_safe 6 m"] == {"met": 1, "runs": 2, "worst": None}
    assert "distance min ≥ d_safe 6 m: 1/2 (worst n/a)" in table1_markdown(data)
    json.dumps(data, allow_nan=False)  # strict JSON: no NaN anywhere
