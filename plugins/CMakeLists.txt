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

# The process each loaded plugin runs in (plugins/host, plugin_host.hpp),
# next to the `mimu` binary, where the hub looks for it first.
add_executable(mimu_plugin_host host/mimu_plugin_host.cpp)
set_target_properties(mimu_plugin_host PROPERTIES OUTPUT_NAME mimu-plugin-host
  RUNTIME_OUTPUT_DIRECTORY "${CMAKE_BINARY_DIR}/apps/mimu")
target_link_libraries(mimu_plugin_host PRIVATE mimu_hub_plugins mimu_warnings)
install(TARGETS mimu_plugin_host RUNTIME DESTINATION bin)
# Where the hub finds it in the build tree when it runs from elsewhere (tests).
target_compile_definitions(mimu_hub_plugins PRIVATE
  MIMU_PLUGIN_HOST_BUILD_PATH="$<TARGET_FILE:mimu_plugin_host>")
add_dependencies(mimu_plugins mimu_plugin_host)
add_dependencies(mimu_cli mimu_plugin_host)
