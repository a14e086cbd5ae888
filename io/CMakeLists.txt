file(GLOB DANGERMAP_IO_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
if(DANGERMAP_IO_SOURCES)
  # PCL stays private to the few io translation units that read and write PCD/PLY.
  find_package(PCL 1.13 REQUIRED COMPONENTS common io)
  dangermap_add_library(io
    SOURCES ${DANGERMAP_IO_SOURCES}
    PUBLIC_DEPS dangermap::engine dangermap::kernels
    PRIVATE_DEPS yaml-cpp octomap octomath nlohmann_json::nlohmann_json PNG::PNG ${PCL_LIBRARIES})
  target_include_directories(dangermap_io SYSTEM PRIVATE ${PCL_INCLUDE_DIRS} ${OCTOMAP_INCLUDE_DIRS})
endif()
