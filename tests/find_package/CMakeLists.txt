# Installs dangermap into a scratch prefix and builds a tiny outside project against it with
# find_package(dangermap), linking dangermap::engine.
add_test(NAME find_package_outside_project
  COMMAND ${CMAKE_COMMAND}
    -DSOURCE_DIR=${PROJECT_SOURCE_DIR}
    -DBUILD_DIR=${PROJECT_BINARY_DIR}
    -DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/work
    -DCONSUMER_DIR=${CMAKE_CURRENT_SOURCE_DIR}/consumer
    -P ${CMAKE_CURRENT_SOURCE_DIR}/run_find_package_test.cmake)
set_tests_properties(find_package_outside_project PROPERTIES TIMEOUT 600)
