"""`nova ablate cbf`: each variant flies the same seeds with its configuration change; the table and its files.

The effect itself (collisions and clearance with and without the CBF rows over whole urban missions) is measured
by the command in docs/paper.md, "Ablation: CBF and goal"; here a shortened run checks the mechanics."""

from __future__ import annotations

import json

import pytest
import yaml

pytest.importorskip("nova._core")

from nova.cli import main  # noqa: E402
from nova.config import NovaConfig  # noqa: E402
from nova.paper.ablate_cbf import VARIANTS, variant_config  # noqa: E402


def test_a_short_ablation_writes_the_table_per_variant(tmp_path, capsys):
    out = tmp_path / "abl"
    assert main(["ablate", "cbf", "--seeds", "0", "--fast", "--duration", "1.5", "--variants", "nova,no-cbf",
                 "--out", str(out), "--workers", "1"]) == 0
    text = (out / "ablate_cbf.md").read_text()
    assert text in capsys.readouterr().out
    assert "| variant | what | runs | collisions (sum) | collision-free runs (Wilson 95 %) |" in text
    rows = json.loads((out / "ablate_cbf.json").read_text())["rows"]
    assert [r["variant"] for r in rows] == ["nova", "no-cbf"] and all(r["runs"] == 1 for r in rows)
    for name in ("nova", "no-cbf"):
        metrics = json.loads((out / name / "s0" / "urban-maze" / "metrics.json").read_text())
        assert metrics["sim_seconds"] == pytest.approx(1.5)
        run = json.loads((out / name / "s0" / "urban-maze" / "campaign_run.json").read_text())
        assert run["spec"]["config"] == str(out / name / "config.yaml")
    assert NovaConfig.from_yaml(out / "no-cbf" / "config.yaml").control.nmpc.max_obstacles == 0
    assert NovaConfig.from_yaml(out / "nova" / "config.yaml") == NovaConfig()
    # a second call resumes: nothing is flown again, the same table
    assert main(["ablate", "cbf", "--seeds", "0", "--fast", "--duration", "1.5", "--variants", "nova,no-cbf",
                 "--out", str(out), "--workers", "1"]) == 0
    assert "already finished" in capsys.readouterr().err
    assert (out / "ablate_cbf.md").read_text() == text


def test_each_variant_changes_the_base_configuration_it_is_given(tmp_path):
    base = tmp_path / "base.yaml"
    base.write_text(yaml.safe_dump({"pipeline": {"merge_overlap": 0.5}, "control": {"nmpc": {"cbf_lambda": 3.0}}}))
    for name in VARIANTS:
        cfg = NovaConfig.from_yaml(variant_config(name, str(base), tmp_path))
        assert cfg.pipeline.merge_overlap == 0.5 and cfg.control.nmpc.cbf_lambda == 3.0
    assert NovaConfig.from_yaml(tmp_path / "seed-radius" / "config.yaml").control.nmpc.cbf_radius_m == 0.4
    assert NovaConfig.from_yaml(tmp_path / "line-of-sight" / "config.yaml").control.reference.goal == "line_of_sight"


@pytest.mark.parametrize("argv", [["--variants", "no-cbf,wings"], ["--variants", ","], ["--duration", "0"],
                                  ["--seeds", "3-1"], ["--scenario", "moon"]])
def test_bad_arguments_exit_2(argv, tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        raise SystemExit(main(["ablate", "cbf", "--fast", "--out", str(tmp_path / "x")] + argv))
    assert e.value.code == 2
    assert capsys.readouterr().err


def test_a_wrong_base_configuration_is_refused_before_anything_flies(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("control: {nmpc: {cbf_radius: 2}}\n")
    assert main(["ablate", "cbf", "--fast", "--config", str(bad), "--out", str(tmp_path / "x")]) == 2
    assert "cbf_radius" in capsys.readouterr().err
    assert not list((tmp_path / "x").glob("*/s*"))
