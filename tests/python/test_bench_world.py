"""`nova bench world` reports per-mission frame costs (fast mode here; rendering is covered by the world tests)."""

import json

import pytest

from nova.cli import main

pytest.importorskip("mujoco")


def test_bench_world_json_lists_every_mission(capsys):
    from nova.sim.world import SCENARIOS

    assert main(["bench", "world", "--frames", "2", "--no-render", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert sorted(out) == sorted(SCENARIOS)
    for row in out.values():
        assert row["fast_ms_median"] > 0 and row["obstacles"] > 0


def test_bench_world_rejects_zero_frames(capsys):
    assert main(["bench", "world", "--frames", "0", "--no-render"]) == 2
    assert "--frames" in capsys.readouterr().err
