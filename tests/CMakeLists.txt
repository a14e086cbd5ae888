# One GoogleTest executable per module, mirroring the source tree.
find_package(PCL 1.13 REQUIRED COMPONENTS common filters kdtree search)

file(GLOB KERNELS_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/kernels/*.cpp)
if(KERNELS_TESTS)
  dangermap_add_test(test_kernels SOURCES ${KERNELS_TESTS}
    LIBS dangermap::kernels octomap embree TBB::tbb ${PCL_LIBRARIES})
  target_include_directories(test_kernels SYSTEM PRIVATE ${PCL_INCLUDE_DIRS} ${OCTOMAP_INCLUDE_DIRS})
endif()

file(GLOB ENGINE_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/engine/*.cpp)
if(ENGINE_TESTS)
  dangermap_add_test(test_engine SOURCES ${ENGINE_TESTS}
    LIBS dangermap::engine dangermap::hw dangermap::io octomap TBB::tbb)
  target_include_directories(test_engine SYSTEM PRIVATE ${OCTOMAP_INCLUDE_DIRS})
endif()

file(GLOB PLANNERS_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/planners/*.cpp)
if(PLANNERS_TESTS)
  dangermap_add_test(test_planners SOURCES ${PLANNERS_TESTS} LIBS dangermap::planners)
  # The planners' internal headers (path_smoothing.hpp), for tests of their steps.
  target_include_directories(test_planners PRIVATE ${PROJECT_SOURCE_DIR}/planners/src)
endif()

file(GLOB HW_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/hw/*.cpp)
if(HW_TESTS)
  dangermap_add_test(test_hw SOURCES ${HW_TESTS} LIBS dangermap::hw)
endif()

file(GLOB IO_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/io/*.cpp)
if(IO_TESTS)
  dangermap_add_test(test_io SOURCES ${IO_TESTS} LIBS dangermap::io octomap)
  target_include_directories(test_io SYSTEM PRIVATE ${OCTOMAP_INCLUDE_DIRS})
endif()

if(TARGET dangermap_engine)
  add_subdirectory(find_package)
endif()

# The dangermap command end to end.
if(TARGET dangermap)
  dangermap_add_test(test_apps SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/apps/test_map_command.cpp
    ${CMAKE_CURRENT_SOURCE_DIR}/apps/test_experiments_command.cpp
    LIBS octomap octomath nlohmann_json::nlohmann_json)
  target_include_directories(test_apps SYSTEM PRIVATE ${OCTOMAP_INCLUDE_DIRS})
  target_compile_definitions(test_apps PRIVATE DANGERMAP_APP="$<TARGET_FILE:dangermap>")
  add_dependencies(test_apps dangermap)
endif()

# `dangermap robot` and `dangermap sim robot-server` against a simulated UR5 on loopback.
if(TARGET dangermap)
  dangermap_add_test(test_robot_apps SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/apps/test_robot_command.cpp
    LIBS dangermap::hw)
  target_compile_definitions(test_robot_apps PRIVATE DANGERMAP_APP="$<TARGET_FILE:dangermap>")
  add_dependencies(test_robot_apps dangermap)
endif()
