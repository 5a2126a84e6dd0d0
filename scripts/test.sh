#!/usr/bin/env bash
# Runs every test: rebuilds (incrementally), then the C++ suite with ctest and the Python suite with pytest,
# each on 2 cores. Exit status is non-zero if anything fails or if either suite ran no test.
set -euo pipefail
cd "$(dirname "$0")/.."
jobs="${PRIMCTL_TEST_JOBS:-2}"
bash scripts/build.sh
echo "== ctest (C++ core)"
ctest --test-dir build/editable --output-on-failure -j "$jobs" --no-tests=error
echo "== pytest (Python package, bindings, command line)"
.venv/bin/python -m pytest -n "$jobs" -q tests/py
