# End-to-end tests of the incise command line (they run the built binary) and of the
# scenario runner on small scenes.
incise_add_test(NAME app_test SOURCES main_test.cpp run_test.cpp sweep_test.cpp LIBS incise_base nlohmann_json::nlohmann_json)
target_compile_definitions(app_test PRIVATE INCISE_BIN="$<TARGET_FILE:incise>" INCISE_ASSETS="${PROJECT_SOURCE_DIR}/assets")
add_dependencies(app_test incise)

# Its own process: it checks that a run without a render section never maps libEGL, which
# anything else loading EGL in the same process would spoil.
incise_add_test(NAME app_no_egl_test SOURCES no_egl_run_test.cpp LIBS incise_scenarios)

# `incise score-class` on the built-in class (assets/class): the five trainees, about half a minute.
incise_add_test(NAME score_class_test SOURCES score_class_test.cpp LIBS incise_base nlohmann_json::nlohmann_json)
target_compile_definitions(score_class_test PRIVATE INCISE_BIN="$<TARGET_FILE:incise>" INCISE_ASSETS="${PROJECT_SOURCE_DIR}/assets")
add_dependencies(score_class_test incise)
