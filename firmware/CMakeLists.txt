# Node firmware: the fusion layer built for the Cortex-M4F and run
# under QEMU's mps2-an386. A project of its own, configured with
# toolchain-arm-none-eabi.cmake by the host build (firmware/host.cmake).
cmake_minimum_required(VERSION 3.22)
project(mimu_firmware LANGUAGES C CXX)

set(MIMU_SOURCE_DIR "${CMAKE_CURRENT_SOURCE_DIR}/.." CACHE PATH "mimu repository root")
set(MIMU_EIGEN_INCLUDE_DIR "/usr/include/eigen3" CACHE PATH "Eigen headers (header-only)")
set(MIMU_SEQUENCE_SOURCE "" CACHE FILEPATH "Generated input sequence (tools/make_sequence)")

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
set(CMAKE_EXECUTABLE_SUFFIX .elf)

# Release flags are set here, not by CMAKE_BUILD_TYPE, so the measured
# figures do not depend on how the host build was configured.
add_library(fw_options INTERFACE)
# The core's flags also on the targets (not only in the toolchain's
# CMAKE_<LANG>_FLAGS_INIT), so that a CMAKE_CXX_FLAGS given on the command
# line cannot drop them.
separate_arguments(_mimu_cpu_flags UNIX_COMMAND "${MIMU_CPU_FLAGS}")
target_compile_options(fw_options INTERFACE ${_mimu_cpu_flags})
target_link_options(fw_options INTERFACE ${_mimu_cpu_flags})
target_compile_options(fw_options INTERFACE
  -O2 -ffunction-sections -fdata-sections -fstack-usage
  $<$<COMPILE_LANGUAGE:CXX>:-fno-exceptions -fno-rtti -fno-threadsafe-statics>
  -Wall -Wextra -Wpedantic -Wshadow $<$<COMPILE_LANGUAGE:CXX>:-Wold-style-cast>
  # Doubles run in software on this FPU (5-10x slower): none may slip in.
  -Wdouble-promotion -Werror=double-promotion)
# NDEBUG as in the host's Release/RelWithDebInfo builds (Eigen's index
# checks off).
target_compile_definitions(fw_options INTERFACE NDEBUG)
target_include_directories(fw_options INTERFACE
  ${CMAKE_CURRENT_SOURCE_DIR}/include ${CMAKE_CURRENT_SOURCE_DIR}/src ${MIMU_SOURCE_DIR}/include)
target_include_directories(fw_options SYSTEM INTERFACE ${MIMU_EIGEN_INCLUDE_DIR})
# No startup files or syscall stubs from newlib: startup.cpp is ours, and
# without _sbrk anything that reaches malloc fails to link (no heap).
target_link_options(fw_options INTERFACE
  -nostartfiles --specs=nano.specs -T${CMAKE_CURRENT_SOURCE_DIR}/mps2-an386.ld
  -Wl,--gc-sections -Wl,--print-memory-usage)

add_library(fw_runtime STATIC src/startup.cpp src/semihosting.cpp)
target_link_libraries(fw_runtime PUBLIC fw_options)

function(mimu_firmware name)
  add_executable(${name} ${ARGN})
  target_link_libraries(${name} PRIVATE fw_runtime m)
  target_link_options(${name} PRIVATE -Wl,-Map=$<TARGET_FILE_DIR:${name}>/${name}.map)
  add_custom_command(TARGET ${name} POST_BUILD
    COMMAND ${MIMU_ARM_SIZE} $<TARGET_FILE:${name}> > $<TARGET_FILE_DIR:${name}>/${name}.size
    VERBATIM)
endfunction()

mimu_firmware(hello src/hello.cpp)
mimu_firmware(fault src/fault.cpp)
if(MIMU_SEQUENCE_SOURCE)
  mimu_firmware(node src/main.cpp ${MIMU_SEQUENCE_SOURCE})
endif()
