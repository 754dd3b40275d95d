find_package(GTest REQUIRED)
include(GoogleTest)

# Real volumes beside the checkout (../shared/data); tests labelled "realdata" read them.
set(INCISE_SHARED_DATA "${PROJECT_SOURCE_DIR}/../shared/data" CACHE PATH "Real test volumes")

# Adds one GoogleTest executable and registers its tests with CTest.
#   incise_add_test(NAME name SOURCES a.cpp b.cpp LIBS libs... [LABELS l...])
function(incise_add_test)
  cmake_parse_arguments(T "" "NAME" "SOURCES;LIBS;LABELS" ${ARGN})
  add_executable(${T_NAME} ${T_SOURCES})
  file(MAKE_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR}/tmp)
  target_link_libraries(${T_NAME} PRIVATE ${T_LIBS} GTest::gtest_main)
  target_compile_definitions(${T_NAME} PRIVATE
    INCISE_SHARED_DATA="${INCISE_SHARED_DATA}"
    INCISE_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    INCISE_TEST_TMP="${CMAKE_CURRENT_BINARY_DIR}/tmp")
  incise_warnings(${T_NAME})
  # One label per test executable: gtest_discover_tests writes a label list unquoted into
  # set_tests_properties, which keeps only its first entry. Tests without a label are "unit".
  if(T_LABELS)
    list(GET T_LABELS 0 label)
  else()
    set(label unit)
  endif()
  gtest_discover_tests(${T_NAME} DISCOVERY_TIMEOUT 120 PROPERTIES LABELS ${label})
endfunction()

file(MAKE_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR}/tmp)
foreach(module base engine volumes render scenarios app reference)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${module}/CMakeLists.txt)
    add_subdirectory(${module})
  endif()
endforeach()
if(INCISE_BUILD_BENCH AND EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/bench/CMakeLists.txt)
  add_subdirectory(bench)
endif()

# End to end: assets/deploy/slurm/submit.sh on a one-node Slurm cluster that the script starts
# (needs root and Debian's slurm-wlm and munge; skips with 77 where they are missing).
add_test(NAME SlurmSweep
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/deploy/slurm_test.sh $<TARGET_FILE:incise>)
set_tests_properties(SlurmSweep PROPERTIES SKIP_RETURN_CODE 77 LABELS slurm TIMEOUT 600)
