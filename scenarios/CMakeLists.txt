# incise_scenarios: scenario schema and parser, trajectories, stage planning, run loop,
# scoring, reports, sweeps.
file(GLOB INCISE_SCENARIOS_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(incise_scenarios STATIC ${INCISE_SCENARIOS_SOURCES})
target_include_directories(incise_scenarios PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include
                                            PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(incise_scenarios PUBLIC incise_engine incise_volumes
                                       PRIVATE yaml-cpp)
if(INCISE_WITH_RENDER)
  target_link_libraries(incise_scenarios PUBLIC incise_render)
endif()
target_compile_definitions(incise_scenarios PRIVATE
  INCISE_ASSETS_DIR="${PROJECT_SOURCE_DIR}/assets")
incise_warnings(incise_scenarios)
