#!/usr/bin/env bash
# The whole test suite from a fresh clone: builds and installs NOVA into a virtual environment, then runs the
# C++ unit tests (ctest) and the Python tests (pytest). Exits non-zero when anything fails.
set -euo pipefail
cd "$(dirname "$0")/.."

PYTHON=${PYTHON:-python3}
VENV=${NOVA_VENV:-.venv}
JOBS=${NOVA_JOBS:-$(nproc 2>/dev/null || echo 2)}

bash scripts/system-deps.sh

if [ ! -x "$VENV/bin/python" ]; then
  "$PYTHON" -m venv "$VENV"
fi
VENV=$(cd "$VENV" && pwd)
PY="$VENV/bin/python"
"$PY" -m pip install -q --upgrade pip
echo "== installing NOVA with the test, simulator and campaign (Ray) extras"
"$PY" -m pip install -q ".[test,sim,campaign]"

# The onboard core first, configured without the simulator (it must build and pass alone), then the same tree with
# the simulator's kernels added: the core's objects are reused, only nova_sim and its tests are compiled.
for sim in OFF ON; do
  echo "== C++ unit tests (ctest), NOVA_BUILD_SIM=$sim"
  "$VENV/bin/cmake" -S . -B build/ctest -G Ninja -DCMAKE_MAKE_PROGRAM="$VENV/bin/ninja" -DNOVA_BUILD_TESTS=ON \
    -DNOVA_BUILD_PYTHON=OFF -DNOVA_BUILD_SIM=$sim -DPython_EXECUTABLE="$PY" -DCMAKE_BUILD_TYPE=Release >/dev/null
  "$VENV/bin/cmake" --build build/ctest -j "$JOBS"
  "$VENV/bin/ctest" --test-dir build/ctest --output-on-failure -j "$JOBS"
done

# The same C++ tests once more as "another machine": fused multiply-add contraction and AVX2 lanes (what GCC does by
# default on aarch64, e.g. a Jetson, or with -march=native) round differently; a branch decided by rounding flips
# there (issue 14). Only where this CPU has FMA; the onboard core alone.
if grep -qw fma /proc/cpuinfo 2>/dev/null; then
  echo "== C++ unit tests (ctest), FMA contraction, NOVA_BUILD_SIM=OFF"
  "$VENV/bin/cmake" -S . -B build/ctest-fma -G Ninja -DCMAKE_MAKE_PROGRAM="$VENV/bin/ninja" -DNOVA_BUILD_TESTS=ON \
    -DNOVA_BUILD_PYTHON=OFF -DNOVA_BUILD_SIM=OFF -DPython_EXECUTABLE="$PY" -DCMAKE_BUILD_TYPE=Release \
    -DCMAKE_CXX_FLAGS="-march=haswell -ffp-contract=fast" >/dev/null
  "$VENV/bin/cmake" --build build/ctest-fma -j "$JOBS"
  "$VENV/bin/ctest" --test-dir build/ctest-fma --output-on-failure -j "$JOBS"
fi

echo "== Python tests (pytest)"
# Run from tests/ so that `import nova` resolves to the installed wheel, not the source tree.
(cd tests && MUJOCO_GL=${MUJOCO_GL:-egl} "$PY" -m pytest -q -c ../pyproject.toml --rootdir .. python "$@")

# Nothing of Ray's may outlive the tests (issue 21: the campaign tests start a local Ray and must shut it down). A
# leaked local cluster's raylet and GCS run from this environment's site-packages.
# (A shut-down cluster's processes take a few seconds to exit: allowed 10 s.)
for _ in 1 2 3 4 5 6 7 8 9 10; do
  left=$(pgrep -f "$VENV/lib/python[0-9.]*/site-packages/ray/" || true)
  [ -z "$left" ] && break
  sleep 1
done
if [ -n "$left" ]; then
  echo "Ray processes left running after the tests (issue 21):"
  ps -o pid,args -p "$(echo $left | tr ' ' ',')" || true
  exit 1
fi
echo "== no Ray process left running"
