#!/usr/bin/env bash
# Builds (incrementally) the C++ core, its tests, the benchmarks and the Python extension into build/editable, and installs
# the package into .venv in editable mode. ctest runs from the same build tree.
set -euo pipefail
cd "$(dirname "$0")/.."
.venv/bin/python -m pip install -q --no-build-isolation --no-deps -e . \
  -Cbuild-dir=build/editable -Ccmake.define.PRIMCTL_BUILD_TESTS=ON \
  -Ccmake.define.PRIMCTL_BUILD_BENCHMARKS=ON
