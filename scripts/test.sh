#!/usr/bin/env bash
# Builds mimu with AddressSanitizer and UndefinedBehaviorSanitizer and runs
# every test (README "Set-up": the test command).
set -euo pipefail
cd "$(dirname "$0")/.."
cmake -S . -B build-test -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DMIMU_SANITIZE=ON
cmake --build build-test -j2
ctest --test-dir build-test --output-on-failure -j2
