"""The committed typed stubs of nova._core are what pybind11-stubgen generates from the built module."""

import importlib.util
import subprocess
import sys

import pytest


@pytest.mark.skipif(importlib.util.find_spec("pybind11_stubgen") is None, reason="pybind11-stubgen not installed")
def test_stubs_match_the_built_module(repo_root, tmp_path):
    subprocess.run([sys.executable, str(repo_root / "scripts" / "gen_stubs.py"), "--out", str(tmp_path)], check=True)
    committed = repo_root / "python" / "nova" / "_core"
    generated = tmp_path / "nova" / "_core"
    names = sorted(p.name for p in generated.glob("*.pyi"))
    assert names == sorted(p.name for p in committed.glob("*.pyi")), "stub files differ: run scripts/gen_stubs.py"
    for name in names:
        assert (generated / name).read_text() == (committed / name).read_text(), (
            f"{name} is stale: run `python scripts/gen_stubs.py` after changing bindings/"
        )
