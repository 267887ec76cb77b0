"""`nova bench nmpc --json` prints the issue's keys, and the K = 16 case of the geometry memory (issue 23)."""

import json

import pytest

from nova.cli import main


def test_bench_json_has_exactly_the_issue_keys(capsys):
    pytest.importorskip("casadi")
    assert main(["bench", "nmpc", "--json", "--steps", "40", "--ipopt-samples", "1"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) == {"rti_k0_median_us", "rti_k10_median_us", "rti_k10_p99_us", "ipopt_median_us",
                        "solution_gap", "python_overhead_us",
                        "rti_k16_median_us", "rti_k16_p99_us", "rti_k10_capacity16_median_us"}
    assert min(out["rti_k16_median_us"], out["rti_k10_capacity16_median_us"]) > 0
    assert out["rti_k10_median_us"] > 0 and out["ipopt_median_us"] > out["rti_k10_median_us"]
    assert out["solution_gap"] < 1e-3


def test_bench_rejects_bad_arguments(capsys):
    assert main(["bench", "nmpc", "--steps", "3"]) == 2
    assert "--steps must be >= 20" in capsys.readouterr().err
