# The joint-angle hub plugin (plugin_abi.h): ISB joint angles of every frame
# from the nodes' orientations, a body model and its sensor-to-segment
# calibration (docs/body.md).
add_library(mimu_plugin_joint_angles MODULE joint_angles_plugin.cpp)
set_target_properties(mimu_plugin_joint_angles PROPERTIES OUTPUT_NAME joint_angles PREFIX ""
                      LIBRARY_OUTPUT_DIRECTORY "${MIMU_PLUGIN_DIR}"
                      CXX_VISIBILITY_PRESET hidden VISIBILITY_INLINES_HIDDEN ON)
target_link_libraries(mimu_plugin_joint_angles PRIVATE mimu mimu_warnings)
# Only mimu_plugin_entry leaves the module: the static library's symbols stay
# inside, so they cannot interpose on the host's own copy.
target_link_options(mimu_plugin_joint_angles PRIVATE -Wl,--exclude-libs,ALL)
