incise_add_test(NAME volumes_readers_test
  SOURCES volume_io_test.cpp nifti_reader_test.cpp metaimage_reader_test.cpp
          nrrd_reader_test.cpp dicom_reader_test.cpp vdb_io_test.cpp isolate_test.cpp
  LIBS incise_volumes OpenVDB::openvdb ZLIB::ZLIB)
incise_add_test(NAME volumes_processing_test
  SOURCES phantom_test.cpp field_test.cpp inspect_test.cpp
  LIBS incise_volumes OpenVDB::openvdb ZLIB::ZLIB)
incise_add_test(NAME volumes_realdata_test
  SOURCES realdata_test.cpp
  LIBS incise_volumes OpenVDB::openvdb ZLIB::ZLIB
  LABELS realdata)

# The volumes tests look at the grids themselves, through the private volume_grid.h.
foreach(t volumes_readers_test volumes_processing_test volumes_realdata_test)
  target_include_directories(${t} PRIVATE ${PROJECT_SOURCE_DIR}/volumes/src)
endforeach()
