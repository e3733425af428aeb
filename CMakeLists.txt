cmake_minimum_required(VERSION 3.22)
project(mimu VERSION 0.1.0 LANGUAGES CXX C)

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
if(MIMU_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer
                      -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()

add_subdirectory(src)
add_subdirectory(apps/mimu)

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

# The hub protocol's libFuzzer target (clang++-14), and its bounded CTest run.
add_subdirectory(fuzz)
