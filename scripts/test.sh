#!/usr/bin/env bash
# Builds mimu with AddressSanitizer and UndefinedBehaviorSanitizer and runs
# every test (README "Set-up": the test command). MIMU_FIRMWARE=ON makes the
# node firmware test (QEMU) required: a missing cross toolchain fails the
# configure step instead of skipping the test.
set -euo pipefail
cd "$(dirname "$0")/.."
cmake -S . -B build-test -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DMIMU_SANITIZE=ON -DMIMU_FIRMWARE=ON
cmake --build build-test -j2
ctest --test-dir build-test --output-on-failure -j2
