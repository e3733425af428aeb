# The suites (tests/*_test.cpp, one file per idea) are linked into one
# GoogleTest binary per layer they test, and each binary is compiled in unity
# batches: 39 separate binaries spent most of the test build generating the
# same GoogleTest, Eigen and JSON code again in every file and linking and
# listing each binary on its own. Every file keeps its helpers in a namespace
# named after the file, so files of one batch never see each other's names.
include(GoogleTest)
file(GLOB MIMU_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_test.cpp)
if(NOT MIMU_FIRMWARE)
  list(FILTER MIMU_TEST_SOURCES EXCLUDE REGEX "/firmware_test\\.cpp$")
endif()
# "<binary>=<regex on the file's name>", first match wins.
set(MIMU_TEST_GROUPS
    "fusion_tests=^(math|proto|fusion_.*|robust_sim)_test$"
    "io_tests=^(io|export|plot)_test$"
    "sim_tests=^(sim|gait)_test$"
    "calib_tests=^(calib|calib_.*|align)_test$"
    "eval_tests=^(broad|eval_.*|exp)_test$"
    "body_tests=^body_.*_test$"
    "hub_tests=^(hub_.*|net_.*|clock_model)_test$"
    "security_tests=^security_.*_test$"
    "firmware_test=^firmware_test$")
set(MIMU_TEST_BINARIES "")
foreach(src ${MIMU_TEST_SOURCES})
  get_filename_component(file ${src} NAME_WE)
  set(binary "")
  foreach(entry ${MIMU_TEST_GROUPS})
    string(REPLACE "=" ";" pair "${entry}")
    list(GET pair 0 candidate)
    list(GET pair 1 pattern)
    if(NOT binary AND file MATCHES "${pattern}")
      set(binary ${candidate})
    endif()
  endforeach()
  if(NOT binary)
    message(FATAL_ERROR "tests/${file}.cpp matches no test binary in MIMU_TEST_GROUPS (tests/CMakeLists.txt)")
  endif()
  list(APPEND MIMU_TEST_BINARIES ${binary})
  list(APPEND MIMU_TEST_SOURCES_${binary} ${src})
endforeach()
list(REMOVE_DUPLICATES MIMU_TEST_BINARIES)

set(pch_owner "")
foreach(name ${MIMU_TEST_BINARIES})
  add_executable(${name} ${MIMU_TEST_SOURCES_${name}})
  list(LENGTH MIMU_TEST_SOURCES_${name} n_sources)
  if(n_sources GREATER 1)
    mimu_use_unity(${name})
  endif()
  target_link_libraries(${name} PRIVATE mimu GTest::gtest_main mimu_warnings)
  # One precompiled header for every binary (same flags), built once.
  if(MIMU_PCH AND NOT pch_owner)
    mimu_use_pch(${name} <gtest/gtest.h>)
    set(pch_owner ${name})
  elseif(MIMU_PCH)
    target_precompile_headers(${name} REUSE_FROM ${pch_owner})
  endif()
  target_include_directories(${name} PRIVATE ${HDF5_INCLUDE_DIRS})
  target_link_libraries(${name} PRIVATE ${HDF5_C_LIBRARIES})
  target_compile_definitions(${name} PRIVATE
    MIMU_BROAD_DIR="${MIMU_BROAD_DIR}"
    MIMU_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    MIMU_CLI_PATH="$<TARGET_FILE:mimu_cli>")
  # Labels: the binary's name; "tsan" for the threaded layers' suites, which
  # scripts/test.sh also runs under ThreadSanitizer; "security" for the
  # attack tests (tests/security_*_test.cpp), which run a real `mimu hub`.
  set(labels ${name})
  if(name MATCHES "^(hub|security)_tests$")
    list(APPEND labels tsan)
  endif()
  if(name STREQUAL "security_tests")
    list(APPEND labels security)
  endif()
  if(name MATCHES "^(hub|security)_tests$")
    # Their suites start `mimu hub`.
    add_dependencies(${name} mimu_cli)
  endif()
  # One label string ("hub_tests,tsan"): gtest_discover_tests's script splits
  # a list-valued property and keeps only its first item, so with a list
  # `-L tsan` would select nothing. `ctest -L` matches labels as regular
  # expressions, so `-L tsan` and `-L security` still select them.
  string(JOIN "," label_str ${labels})
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 900 LABELS "${label_str}")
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
add_dependencies(body_tests mimu_plugin_joint_angles)
target_compile_definitions(body_tests PRIVATE
  MIMU_JOINT_ANGLES_PLUGIN="$<TARGET_FILE:mimu_plugin_joint_angles>")
target_link_libraries(body_tests PRIVATE ${CMAKE_DL_LIBS})
# Hub plugins: the tests dlopen the real built plugins, and these test
# plugins that misbehave on purpose (tests/plugins/), from their own folder.
set(MIMU_TEST_PLUGIN_DIR "${CMAKE_BINARY_DIR}/test-plugins")
foreach(p failing throwing bad_abi not_a_plugin crashing hanging)
  add_library(mimu_test_plugin_${p} MODULE plugins/${p}.cpp)
  set_target_properties(mimu_test_plugin_${p} PROPERTIES OUTPUT_NAME ${p} PREFIX "lib"
    LIBRARY_OUTPUT_DIRECTORY "${MIMU_TEST_PLUGIN_DIR}" CXX_VISIBILITY_PRESET hidden)
  target_include_directories(mimu_test_plugin_${p} PRIVATE ${PROJECT_SOURCE_DIR}/include)
  add_dependencies(hub_tests mimu_test_plugin_${p})
