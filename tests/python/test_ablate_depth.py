"""`nova ablate depth` (issue 20; docs/paper.md, "Ablation: target depth"): the command on a shortened configuration
(one seed, 41 poses), the measured ordering of the estimators on the scripted occlusion, bad arguments."""

import json

import numpy as np
import pytest

from nova.cli import main
from nova.paper.ablate_depth import CLOSED_COLUMNS, COLUMNS, ESTIMATORS, OFF_M, sweep, summarise

FRAMES = 41


@pytest.fixture(scope="module")
def short_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("ablate_depth")
    assert main(["ablate", "depth", "--seeds", "0", "--frames", str(FRAMES), "--out", str(out)]) == 0
    return out


def test_table_columns_and_outputs(short_run):
    md = (short_run / "ablate_depth.md").read_text()
    header = md.splitlines()[0]
    assert [c.strip() for c in header.strip("|").split("|")] == list(COLUMNS)
    data = json.loads((short_run / "ablate_depth.json").read_text())
    assert [(r["occluder"], r["estimator"]) for r in data["rows"]] == \
        [(o, e) for o in ("none", "pole", "box") for e in ESTIMATORS]
    for r in data["rows"]:
        assert set(r) >= {"frames", "no_depth", "abs_error_m_mean", "abs_error_m_max", "frames_off",
                          "frames_off_vs_clear", "occluded_max"}
        assert 0 < r["frames"] <= FRAMES and r["frames_off"] + r["no_depth"] <= r["frames"]
    assert (short_run / "ablate_depth.png").stat().st_size > 10_000
    assert data["command"] == f"nova ablate depth --seeds 0 --frames {FRAMES}"


def test_json_on_stdout(capsys):
    assert main(["ablate", "depth", "--seeds", "0", "--frames", "5", "--occluders", "pole", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert [r["estimator"] for r in data["rows"]] == list(ESTIMATORS)
    assert len(data["series"]["pole"]["0"]["t_s"]) == 5


def test_closed_loop_table_on_a_short_flight(capsys):
    """Each estimator in the pipeline for 3 simulated seconds (before the first gantry): the second table's columns."""
    assert main(["ablate", "depth", "--seeds", "0", "--frames", "3", "--occluders", "none", "--closed-loop",
                 "--duration", "3"]) == 0
    text = capsys.readouterr().out
    header = [ln for ln in text.splitlines() if ln.startswith("| estimator | seed")]
    assert len(header) == 1 and [c.strip() for c in header[0].strip("|").split("|")] == list(CLOSED_COLUMNS)
    rows = [ln.split("|")[1].strip() for ln in text.split(header[0])[1].splitlines() if ln.startswith("| ")]
    assert rows == list(ESTIMATORS)


@pytest.fixture(scope="module")
def pole():
    return sweep("pole", 0, FRAMES)


@pytest.fixture(scope="module")
def clear():
    return sweep("none", 0, FRAMES)


def test_unoccluded_the_histogram_holds_and_the_centre_and_mean_do_not(clear):
    """In clear view the box holds the rider (≈ 0.6 m behind the ATV's rear) and background: the centre pixel and
    the box mean read > 0.5 m behind the target's surface on most frames (measured 23 and 36 of 40), the histogram
    mode on none (|error| ≤ 0.20 m)."""
    c, m, h = (summarise([clear], e) for e in ESTIMATORS)
    assert h["frames_off"] == 0 and h["abs_error_m_max"] < 0.35
    assert c["frames_off"] >= 0.4 * c["frames"] and m["frames_off"] >= 0.6 * m["frames"]


def test_under_the_pole_the_histogram_flips_to_the_occluder_for_longer_than_the_centre_pixel(pole):
    """The paper's claim does not hold here (docs/paper.md): once the near pole's pixels outnumber the target's
    modal bin, the histogram mode reads the pole, on more frames than the centre pixel is on the pole (measured 13
    vs 4 of 40). Below 10 % occlusion it holds; when it fails it reads the pole (≈ 3 m nearer), not a blend."""
    h, c = summarise([pole], "histogram"), summarise([pole], "centre")
    assert h["frames_off_vs_clear"] >= 2 * c["frames_off_vs_clear"] + 2
    truth = np.array(pole["truth_m"], float)
    occl = np.array(pole["occluded"])
    ok = np.array([b is not None for b in pole["box"]])
    d = np.array([np.nan if v is None else v for v in pole["depth_m"]["histogram"]])
    err = d - truth
    assert np.all(np.abs(err[ok & (occl < 0.10)]) <= OFF_M)
    off = ok & (np.abs(err) > OFF_M)
    assert off.sum() == h["frames_off"] > 0
    assert np.all(err[off] < -2.5) and np.all(occl[off] >= 0.10)


@pytest.mark.parametrize("argv", [["--seeds", "3-1"], ["--seeds", "x"], ["--occluders", "wall"], ["--occluders", ""],
                                  ["--frames", "2"], ["--box", "amodal"], ["--frames", "many"],
                                  ["--duration", "5"], ["--closed-loop", "--duration", "0"]])
def test_bad_arguments_exit_2(argv, capsys):
    with pytest.raises(SystemExit) as e:
        raise SystemExit(main(["ablate", "depth"] + argv))
    assert e.value.code == 2
    assert capsys.readouterr().err
