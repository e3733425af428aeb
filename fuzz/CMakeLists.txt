# The protocol fuzzer: built with clang++-14 and libFuzzer, apart
# from the g++ build, when clang++-14 is found; CTest runs it for a bounded
# number of inputs on the seed corpus (fuzz/corpus) as `hub_protocol_fuzz`.
find_program(MIMU_CLANGXX NAMES clang++-14)
if(NOT MIMU_CLANGXX)
  message(STATUS "clang++-14 not found: the protocol fuzzer is not built")
  return()
endif()

get_target_property(_eigen_inc Eigen3::Eigen INTERFACE_INCLUDE_DIRECTORIES)
get_target_property(_json_inc nlohmann_json::nlohmann_json INTERFACE_INCLUDE_DIRECTORIES)
set(_incs -I${PROJECT_SOURCE_DIR}/include)
foreach(d ${_eigen_inc} ${_json_inc})
  # /usr/include is clang's own system folder: naming it again breaks #include_next.
  if(NOT d STREQUAL "/usr/include")
    list(APPEND _incs -isystem ${d})
  endif()
endforeach()
set(MIMU_FUZZER ${CMAKE_CURRENT_BINARY_DIR}/protocol_fuzzer)
add_custom_command(
  OUTPUT ${MIMU_FUZZER}
  COMMAND ${MIMU_CLANGXX} -std=c++20 -g -O1 -fsanitize=fuzzer,address,undefined
          -fno-sanitize-recover=undefined ${_incs}
          ${CMAKE_CURRENT_SOURCE_DIR}/protocol_fuzzer.cpp ${PROJECT_SOURCE_DIR}/src/hub/server/protocol.cpp
          ${PROJECT_SOURCE_DIR}/src/hub/acquisition/safe_text.cpp
          -o ${MIMU_FUZZER}
  DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/protocol_fuzzer.cpp ${PROJECT_SOURCE_DIR}/src/hub/server/protocol.cpp
          ${PROJECT_SOURCE_DIR}/src/hub/acquisition/safe_text.cpp
          ${PROJECT_SOURCE_DIR}/include/mimu/hub/server/protocol.hpp
  COMMENT "Building the protocol fuzzer with clang++-14 (libFuzzer, ASan, UBSan)"
  VERBATIM)
add_custom_target(mimu_protocol_fuzzer ALL DEPENDS ${MIMU_FUZZER})

# The session fuzzer: the server's own sources built here with clang++-14 and
# libFuzzer instrumentation, the rest of the hub from the g++-built libmimu.a
# (the linker takes from the archives only what these objects do not define).
set(_session_src
    ${CMAKE_CURRENT_SOURCE_DIR}/session_fuzzer.cpp
    ${PROJECT_SOURCE_DIR}/src/hub/server/server.cpp
    ${PROJECT_SOURCE_DIR}/src/hub/server/http_session.cpp
    ${PROJECT_SOURCE_DIR}/src/hub/server/protocol_session.cpp
    ${PROJECT_SOURCE_DIR}/src/hub/server/protocol.cpp
    ${PROJECT_SOURCE_DIR}/src/hub/server/hub_control.cpp)
# The server sources it compiles itself must stay separate objects in the
# g++-built archive (not inside a unity batch), or the linker would pull a
# batch that defines them a second time.
set(_session_own_src ${_session_src})
list(REMOVE_ITEM _session_own_src ${CMAKE_CURRENT_SOURCE_DIR}/session_fuzzer.cpp)
set_source_files_properties(${_session_own_src} DIRECTORY ${PROJECT_SOURCE_DIR}/src
                            PROPERTIES SKIP_UNITY_BUILD_INCLUSION ON)
set(_session_libs mimu_hub mimu_hub_server mimu_hub_recording mimu_hub_plugins
    mimu_hub_acquisition mimu_hub_devices mimu_body mimu_calib mimu_eval mimu_sim mimu_io
    mimu_config)
