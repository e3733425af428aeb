cmake_minimum_required(VERSION 3.22)
# The one version number: --version, the Python module and the CMake package
# take it from here, and CTest `version` checks that CHANGELOG.md's newest
# entry names it.
project(mimu VERSION 0.11.0 LANGUAGES CXX C)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
# Position-independent code, so the Python module and hub plugins can link the library.
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "" FORCE)
endif()

option(MIMU_BUILD_TESTS "Build the GoogleTest suite" ON)
option(MIMU_BUILD_BENCH "Build the Google Benchmark suite (mimu bench)" ON)
option(MIMU_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(MIMU_TSAN "Build with ThreadSanitizer (the hub's and net's threads; not with MIMU_SANITIZE)" OFF)
option(MIMU_WERROR "Treat compiler warnings as errors" OFF)
option(MIMU_PCH "Precompiled headers for the heavy third-party headers" ON)
# Unity builds: each layer's and the CLI's sources compiled a few per
# translation unit, so Eigen, nlohmann/json and fmt templates are instantiated
# once per batch instead of once per file (about half the CPU of a fresh
# build). Files whose file-local names clash with a sibling's opt out through
# SKIP_UNITY_BUILD_INCLUSION where they are listed.
option(MIMU_UNITY "Unity (jumbo) builds of the layers and the CLI" ON)
set(MIMU_UNITY_BATCH 8 CACHE STRING "Source files per unity translation unit")

# Where the BROAD trials live (never copied into the repository).
set(MIMU_BROAD_DIR "${CMAKE_CURRENT_SOURCE_DIR}/../shared/data/broad"
    CACHE PATH "Folder holding the BROAD .hdf5 trials and reference/")

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(HDF5 REQUIRED COMPONENTS C)
find_package(CLI11 REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(fmt REQUIRED)
find_package(Threads REQUIRED)

add_library(mimu_warnings INTERFACE)
target_compile_options(mimu_warnings INTERFACE -Wall -Wextra -Wpedantic -Wshadow
                                               -Wnon-virtual-dtor -Wold-style-cast)
if(MIMU_WERROR)
  # Two GCC 12 diagnostics stay warnings: -Wrestrict and -Wmaybe-uninitialized
  # fire inside libstdc++'s std::string operator+ and Boost.Beast's parser at
  # -O2 (GCC bugs 105329 and 105562), not in code of ours.
  target_compile_options(mimu_warnings INTERFACE -Werror -Wno-error=restrict
                                                 -Wno-error=maybe-uninitialized)
endif()
if(MIMU_SANITIZE AND MIMU_TSAN)
  message(FATAL_ERROR "MIMU_SANITIZE (ASan/UBSan) and MIMU_TSAN cannot be combined")
endif()
# Sanitizer builds: line tables only (-g1: file and line in every report, a
# fraction of full debug info's compile time and size).
# UBSan's vptr check is left out: it probes an object's memory through a
# pipe, so once the process is out of file descriptors (the hub's accept
# back-off, tested in security_hub_test) every virtual call is reported as an
# invalid vptr. ASan and every other UBSan check stay.
if(MIMU_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-sanitize=vptr -fno-omit-frame-pointer
                      -fno-sanitize-recover=undefined -g1)
  add_link_options(-fsanitize=address,undefined)
endif()
if(MIMU_TSAN)
  add_compile_options(-fsanitize=thread -g1)
  add_link_options(-fsanitize=thread)
endif()

# Precompiled headers: parsing Eigen, nlohmann/json and fmt is about two
# thirds of a typical translation unit's compile time here (-ftime-report on
# a test: 10 of 16 s in the parser), and every layer includes them.
# mimu_use_pch(TARGET [header...]) gives TARGET a precompiled header of these
# plus the extra headers; a target whose compile options differ from the
# header's is compiled as before (GCC ignores a mismatched .gch).
set(MIMU_PCH_HEADERS <algorithm> <array> <chrono> <cmath> <functional> <map> <memory>
                     <optional> <string> <string_view> <vector> <Eigen/Dense>
                     <nlohmann/json.hpp> <fmt/format.h>)
function(mimu_use_unity target)
  if(MIMU_UNITY)
    set_target_properties(${target} PROPERTIES UNITY_BUILD ON UNITY_BUILD_BATCH_SIZE ${MIMU_UNITY_BATCH})
  endif()
endfunction()
function(mimu_use_pch target)
  if(MIMU_PCH)
    target_precompile_headers(${target} PRIVATE ${MIMU_PCH_HEADERS} ${ARGN})
  endif()
endfunction()

add_subdirectory(src)
add_subdirectory(apps/mimu)
# Hub plugins: shared objects loaded at run time (docs/plugins.md).
add_subdirectory(plugins)

# Python module (python/, docs/python.md): on when Debian's python3-dev,
# python3-numpy and pybind11-dev are found. Pass
# -DPython3_EXECUTABLE=/usr/bin/python3 where another python3 comes first.
find_package(Python3 COMPONENTS Interpreter Development NumPy)
set(_mimu_python_found OFF)
if(Python3_FOUND)
  # Only now: without a usable Python3, pybind11's config falls back to its
  # own Python search, which fails hard instead of reporting "not found".
  find_package(pybind11 CONFIG QUIET)
  if(pybind11_FOUND)
    set(_mimu_python_found ON)
  endif()
endif()
if(NOT _mimu_python_found)
  message(STATUS "mimu: Python module not built (needs python3-dev, python3-numpy, pybind11-dev; "
                 "with another python3 first on PATH, pass -DPython3_EXECUTABLE=/usr/bin/python3)")
endif()
option(MIMU_PYTHON "Build the Python module (pybind11)" ${_mimu_python_found})
if(MIMU_PYTHON)
  if(NOT _mimu_python_found)
    message(FATAL_ERROR "MIMU_PYTHON is ON but Python3 (Interpreter, Development, NumPy) or "
                        "pybind11 is missing: run scripts/install-deps.sh")
  endif()
  enable_testing()
  add_subdirectory(python)
endif()

# The CMake package: find_package(mimu) in another project (docs/api.md).
include(cmake/package.cmake)

# Node firmware for the Cortex-M4F, tested under QEMU (docs/firmware.md).
include(firmware/host.cmake)

if(MIMU_BUILD_BENCH)
  find_package(benchmark REQUIRED)
  add_subdirectory(bench)
endif()

if(MIMU_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  add_subdirectory(tests)
endif()

# The hub's live web page and its headless-Chromium test (web/, docs/web.md).
# (Its CMake files go to web-cmake/: web/ is the bundle mimu hub serves.)
add_subdirectory(web ${CMAKE_BINARY_DIR}/web-cmake)

# The hub protocol's libFuzzer target (clang++-14), and its bounded CTest run.
add_subdirectory(fuzz)

# What README's main job needs and nothing else (no tests, benchmarks'
# runners or firmware): the CLI, the hub's plugins and, when bundled, its page.
add_custom_target(main_job DEPENDS mimu_cli mimu_plugins)
if(TARGET mimu_web)
  add_dependencies(main_job mimu_web)
endif()
