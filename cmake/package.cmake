# Installs the layer libraries, their public headers and the mimu CLI, and
# exports mimu::mimu (every layer) and mimu::<layer> (e.g. mimu::fusion) as a
# CMake package (mimuConfig.cmake, mimuConfigVersion.cmake,
# mimuTargets.cmake under lib/cmake/mimu), included from the top-level
# CMakeLists.txt.
include(GNUInstallDirs)
include(CMakePackageConfigHelpers)

install(TARGETS mimu ${MIMU_LAYER_TARGETS} EXPORT mimuTargets ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
        COMPONENT devel INCLUDES DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(DIRECTORY ${PROJECT_SOURCE_DIR}/include/mimu DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}
        COMPONENT devel FILES_MATCHING PATTERN "*.hpp" PATTERN "*.h")
set(MIMU_CMAKE_DIR ${CMAKE_INSTALL_LIBDIR}/cmake/mimu)
install(EXPORT mimuTargets NAMESPACE mimu:: DESTINATION ${MIMU_CMAKE_DIR} COMPONENT devel)
set(MIMU_HDF5_LIBRARIES "${HDF5_C_LIBRARIES}")
set(MIMU_HDF5_INCLUDE_DIRS "${HDF5_INCLUDE_DIRS}")
configure_package_config_file(${PROJECT_SOURCE_DIR}/cmake/mimuConfig.cmake.in
                              ${PROJECT_BINARY_DIR}/mimuConfig.cmake
                              INSTALL_DESTINATION ${MIMU_CMAKE_DIR})
write_basic_package_version_file(${PROJECT_BINARY_DIR}/mimuConfigVersion.cmake
                                 VERSION ${PROJECT_VERSION} COMPATIBILITY SameMinorVersion)
install(FILES ${PROJECT_BINARY_DIR}/mimuConfig.cmake ${PROJECT_BINARY_DIR}/mimuConfigVersion.cmake
        DESTINATION ${MIMU_CMAKE_DIR} COMPONENT devel)

# The package test: install into a temporary prefix, build tests/consumer
# against it with find_package(mimu REQUIRED), run it.
if(MIMU_BUILD_TESTS)
  enable_testing()
  add_test(NAME package_consumer
           COMMAND ${CMAKE_COMMAND} -DBUILD_DIR=${PROJECT_BINARY_DIR}
                   -DPREFIX=${PROJECT_BINARY_DIR}/package-test
                   -DSOURCE_DIR=${PROJECT_SOURCE_DIR}/tests/consumer
                   -DGENERATOR=${CMAKE_GENERATOR} -DSANITIZE=${MIMU_SANITIZE}
                   -DCXX=${CMAKE_CXX_COMPILER} -DBROAD_DIR=${MIMU_BROAD_DIR}
                   -P ${PROJECT_SOURCE_DIR}/tests/consumer/run.cmake)
  set_tests_properties(package_consumer PROPERTIES TIMEOUT 300)
endif()
