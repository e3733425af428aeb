#!/usr/bin/env bash
# Every check and test of mimu (README "Set-up": the test command; .ci/run
# calls it). In order, each stage failing stops the run:
#
# 1. Static checks (seconds): clang-format (scripts/check_format.sh) and
#    clang-tidy (.clang-tidy, warnings as errors) on the header-only filter
#    layer through the translation units that instantiate every filter.
# 2. The AddressSanitizer + UndefinedBehaviorSanitizer build with -Werror:
#    library, CLI, GoogleTest suites, firmware under QEMU (MIMU_FIRMWARE=ON
#    makes a missing cross toolchain a configure error, not a skipped test),
#    libFuzzer runs, the web page in headless Chromium; all under CTest.
#    Then the Python module in an uninstrumented -O1 build (build-py:
#    the module and the layers it links; its tests run the sanitizer build's
#    CLI) and its pytest suite: an ASan-built
#    extension cannot run in Debian's uninstrumented python3 (with the ASan
#    runtime preloaded the suite still ends silently at its first test that
#    raises from C++). The C++ code the module calls is what the suite above
#    runs.
# 3. A ThreadSanitizer build of the threaded layers' suites (CTest label
#    `tsan`: hub, net, security, clock model) and the CLI they start, and
#    their run. MIMU_TEST_TSAN=0 leaves it out (a quicker local run).
#
# The Python and ThreadSanitizer trees compile at nice 19 while stage 2's
# CTests run; their tests follow once both are done.
#
# MIMU_TEST_JOBS sets the parallelism (default 2, the machine's cores);
# MIMU_TEST_CTEST_JOBS that of the sanitizer suite (default one more: most of
# its tests spend their time waiting on a hub, a broker or a browser). The
# ThreadSanitizer suite keeps one test per core: its hubs run 5-15 times
# slower, and its real-time assertions (a client that keeps up loses no
# frame, a crashed plugin is restarted within seconds) then need the cores.
set -euo pipefail
cd "$(dirname "$0")/.."
jobs=${MIMU_TEST_JOBS:-2}
ctest_jobs=${MIMU_TEST_CTEST_JOBS:-$((jobs + 1))}
start=$(date +%s)
stage() { echo "== $1 ($(($(date +%s) - start)) s)"; }
# CTest starts the costliest tests first, by the times of earlier runs; a
# fresh build tree has none, so it gets tests/ctest_costs.txt (the seconds
# the longest tests took in the sanitizer build, in CTest's own format) and
# none of them is left running alone at the end.
seed_costs() {
  mkdir -p "$1/Testing/Temporary"
  [ -f "$1/Testing/Temporary/CTestCostData.txt" ] || cp tests/ctest_costs.txt "$1/Testing/Temporary/CTestCostData.txt"
}

stage "clang-format"
bash scripts/check_format.sh

stage "ASan/UBSan build"
# -Og: GCC's -O1 without the passes that cost compile time for debugging's
# sake. With ASan and UBSan it compiles the heavy sources a third faster
# than -O1 (mimu_calib 96 -> 64 s of CPU, the CLI's first unity source 45 ->
# 29 s, http_session.cpp 31 -> 21 s) and the suite then takes about a fifth
# more CPU (611 s against 519): about 240 s of CPU less in all, on a 2-core
# machine two minutes. NDEBUG as in a release.
cmake -S . -B build-test -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="-Og -g1 -DNDEBUG" -DMIMU_SANITIZE=ON \
  -DMIMU_WERROR=ON -DMIMU_FIRMWARE=ON -DMIMU_PYTHON=OFF
stage "clang-tidy"
tidy=$(command -v clang-tidy-14 || command -v clang-tidy)
"$tidy" -p build-test --quiet --warnings-as-errors='*' --extra-arg=-Wno-unknown-warning-option \
  src/fusion/registry.cpp src/sensor/calibration.cpp src/sensor/calibration_image.cpp
cmake --build build-test -j"$jobs"
# The Python module's and the ThreadSanitizer tree's compiles run while the
# sanitizer suite runs, at the lowest CPU priority (nice 19: about 1.5 % of
# a core while a test wants it): many of the suite's tests wait on a hub, a
# broker, a simulated sweep or the browser in real time, and the compiles
# fill those idle moments instead of following the suite.
background_builds() {
  # Only the module and the layers it links are compiled again; its tests
  # run the sanitizer build's CLI. At -O1: a quarter less compile time than
  # Release's -O3 (122 s of CPU against 164) and the same pytest time.
  cmake -S . -B build-py -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
    -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="-O1 -DNDEBUG" -DMIMU_PYTHON=ON \
    -DPython3_EXECUTABLE=/usr/bin/python3 -DMIMU_BUILD_TESTS=OFF -DMIMU_BUILD_BENCH=OFF \
    -DMIMU_FIRMWARE=OFF -DMIMU_WEB=OFF -DMIMU_PYTHON_TEST_CLI="$PWD/build-test/apps/mimu/mimu"
  cmake --build build-py -j"$jobs" --target mimu_python
  if [ "${MIMU_TEST_TSAN:-1}" != 0 ]; then
    cmake -S . -B build-tsan -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
      -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="-O1 -g1 -DNDEBUG" -DMIMU_TSAN=ON \
      -DMIMU_FIRMWARE=OFF -DMIMU_PYTHON=OFF -DMIMU_WEB=OFF -DMIMU_BUILD_BENCH=OFF
    cmake --build build-tsan -j"$jobs" --target mimu_cli hub_tests security_tests
  fi
}

stage "CTest (ASan/UBSan), with the Python and ThreadSanitizer builds at nice 19"
seed_costs build-test
(renice -n 19 -p "$BASHPID" > /dev/null && background_builds) > build-test/background-builds.log 2>&1 &
background=$!
ctest_status=0
ctest --test-dir build-test --output-on-failure -j"$ctest_jobs" || ctest_status=$?
stage "waiting for the Python and ThreadSanitizer builds"
background_status=0
wait "$background" || background_status=$?
if [ "$ctest_status" != 0 ]; then exit "$ctest_status"; fi
if [ "$background_status" != 0 ]; then
  tail -n 60 build-test/background-builds.log
  echo "the Python or ThreadSanitizer build failed (build-test/background-builds.log)" >&2
  exit "$background_status"
fi

stage "pytest (uninstrumented Python module)"
ctest --test-dir build-py --output-on-failure

if [ "${MIMU_TEST_TSAN:-1}" = 0 ]; then
  stage "done"
  exit 0
fi
stage "CTest (TSan: hub, net)"
seed_costs build-tsan
TSAN_OPTIONS="halt_on_error=1 second_deadlock_stack=1" \
  ctest --test-dir build-tsan --output-on-failure -j"$jobs" -L tsan
stage "done"
