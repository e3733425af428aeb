# Host side of the node firmware, included from the top-level
# CMakeLists.txt: the sequence converter, the cross build of firmware/ as an
# ExternalProject with its own toolchain, and what the tests need to know.
#
# MIMU_FIRMWARE defaults to ON when the cross compiler and QEMU are found;
# set to ON explicitly (scripts/test.sh does), a missing toolchain is a
# configure error, so CI cannot silently skip the firmware test.
find_program(MIMU_ARM_GXX arm-none-eabi-g++)
find_program(MIMU_ARM_NM arm-none-eabi-nm)
find_program(MIMU_QEMU_ARM qemu-system-arm)
if(MIMU_ARM_GXX AND MIMU_ARM_NM AND MIMU_QEMU_ARM)
  set(_mimu_fw_found ON)
else()
  set(_mimu_fw_found OFF)
endif()
option(MIMU_FIRMWARE "Build the node firmware and test it under QEMU" ${_mimu_fw_found})
if(NOT MIMU_FIRMWARE)
  return()
endif()
if(NOT _mimu_fw_found)
  message(FATAL_ERROR "MIMU_FIRMWARE is ON but arm-none-eabi-g++ (${MIMU_ARM_GXX}), "
                      "arm-none-eabi-nm (${MIMU_ARM_NM}) or qemu-system-arm (${MIMU_QEMU_ARM}) "
                      "is missing: run scripts/install-deps.sh")
endif()

include(ExternalProject)

# The recorded input: 3000 samples (10.5 s at 285.7 Hz) of BROAD trial 01,
# from 4 s before its first movement, so the node runs the initialisation, the
# rest and the rotation.
set(MIMU_FIRMWARE_TRIAL "${MIMU_BROAD_DIR}/01_undisturbed_slow_rotation_A.hdf5")
set(MIMU_FIRMWARE_WINDOW 8500 3000)
set(MIMU_FIRMWARE_SEQUENCE "")
add_executable(mimu_make_sequence ${CMAKE_CURRENT_LIST_DIR}/tools/make_sequence.cpp)
target_link_libraries(mimu_make_sequence PRIVATE mimu mimu_warnings)
if(EXISTS "${MIMU_FIRMWARE_TRIAL}")
  set(MIMU_FIRMWARE_SEQUENCE "${CMAKE_BINARY_DIR}/firmware-sequence/sequence.cpp")
  add_custom_command(
    OUTPUT ${MIMU_FIRMWARE_SEQUENCE}
    COMMAND ${CMAKE_COMMAND} -E make_directory ${CMAKE_BINARY_DIR}/firmware-sequence
    COMMAND mimu_make_sequence ${MIMU_FIRMWARE_TRIAL} ${MIMU_FIRMWARE_SEQUENCE}
            ${MIMU_FIRMWARE_WINDOW}
    DEPENDS mimu_make_sequence ${MIMU_FIRMWARE_TRIAL}
    COMMENT "Converting the firmware's input sequence"
    VERBATIM)
else()
  message(STATUS "mimu firmware: ${MIMU_FIRMWARE_TRIAL} not found; the node runs no sequence "
                 "and the firmware tests that need it skip")
endif()
add_custom_target(mimu_firmware_sequence DEPENDS ${MIMU_FIRMWARE_SEQUENCE})

get_target_property(_mimu_eigen_inc Eigen3::Eigen INTERFACE_INCLUDE_DIRECTORIES)
set(MIMU_FIRMWARE_DIR "${CMAKE_BINARY_DIR}/firmware-arm")
ExternalProject_Add(mimu_firmware
  SOURCE_DIR ${CMAKE_CURRENT_LIST_DIR}
  BINARY_DIR ${MIMU_FIRMWARE_DIR}
  CMAKE_ARGS
    -DCMAKE_TOOLCHAIN_FILE=${CMAKE_CURRENT_LIST_DIR}/toolchain-arm-none-eabi.cmake
    -DMIMU_SOURCE_DIR=${PROJECT_SOURCE_DIR}
    -DMIMU_EIGEN_INCLUDE_DIR=${_mimu_eigen_inc}
    -DMIMU_SEQUENCE_SOURCE=${MIMU_FIRMWARE_SEQUENCE}
  BUILD_ALWAYS ON  # its own build tool decides what is out of date
  INSTALL_COMMAND ""
  BUILD_BYPRODUCTS ${MIMU_FIRMWARE_DIR}/hello.elf ${MIMU_FIRMWARE_DIR}/fault.elf
                   ${MIMU_FIRMWARE_DIR}/node.elf
  DEPENDS mimu_firmware_sequence)
