file(GLOB DANGERMAP_IO_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
if(DANGERMAP_IO_SOURCES)
  # PCL stays private to the few io translation units that read and write PCD/PLY.
  # Debian's VTK 9.1 (pulled in by PCL io) links MPI::MPI_C without finding MPI itself;
  # FindMPI's C component needs the C language enabled.
  enable_language(C)
  find_package(MPI REQUIRED COMPONENTS C)
  find_package(PCL 1.13 REQUIRED COMPONENTS common io)
  find_package(BZip2 REQUIRED)
  dangermap_add_library(io
    SOURCES ${DANGERMAP_IO_SOURCES}
    PUBLIC_DEPS dangermap::engine dangermap::kernels dangermap::hw
    PRIVATE_DEPS yaml-cpp octomap octomath nlohmann_json::nlohmann_json PNG::PNG BZip2::BZip2
                 ${PCL_LIBRARIES})
  target_include_directories(dangermap_io SYSTEM PRIVATE ${PCL_INCLUDE_DIRS} ${OCTOMAP_INCLUDE_DIRS})
endif()
