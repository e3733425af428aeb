# The mimu library: one folder per layer (see docs/ARCHITECTURE in README).
file(GLOB_RECURSE MIMU_SOURCES CONFIGURE_DEPENDS
     ${CMAKE_CURRENT_SOURCE_DIR}/math/*.cpp
     ${CMAKE_CURRENT_SOURCE_DIR}/sensor/*.cpp
     ${CMAKE_CURRENT_SOURCE_DIR}/fusion/*.cpp
     ${CMAKE_CURRENT_SOURCE_DIR}/io/*.cpp
     ${CMAKE_CURRENT_SOURCE_DIR}/eval/*.cpp
     ${CMAKE_CURRENT_SOURCE_DIR}/plot/*.cpp
     ${CMAKE_CURRENT_SOURCE_DIR}/calib/*.cpp
     ${CMAKE_CURRENT_SOURCE_DIR}/sim/*.cpp
     ${CMAKE_CURRENT_SOURCE_DIR}/exp/*.cpp
     ${CMAKE_CURRENT_SOURCE_DIR}/hub/*.cpp
     ${CMAKE_CURRENT_SOURCE_DIR}/body/*.cpp
     ${CMAKE_CURRENT_SOURCE_DIR}/net/*.cpp)

add_library(mimu STATIC ${MIMU_SOURCES})
add_library(mimu::mimu ALIAS mimu)
target_include_directories(mimu PUBLIC
  $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:include>)
target_include_directories(mimu PRIVATE ${HDF5_INCLUDE_DIRS})
target_link_libraries(mimu
  PUBLIC Eigen3::Eigen fmt::fmt nlohmann_json::nlohmann_json
  PRIVATE hdf5::hdf5 $<BUILD_INTERFACE:mimu_warnings>)
target_compile_definitions(mimu PRIVATE ${HDF5_C_DEFINITIONS})
# MQTT for publishing hub streams and `mimu collect` (Debian libmosquitto-dev).
find_library(MOSQUITTO_LIBRARY mosquitto REQUIRED)
find_path(MOSQUITTO_INCLUDE_DIR mosquitto.h REQUIRED)
target_include_directories(mimu PRIVATE ${MOSQUITTO_INCLUDE_DIR})
target_link_libraries(mimu PRIVATE ${MOSQUITTO_LIBRARY})
