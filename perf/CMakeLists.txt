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

# The robot model and reflex benchmarks read config/robots/ur5.urdf.
foreach(name bench_robot_model bench_reflex)
  if(TARGET ${name})
    target_link_libraries(${name} PRIVATE dangermap::planners)
    target_compile_definitions(${name} PRIVATE DANGERMAP_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  endif()
endforeach()

# Mapping: OctoMap insertPointCloud against the integrator on the same frames.
add_executable(compare_mapping compare_mapping.cpp)
target_link_libraries(compare_mapping PRIVATE dangermap::engine dangermap::hw dangermap::io
                      dangermap::kernels octomap octomath TBB::tbb nlohmann_json::nlohmann_json)
target_include_directories(compare_mapping SYSTEM PRIVATE ${OCTOMAP_INCLUDE_DIRS})
dangermap_set_target_properties(compare_mapping)

# Filters: PCL CropBox, VoxelGrid and StatisticalOutlierRemoval against the point kernels.
add_executable(compare_filters compare_filters.cpp)
target_link_libraries(compare_filters PRIVATE dangermap::kernels ${PCL_LIBRARIES})
target_include_directories(compare_filters SYSTEM PRIVATE ${PCL_INCLUDE_DIRS})
dangermap_set_target_properties(compare_filters)

# Planning: dangermap's planner against OMPL RRT-Connect + fcl::OcTree and OMPL BiTRRT.
find_package(ompl REQUIRED)
add_executable(compare_planning compare_planning.cpp)
target_link_libraries(compare_planning PRIVATE dangermap::planners dangermap::engine ${OMPL_LIBRARIES})
target_include_directories(compare_planning SYSTEM PRIVATE ${OMPL_INCLUDE_DIRS})
target_compile_definitions(compare_planning PRIVATE DANGERMAP_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
dangermap_set_target_properties(compare_planning)

# The comparison programs and benchmarks also run in the test suite, on tiny inputs, so that
# they cannot rot.
if(DANGERMAP_BUILD_TESTS)
  foreach(prog compare_mapping compare_filters compare_planning)
    if(TARGET ${prog})
      add_test(NAME perf_${prog}_tiny COMMAND ${prog} --tiny)
      set_tests_properties(perf_${prog}_tiny PROPERTIES TIMEOUT 900)
    endif()
  endforeach()
  foreach(src ${BENCH_SOURCES})
    get_filename_component(name ${src} NAME_WE)
    add_test(NAME perf_${name}_tiny COMMAND ${name} --benchmark_min_time=0.001)
    set_tests_properties(perf_${name}_tiny PROPERTIES TIMEOUT 900)
  endforeach()
endif()
