if(NOT INCISE_WITH_RENDER)
  return()
endif()

# Everything that needs no GL, plus the renderer tests (they skip when EGL cannot load).
incise_add_test(NAME render_test
  SOURCES settings_test.cpp camera_check_test.cpp normals_test.cpp png_io_test.cpp
          png_queue_test.cpp instrument_test.cpp renderer_test.cpp test_meshes.cpp
  LIBS incise_render)

# Its own process: it checks that libEGL is never mapped when no Renderer is made, which any
# test creating a Renderer in the same process would spoil.
incise_add_test(NAME render_no_egl_test SOURCES no_egl_test.cpp LIBS incise_render)
