# Hub plugins (docs/plugins.md): each a MODULE library built from plain C++
# that includes only include/mimu/hub/plugins/plugin_abi.h from the hub. All land in
# one folder, ${CMAKE_BINARY_DIR}/plugins, which the hub is pointed at.
set(MIMU_PLUGIN_DIR "${CMAKE_BINARY_DIR}/plugins" CACHE INTERNAL "Where the built plugins land")

function(mimu_add_plugin name)
  add_library(mimu_plugin_${name} MODULE ${ARGN})
  set_target_properties(mimu_plugin_${name} PROPERTIES
    OUTPUT_NAME ${name}
    PREFIX "lib"
    LIBRARY_OUTPUT_DIRECTORY "${MIMU_PLUGIN_DIR}"
    CXX_VISIBILITY_PRESET hidden
    VISIBILITY_INLINES_HIDDEN ON)
  # Only the ABI header: a plugin does not link the mimu library.
  target_include_directories(mimu_plugin_${name} PRIVATE ${PROJECT_SOURCE_DIR}/include)
  target_link_libraries(mimu_plugin_${name} PRIVATE mimu_warnings)
endfunction()

mimu_add_plugin(tremor tremor/tremor.cpp)
mimu_add_plugin(cadence cadence/cadence.cpp)
# The joint-angle plugin links the mimu library (body layer) and has its own rules.
add_subdirectory(joint_angles)
add_custom_target(mimu_plugins DEPENDS mimu_plugin_tremor mimu_plugin_cadence
                                       mimu_plugin_joint_angles)
