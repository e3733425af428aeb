# Every tests/*_test.cpp is one GoogleTest binary, registered with CTest.
include(GoogleTest)
file(GLOB MIMU_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_test.cpp)
if(NOT MIMU_FIRMWARE)
  list(FILTER MIMU_TEST_SOURCES EXCLUDE REGEX "/firmware_test\\.cpp$")
endif()
foreach(src ${MIMU_TEST_SOURCES})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_link_libraries(${name} PRIVATE mimu GTest::gtest_main mimu_warnings)
  target_include_directories(${name} PRIVATE ${HDF5_INCLUDE_DIRS})
  target_link_libraries(${name} PRIVATE ${HDF5_C_LIBRARIES})
  target_compile_definitions(${name} PRIVATE
    MIMU_BROAD_DIR="${MIMU_BROAD_DIR}"
    MIMU_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    MIMU_CLI_PATH="$<TARGET_FILE:mimu_cli>")
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 900)
endforeach()

# The firmware test runs the cross-built node under QEMU and the same filters
# on the host, on the same generated sequence (firmware/host.cmake).
if(MIMU_FIRMWARE)
  add_dependencies(firmware_test mimu_firmware)
  target_include_directories(firmware_test PRIVATE ${PROJECT_SOURCE_DIR}/firmware/include)
  target_compile_definitions(firmware_test PRIVATE
    MIMU_QEMU_ARM="${MIMU_QEMU_ARM}"
    MIMU_ARM_NM="${MIMU_ARM_NM}"
    MIMU_FIRMWARE_DIR="${MIMU_FIRMWARE_DIR}")
  if(MIMU_FIRMWARE_SEQUENCE)
    target_sources(firmware_test PRIVATE ${MIMU_FIRMWARE_SEQUENCE})
    target_compile_definitions(firmware_test PRIVATE MIMU_FIRMWARE_HAVE_SEQUENCE=1)
  endif()
endif()

# The joint-angle plugin test dlopen-s the built module.
if(TARGET body_plugin_test)
  add_dependencies(body_plugin_test mimu_plugin_joint_angles)
  target_compile_definitions(body_plugin_test PRIVATE
    MIMU_JOINT_ANGLES_PLUGIN="$<TARGET_FILE:mimu_plugin_joint_angles>")
  target_link_libraries(body_plugin_test PRIVATE ${CMAKE_DL_LIBS})
endif()
