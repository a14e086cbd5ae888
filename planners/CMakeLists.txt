file(GLOB DANGERMAP_PLANNERS_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
dangermap_add_library(planners
  SOURCES ${DANGERMAP_PLANNERS_SOURCES}
  PUBLIC_DEPS dangermap::engine Eigen3::Eigen
  PRIVATE_DEPS urdfdom::urdfdom_model)
