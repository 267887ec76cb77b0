"""Regenerate the typed stubs of nova._core into python/nova/_core/ (run after changing bindings/).

    python scripts/gen_stubs.py            # write the stubs
    python scripts/gen_stubs.py --out DIR  # write them under DIR/nova/_core instead (the stub test does this)
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def generate(out_root: Path) -> Path:
    """Write stubs for nova._core under out_root/nova/_core and return that folder."""
    with tempfile.TemporaryDirectory() as tmp:
        subprocess.run(
            [sys.executable, "-m", "pybind11_stubgen", "nova._core", "-o", tmp, "--numpy-array-use-type-var"],
            check=True,
            cwd=tmp,  # import the installed nova, not the source tree
            stdout=subprocess.DEVNULL,
        )
        dst = out_root / "nova" / "_core"
        if dst.exists():
            shutil.rmtree(dst)
        shutil.copytree(Path(tmp) / "nova" / "_core", dst)
    return dst


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=ROOT / "python")
    args = parser.parse_args()
    print(generate(args.out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
