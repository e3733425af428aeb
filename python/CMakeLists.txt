# The Python package `mimu`: the compiled core `_mimu` (pybind11, numpy) and
# the pure-Python part (plots with matplotlib), staged under
# <build>/python/mimu so tests import it from the build tree, and installed
# with `cmake --install <build> --component python` (docs/python.md).
file(GLOB MIMU_PY_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
pybind11_add_module(_mimu MODULE ${MIMU_PY_SOURCES})
# The layers the bindings use, not the umbrella: a build of the module alone
# compiles no hub, network, body or simulator code.
target_link_libraries(_mimu PRIVATE mimu_eval mimu_calib mimu_warnings)
mimu_use_pch(_mimu <pybind11/pybind11.h> <pybind11/numpy.h>)
target_compile_definitions(_mimu PRIVATE MIMU_VERSION="${PROJECT_VERSION}")
set(MIMU_PY_STAGE ${CMAKE_CURRENT_BINARY_DIR}/mimu)
set_target_properties(_mimu PROPERTIES LIBRARY_OUTPUT_DIRECTORY ${MIMU_PY_STAGE})

file(GLOB MIMU_PY_FILES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/mimu/*.py
     ${CMAKE_CURRENT_SOURCE_DIR}/mimu/*.pyi ${CMAKE_CURRENT_SOURCE_DIR}/mimu/py.typed)
set(MIMU_PY_STAGED)
foreach(f ${MIMU_PY_FILES})
  get_filename_component(name ${f} NAME)
  add_custom_command(OUTPUT ${MIMU_PY_STAGE}/${name}
                     COMMAND ${CMAKE_COMMAND} -E copy_if_different ${f} ${MIMU_PY_STAGE}/${name}
                     DEPENDS ${f})
  list(APPEND MIMU_PY_STAGED ${MIMU_PY_STAGE}/${name})
endforeach()
add_custom_target(mimu_python ALL DEPENDS _mimu ${MIMU_PY_STAGED})

# Debian's python3 reads /usr/local/lib/python3.X/dist-packages: with the
# default prefix /usr/local, `import mimu` works from any folder.
set(MIMU_PYTHON_INSTALL_DIR
    "lib/python${Python3_VERSION_MAJOR}.${Python3_VERSION_MINOR}/dist-packages"
    CACHE STRING "Where (relative to the install prefix) the mimu package goes")
install(TARGETS _mimu LIBRARY DESTINATION ${MIMU_PYTHON_INSTALL_DIR}/mimu COMPONENT python)
install(FILES ${MIMU_PY_FILES} DESTINATION ${MIMU_PYTHON_INSTALL_DIR}/mimu COMPONENT python)

# pytest on the real BROAD trials, against the CLI of the same build or, with
# -DMIMU_PYTHON_TEST_CLI=PATH, another build's (scripts/test.sh passes the
# sanitizer build's, so the module's build compiles only what it links).
set(MIMU_PYTHON_TEST_CLI "" CACHE FILEPATH "The mimu program the pytest suite runs (default: this build's)")
if(MIMU_PYTHON_TEST_CLI)
  set(_mimu_pytest_cli ${MIMU_PYTHON_TEST_CLI})
else()
  set(_mimu_pytest_cli $<TARGET_FILE:mimu_cli>)
endif()
add_test(NAME python_pytest
         COMMAND ${Python3_EXECUTABLE} -m pytest -q -p no:cacheprovider
                 ${CMAKE_CURRENT_SOURCE_DIR}/tests
         WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
set_tests_properties(python_pytest PROPERTIES TIMEOUT 600 ENVIRONMENT
  "PYTHONPATH=${CMAKE_CURRENT_BINARY_DIR};MIMU_BROAD_DIR=${MIMU_BROAD_DIR};MIMU_CLI_PATH=${_mimu_pytest_cli};MIMU_SOURCE_DIR=${PROJECT_SOURCE_DIR};MPLBACKEND=Agg")

# The install itself: into a temporary prefix, then `import mimu` from
# another folder with only that prefix on the path.
add_test(NAME python_install
         COMMAND ${CMAKE_COMMAND} -DBUILD_DIR=${PROJECT_BINARY_DIR}
                 -DPREFIX=${CMAKE_CURRENT_BINARY_DIR}/install-test
                 -DPYTHON=${Python3_EXECUTABLE} -DSITE=${MIMU_PYTHON_INSTALL_DIR}
                 -P ${CMAKE_CURRENT_SOURCE_DIR}/tests/install_check.cmake)
