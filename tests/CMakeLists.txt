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
    LIBS dangermap::engine octomap TBB::tbb)
  target_include_directories(test_engine SYSTEM PRIVATE ${OCTOMAP_INCLUDE_DIRS})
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