endforeach()
add_dependencies(hub_tests mimu_plugin_tremor mimu_plugin_cadence mimu_plugin_host)
target_include_directories(hub_tests PRIVATE ${PROJECT_SOURCE_DIR}/plugins)
target_compile_definitions(hub_tests PRIVATE
  MIMU_PLUGIN_DIR="${MIMU_PLUGIN_DIR}"
  MIMU_TEST_PLUGIN_DIR="${MIMU_TEST_PLUGIN_DIR}"
  MIMU_TREMOR_PLUGIN="$<TARGET_FILE:mimu_plugin_tremor>"
  MIMU_CADENCE_PLUGIN="$<TARGET_FILE:mimu_plugin_cadence>")

# The recorder's kill -9 test runs this helper as the child it kills.
add_executable(hub_record_child helpers/hub_record_child.cpp)
target_include_directories(hub_record_child PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/helpers)
target_link_libraries(hub_record_child PRIVATE mimu mimu_warnings)
add_dependencies(hub_tests hub_record_child)
target_compile_definitions(hub_tests PRIVATE
  MIMU_RECORD_CHILD="$<TARGET_FILE:hub_record_child>")

# The layering check: no layer includes a higher one (scripts/check_layers.py
# reads the layer table src/CMakeLists.txt writes).
find_package(Python3 COMPONENTS Interpreter QUIET)
if(Python3_Interpreter_FOUND)
  add_test(NAME layering COMMAND ${Python3_EXECUTABLE} ${PROJECT_SOURCE_DIR}/scripts/check_layers.py
                                 ${CMAKE_BINARY_DIR}/layers.txt ${PROJECT_SOURCE_DIR})
  add_test(NAME architecture_doc
           COMMAND ${Python3_EXECUTABLE} ${PROJECT_SOURCE_DIR}/scripts/check_layers.py --doc
                   ${CMAKE_BINARY_DIR}/layers.txt ${PROJECT_SOURCE_DIR}/docs/architecture.md)
  # docs/api.md has an entry for every public header (scripts/check_api_doc.py).
  add_test(NAME api_doc COMMAND ${Python3_EXECUTABLE} ${PROJECT_SOURCE_DIR}/scripts/check_api_doc.py
                                ${PROJECT_SOURCE_DIR})
endif()
# A parameter struct with a field its table lacks does not compile
# (fusion/params_table.hpp's static_assert).
get_target_property(mimu_eigen_includes Eigen3::Eigen INTERFACE_INCLUDE_DIRECTORIES)
add_test(NAME params_table_complete
         COMMAND ${CMAKE_CXX_COMPILER} -std=c++20 -fsyntax-only -I${PROJECT_SOURCE_DIR}/include
                 -I${mimu_eigen_includes}
                 ${CMAKE_CURRENT_SOURCE_DIR}/compile_fail/params_table_missing_row.cpp)
set_tests_properties(params_table_complete PROPERTIES
                     PASS_REGULAR_EXPRESSION "a TwoFieldParams field has no row here")
# One version number: CHANGELOG.md's newest entry and `mimu --version` name
# the project's version.
add_test(NAME version
         COMMAND ${CMAKE_COMMAND} -DCHANGELOG=${PROJECT_SOURCE_DIR}/CHANGELOG.md
                 -DVERSION=${PROJECT_VERSION} -DCLI=$<TARGET_FILE:mimu_cli>
                 -P ${CMAKE_CURRENT_SOURCE_DIR}/check_version.cmake)
# Every command and option README.md and docs/*.md name exists in the CLI's
# --help (scripts/check_docs.py).
if(Python3_Interpreter_FOUND)
  add_test(NAME docs_options COMMAND ${Python3_EXECUTABLE} ${PROJECT_SOURCE_DIR}/scripts/check_docs.py
                                     $<TARGET_FILE:mimu_cli> ${PROJECT_SOURCE_DIR})
  # docs/params.md and the Python stub's parameter TypedDicts are what the
  # parameter tables print (`mimu params`).
  add_test(NAME params_doc COMMAND ${Python3_EXECUTABLE} ${PROJECT_SOURCE_DIR}/scripts/check_generated.py
                                   ${PROJECT_SOURCE_DIR}/docs/params.md "<!-- begin: mimu params --markdown -->"
                                   "<!-- end: mimu params -->" -- $<TARGET_FILE:mimu_cli> params --markdown)
  add_test(NAME params_stub COMMAND ${Python3_EXECUTABLE} ${PROJECT_SOURCE_DIR}/scripts/check_generated.py
                                    ${PROJECT_SOURCE_DIR}/python/mimu/_mimu.pyi "# begin: mimu params --python-stub"
                                    "# end: mimu params" -- $<TARGET_FILE:mimu_cli> params --python-stub)
  # A hub client written from docs/protocol.md alone, against a real hub.
  add_test(NAME docs_client COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/clients/docs_client.py
                                    $<TARGET_FILE:mimu_cli>)
  set_tests_properties(docs_client PROPERTIES TIMEOUT 180 LABELS "docs_client;tsan")
endif()
# The plugin isolation attack loads the test plugins that crash and hang;
# the plugin limit loads the tremor plugin from the CLI's own plugin folder.
add_dependencies(security_tests mimu_test_plugin_crashing mimu_test_plugin_hanging
                 mimu_plugin_host mimu_plugin_tremor)
target_compile_definitions(security_tests PRIVATE MIMU_TEST_PLUGIN_DIR="${MIMU_TEST_PLUGIN_DIR}")
