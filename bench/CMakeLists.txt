# Benchmarks live in a library so that `mimu bench` runs them in-process.
file(GLOB MIMU_BENCH_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(mimu_bench_lib STATIC ${MIMU_BENCH_SOURCES})
target_link_libraries(mimu_bench_lib PUBLIC mimu benchmark::benchmark PRIVATE mimu_warnings)
target_include_directories(mimu_bench_lib PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_compile_definitions(mimu_bench_lib PRIVATE MIMU_BENCH_BROAD_DIR="${MIMU_BROAD_DIR}")
