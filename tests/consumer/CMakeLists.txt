# A project outside mimu that uses its installed CMake package (the
# package_consumer test builds it against a temporary install prefix).
cmake_minimum_required(VERSION 3.22)
project(mimu_consumer LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
find_package(mimu REQUIRED)
add_executable(consumer main.cpp)
target_link_libraries(consumer PRIVATE mimu::mimu)
