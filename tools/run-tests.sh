#!/usr/bin/env bash
# Every test: the pytest suites against the installed package, then the C++ tests under ctest.
set -euo pipefail
cd "$(dirname "$0")/.."
python3 -m pytest -q
cmake -S . -B build/ctest -G Ninja -DCMAKE_BUILD_TYPE=Release -DSMARTBEAM_BUILD_TESTS=ON >/dev/null
cmake --build build/ctest -j 2
ctest --test-dir build/ctest --output-on-failure
