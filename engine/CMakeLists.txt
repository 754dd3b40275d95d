# incise_engine: topology (G-map), mesher, body, solver, cutter, collision.
# CGAL's headers are included only by the sources named *_gmap*.cpp and gmap.cpp.
file(GLOB INCISE_ENGINE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(incise_engine STATIC ${INCISE_ENGINE_SOURCES})
target_include_directories(incise_engine PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include
                                         PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(incise_engine PUBLIC incise_base Eigen3::Eigen TBB::tbb
                                    PRIVATE CGAL::CGAL)
incise_warnings(incise_engine)
