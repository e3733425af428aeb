# Every tests/*_test.cpp is one GoogleTest binary, registered with CTest.
include(GoogleTest)
file(GLOB MIMU_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_test.cpp)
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
