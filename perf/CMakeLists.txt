# Benchmarks (Google Benchmark) and side-by-side comparisons with the peers.
find_package(PCL 1.13 REQUIRED COMPONENTS common filters kdtree search)

# Micro-benchmarks: every perf/bench_*.cpp is one executable.
file(GLOB BENCH_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/bench_*.cpp)
foreach(src ${BENCH_SOURCES})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_link_libraries(${name} PRIVATE dangermap::engine dangermap::kernels dangermap::hw
                        benchmark::benchmark)
  dangermap_set_target_properties(${name})
endforeach()

# Filters: PCL CropBox, VoxelGrid and StatisticalOutlierRemoval against the point kernels.
add_executable(compare_filters compare_filters.cpp)
target_link_libraries(compare_filters PRIVATE dangermap::kernels ${PCL_LIBRARIES})
target_include_directories(compare_filters SYSTEM PRIVATE ${PCL_INCLUDE_DIRS})
dangermap_set_target_properties(compare_filters)