set(_session_archives "")
foreach(l ${_session_libs})
  list(APPEND _session_archives $<TARGET_FILE:${l}>)
endforeach()
# One object per source, each compiled as soon as the build starts (they
# need no library), so that only the link waits for the archives: compiled
# in one command after the libraries, it was the last minute and a half of a
# fresh sanitizer build, on one core.
function(mimu_session_fuzzer_build out target sanitizers all)
  set(_objects "")
  foreach(src ${_session_src})
    get_filename_component(_stem ${src} NAME_WE)
    set(_obj ${out}_objects/${_stem}.o)
    add_custom_command(
      OUTPUT ${_obj}
      COMMAND ${MIMU_CLANGXX} -std=c++20 -g1 -O1 -fsanitize=${sanitizers}
              -fno-sanitize-recover=undefined ${_incs} -I${PROJECT_SOURCE_DIR}/src/hub/server
              -MD -MF ${_obj}.d -c ${src} -o ${_obj}
      DEPENDS ${src}
      DEPFILE ${_obj}.d
      COMMENT "Compiling ${_stem}.cpp for ${target} (clang++-14, -fsanitize=${sanitizers})"
      VERBATIM)
    list(APPEND _objects ${_obj})
  endforeach()
  add_custom_command(
    OUTPUT ${out}
    COMMAND ${MIMU_CLANGXX} -fsanitize=${sanitizers}
            ${_objects} -Wl,--start-group ${_session_archives} -Wl,--end-group
            $<TARGET_FILE:fmt::fmt> ${HDF5_C_LIBRARY_hdf5} ${MOSQUITTO_LIBRARY} -lpthread -ldl
            -o ${out}
    DEPENDS ${_objects} ${_session_libs}
    COMMENT "Linking ${target}"
    VERBATIM)
  if(all)
    add_custom_target(${target} ALL DEPENDS ${out})
  else()
    add_custom_target(${target} DEPENDS ${out})
  endif()
endfunction()

# The suite's fuzzer: AddressSanitizer and UndefinedBehaviorSanitizer.
set(MIMU_SESSION_FUZZER ${CMAKE_CURRENT_BINARY_DIR}/session_fuzzer)
mimu_session_fuzzer_build(${MIMU_SESSION_FUZZER} mimu_session_fuzzer "fuzzer,address,undefined" ON)
# The long run's fuzzer (built on demand): the same harness and server
# sources with UndefinedBehaviorSanitizer but without AddressSanitizer, for
# the millions of inputs that the instrumented allocator makes slow
# (docs/hub.md, Fuzzing, says what each one finds).
mimu_session_fuzzer_build(${CMAKE_CURRENT_BINARY_DIR}/session_fuzzer_long mimu_session_fuzzer_long
                          "fuzzer,undefined" OFF)

if(MIMU_BUILD_TESTS)
  # New inputs go to a scratch corpus in the build tree; the seeds stay as they are.
  set(_work ${CMAKE_CURRENT_BINARY_DIR}/corpus_work)
  file(MAKE_DIRECTORY ${_work})
  add_test(NAME hub_protocol_fuzz
           COMMAND ${MIMU_FUZZER} -runs=200000 -max_total_time=30 -max_len=4096
                   -print_final_stats=1 ${_work} ${CMAKE_CURRENT_SOURCE_DIR}/corpus)
  set_tests_properties(hub_protocol_fuzz PROPERTIES TIMEOUT 120)
  set(_session_work ${CMAKE_CURRENT_BINARY_DIR}/session_corpus_work)
  file(MAKE_DIRECTORY ${_session_work})
  add_test(NAME hub_session_fuzz
           COMMAND ${MIMU_SESSION_FUZZER} -runs=20000 -max_total_time=60 -max_len=4096
                   -print_final_stats=1 ${_session_work} ${CMAKE_CURRENT_SOURCE_DIR}/session_corpus)
  set_tests_properties(hub_session_fuzz PROPERTIES TIMEOUT 180 LABELS security)
endif()
