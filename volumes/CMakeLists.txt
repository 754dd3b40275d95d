# incise_volumes: readers into openvdb::FloatGrid, phantoms, classification, crop, resampling.
file(GLOB INCISE_VOLUMES_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(incise_volumes STATIC ${INCISE_VOLUMES_SOURCES})
target_include_directories(incise_volumes PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include
                                          PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
# OpenVDB is private: the public headers name no OpenVDB type (the grid sits behind
# src/volume_grid.h), so modules that use volumes do not compile OpenVDB's headers.
target_link_libraries(incise_volumes PUBLIC incise_base TBB::tbb
                                     PRIVATE OpenVDB::openvdb ZLIB::ZLIB)
if(INCISE_WITH_GDCM)
  target_compile_definitions(incise_volumes PRIVATE INCISE_WITH_GDCM=1)
  target_include_directories(incise_volumes PRIVATE ${GDCM_INCLUDE_DIRS})
  target_link_libraries(incise_volumes PRIVATE gdcmMSFF)
endif()
incise_warnings(incise_volumes)
