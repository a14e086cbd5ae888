file(GLOB DANGERMAP_APP_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
if(DANGERMAP_APP_SOURCES)
  add_executable(dangermap ${DANGERMAP_APP_SOURCES})
  target_link_libraries(dangermap PRIVATE dangermap::io dangermap::engine dangermap::hw
                        dangermap::kernels nlohmann_json::nlohmann_json)
  dangermap_set_target_properties(dangermap)
  install(TARGETS dangermap RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
endif()
