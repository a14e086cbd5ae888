find_package(ompl REQUIRED)
find_package(fcl REQUIRED)

file(GLOB DANGERMAP_PLANNERS_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
dangermap_add_library(planners
  SOURCES ${DANGERMAP_PLANNERS_SOURCES}
  PUBLIC_DEPS dangermap::engine Eigen3::Eigen
  PRIVATE_DEPS urdfdom::urdfdom_model fcl octomap ${OMPL_LIBRARIES})
# OMPL and FCL stay out of the public headers (pimpl).
target_include_directories(dangermap_planners SYSTEM PRIVATE ${OMPL_INCLUDE_DIRS}
                           ${OCTOMAP_INCLUDE_DIRS})
