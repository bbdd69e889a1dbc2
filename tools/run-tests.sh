#!/usr/bin/env bash
# Every test, in the environment tools/setup.sh made (SMARTBEAM_VENV, default <checkout>/.venv): the layers, mypy,
# the pytest suites against the installed package on two workers, then the C++ tests under ctest (with that
# environment's cmake, ninja and Python).
set -euo pipefail
cd "$(dirname "$0")/.."
venv=${SMARTBEAM_VENV:-$(pwd)/.venv}
if [ -x "$venv/bin/python" ]; then
  export VIRTUAL_ENV="$venv" PATH="$venv/bin:$PATH"
  py="$venv/bin/python"
else
  echo "run-tests: no environment at $venv (bash tools/setup.sh makes it); using python3 from PATH" >&2
  py=$(command -v python3)
fi
# The layers of the package (pyproject.toml [tool.importlinter]): dependencies point down only, no cycles.
"$(dirname "$py")/lint-imports" --no-cache
# Static types of the package at mypy's default strictness ([tool.mypy] in pyproject.toml).
"$py" -m mypy
# Both cores (pytest-xdist); the expensive shared fixtures are built once per run (tests/conftest.py); the tests
# of the one study run, and each file with expensive module fixtures, go to one worker whole (their xdist_group),
# so that nothing is computed twice and no worker waits for the other's fixture.
"$py" -m pytest -q -n 2 --dist loadgroup
cmake -S . -B build/ctest -G Ninja -DCMAKE_BUILD_TYPE=Release -DSMARTBEAM_BUILD_TESTS=ON "-DPython3_EXECUTABLE=$py" >/dev/null
cmake --build build/ctest -j 2
ctest --test-dir build/ctest --output-on-failure
