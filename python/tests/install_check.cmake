# Installs the python component into PREFIX and imports mimu from a folder
# that is neither the source nor the build tree (CTest: python_install).
file(REMOVE_RECURSE ${PREFIX})
execute_process(COMMAND ${CMAKE_COMMAND} --install ${BUILD_DIR} --component python --prefix ${PREFIX}
                RESULT_VARIABLE rc)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "cmake --install --component python failed (${rc})")
endif()
file(MAKE_DIRECTORY ${PREFIX}/elsewhere)
execute_process(
  COMMAND ${CMAKE_COMMAND} -E env PYTHONPATH=${PREFIX}/${SITE} PYTHONNOUSERSITE=1
          ${PYTHON} -c "import mimu, os; assert mimu.__file__.startswith(os.environ['PYTHONPATH']), mimu.__file__; print(mimu.__version__, mimu.filter_names())"
  WORKING_DIRECTORY ${PREFIX}/elsewhere RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "import mimu from the installed prefix failed: ${out}${err}")
endif()
message(STATUS "installed mimu imports: ${out}")
