# incise_render: EGL context (loaded at run time), GL renderer, PNG writer.
if(INCISE_WITH_RENDER)
  file(GLOB INCISE_RENDER_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
  add_library(incise_render STATIC ${INCISE_RENDER_SOURCES})
  target_include_directories(incise_render PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include
                                           PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
  target_compile_definitions(incise_render PUBLIC INCISE_WITH_RENDER=1)
  target_link_libraries(incise_render PUBLIC incise_base PRIVATE PNG::PNG ${CMAKE_DL_LIBS} Threads::Threads)
  incise_warnings(incise_render)
endif()
