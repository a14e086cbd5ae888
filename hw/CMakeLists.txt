find_package(Threads REQUIRED)
file(GLOB_RECURSE DANGERMAP_HW_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
if(DANGERMAP_HW_SOURCES)
  dangermap_add_library(hw
    SOURCES ${DANGERMAP_HW_SOURCES}
    PUBLIC_DEPS dangermap::kernels dangermap::planners Eigen3::Eigen
    PRIVATE_DEPS embree TBB::tbb Threads::Threads)
  target_compile_options(dangermap_hw PRIVATE $<$<NOT:$<CONFIG:Debug>>:-O3>)
endif()
