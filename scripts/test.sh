#!/usr/bin/env bash
# Installs dependencies, builds, and runs the test suite with CTest: everything but the long suite (label `long`,
# the longest learning checks in tests/long_tests.cmake; run them with `ctest --test-dir build -L long -j 2`, or
# everything with MSOL_LONG=1 here).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
if [ -n "${MSOL_LONG:-}" ]; then
  exec ctest --test-dir "${BUILD_DIR:-build}" --output-on-failure -j 2 --timeout 900
fi
ctest --test-dir "${BUILD_DIR:-build}" --output-on-failure -j 2 --timeout 900 -LE long
