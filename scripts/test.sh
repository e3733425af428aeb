#!/usr/bin/env bash
# Builds mimu with AddressSanitizer and UndefinedBehaviorSanitizer and runs
# every test (README "Set-up": the test command). MIMU_FIRMWARE=ON makes the
# node firmware test (QEMU) required: a missing cross toolchain fails the
# configure step instead of skipping the test.
#
# The Python module is tested in a second, uninstrumented Release build
# (build-py: library, CLI and module only, no GoogleTest or benchmarks): an
# ASan-built extension cannot be loaded into Debian's uninstrumented python3
# without LD_PRELOADing the sanitizer runtime, which then also reports
# CPython's own allocations. The C++ code the module calls is the code the
# sanitized suite above runs.
set -euo pipefail
cd "$(dirname "$0")/.."
cmake -S . -B build-test -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DMIMU_SANITIZE=ON -DMIMU_FIRMWARE=ON \
  -DMIMU_PYTHON=OFF
cmake --build build-test -j2
ctest --test-dir build-test --output-on-failure -j2

cmake -S . -B build-py -G Ninja -DCMAKE_BUILD_TYPE=Release -DMIMU_PYTHON=ON \
  -DPython3_EXECUTABLE=/usr/bin/python3 -DMIMU_BUILD_TESTS=OFF -DMIMU_BUILD_BENCH=OFF -DMIMU_FIRMWARE=OFF
cmake --build build-py -j2 --target mimu_python mimu_cli
ctest --test-dir build-py --output-on-failure
