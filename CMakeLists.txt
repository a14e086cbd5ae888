cmake_minimum_required(VERSION 3.22)
project(dangermap VERSION 0.1.0 LANGUAGES CXX)

# Release by default: dangermap is a performance-focused engine.
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(DANGERMAP_BUILD_TESTS "Build the GoogleTest suites" ON)
option(DANGERMAP_BUILD_PERF "Build benchmarks and peer comparisons" ON)
option(DANGERMAP_WERROR "Treat warnings as errors" OFF)
set(DANGERMAP_SANITIZE "" CACHE STRING "Sanitizer build: address (ASan+UBSan), undefined, thread, or empty")
set_property(CACHE DANGERMAP_SANITIZE PROPERTY STRINGS "" address undefined thread)

set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)
set(CMAKE_LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)
set(CMAKE_ARCHIVE_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

list(APPEND CMAKE_MODULE_PATH ${CMAKE_CURRENT_SOURCE_DIR}/cmake)
include(DangermapHelpers)
include(GNUInstallDirs)

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(TBB REQUIRED)
find_package(embree 3 REQUIRED)
find_package(octomap REQUIRED)
find_package(yaml-cpp REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(PNG REQUIRED)
find_package(urdfdom REQUIRED)

add_subdirectory(kernels)
add_subdirectory(engine)
add_subdirectory(planners)
add_subdirectory(hw)
add_subdirectory(io)
add_subdirectory(apps)

if(DANGERMAP_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  include(GoogleTest)
  add_subdirectory(tests)
endif()

if(DANGERMAP_BUILD_PERF)
  find_package(benchmark REQUIRED)
  add_subdirectory(perf)
endif()

# Installation: headers, libraries and an exported CMake package so that another project can
# find_package(dangermap) and link dangermap::engine.
include(CMakePackageConfigHelpers)
install(EXPORT dangermapTargets NAMESPACE dangermap:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/dangermap)
configure_package_config_file(cmake/dangermapConfig.cmake.in
  ${CMAKE_CURRENT_BINARY_DIR}/dangermapConfig.cmake
  INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/dangermap)
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/dangermapConfigVersion.cmake
  COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/dangermapConfig.cmake
  ${CMAKE_CURRENT_BINARY_DIR}/dangermapConfigVersion.cmake
  DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/dangermap)
install(DIRECTORY config/ DESTINATION ${CMAKE_INSTALL_DATADIR}/dangermap/config)
