# A tiny outside project that uses an installed dangermap through its CMake package.
cmake_minimum_required(VERSION 3.22)
project(dangermap_consumer LANGUAGES CXX)
find_package(dangermap REQUIRED)
add_executable(consumer main.cpp)
target_link_libraries(consumer PRIVATE dangermap::engine)
