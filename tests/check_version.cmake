# CTest `version`: the project's one version number (CMakeLists.txt's
# project()) is CHANGELOG.md's newest entry and what `mimu --version` prints.
file(STRINGS ${CHANGELOG} headings REGEX "^## [0-9]+\\.[0-9]+\\.[0-9]+")
list(GET headings 0 newest)
string(REGEX MATCH "[0-9]+\\.[0-9]+\\.[0-9]+" newest "${newest}")
if(NOT newest STREQUAL VERSION)
  message(FATAL_ERROR "CHANGELOG.md's newest entry is ${newest}, the project's version ${VERSION}")
endif()
execute_process(COMMAND ${CLI} --version OUTPUT_VARIABLE out RESULT_VARIABLE rc)
string(STRIP "${out}" out)
if(NOT rc EQUAL 0 OR NOT out STREQUAL "mimu ${VERSION}")
  message(FATAL_ERROR "mimu --version printed '${out}' (exit ${rc}), expected 'mimu ${VERSION}'")
endif()
message(STATUS "version ${VERSION}: CHANGELOG.md and mimu --version agree")
