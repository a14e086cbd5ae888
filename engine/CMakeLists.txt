file(GLOB DANGERMAP_ENGINE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
if(DANGERMAP_ENGINE_SOURCES)
  dangermap_add_library(engine
    SOURCES ${DANGERMAP_ENGINE_SOURCES}
    PUBLIC_DEPS dangermap::kernels Eigen3::Eigen
    PRIVATE_DEPS TBB::tbb octomap octomath)
  target_include_directories(dangermap_engine SYSTEM PRIVATE ${OCTOMAP_INCLUDE_DIRS})
  target_compile_options(dangermap_engine PRIVATE $<$<NOT:$<CONFIG:Debug>>:-O3>)
endif()
