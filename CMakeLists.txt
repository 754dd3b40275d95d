cmake_minimum_required(VERSION 3.22)
project(incise VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(INCISE_WITH_RENDER "Build the EGL off-screen renderer" ON)
option(INCISE_WITH_VTK "Use VTK for reference filters (flying edges) in tests and benchmarks" ON)
option(INCISE_WITH_GDCM "Read DICOM series through GDCM" ON)
option(INCISE_BUILD_TESTS "Build the GoogleTest suites" ON)
option(INCISE_BUILD_BENCH "Build the Google Benchmark suites" ON)
option(INCISE_WERROR "Treat warnings as errors" OFF)
option(INCISE_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(INCISE_BUILD_FUZZ "Build the libFuzzer targets in tests/fuzz (clang; adds ASan and UBSan)" OFF)

# CGAL's own debug checks are 5-250x slower; keep them out of every target unless asked.
add_compile_definitions($<$<NOT:$<CONFIG:Debug>>:CGAL_NDEBUG>)

set(INCISE_WARNINGS -Wall -Wextra -Wno-unused-parameter)
if(INCISE_WERROR)
  list(APPEND INCISE_WARNINGS -Werror)
endif()
# Third-party code the sanitizers skip, with the reason for each entry (clang only).
set(INCISE_SANITIZER_IGNORELIST ${PROJECT_SOURCE_DIR}/tests/sanitizer_ignorelist.txt)
if(INCISE_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer)
  if(CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    add_compile_options(-fsanitize-ignorelist=${INCISE_SANITIZER_IGNORELIST})
  endif()
  add_link_options(-fsanitize=address,undefined)
endif()
if(INCISE_BUILD_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "INCISE_BUILD_FUZZ needs clang (libFuzzer): configure with "
                        "-DCMAKE_C_COMPILER=clang -DCMAKE_CXX_COMPILER=clang++")
  endif()
  # Every module gets coverage instrumentation and the sanitizers, so that libFuzzer sees
  # the readers' branches and a bad read is reported where it happens; only the fuzz
  # targets themselves link libFuzzer's main (tests/fuzz).
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=all
                      -fno-omit-frame-pointer -fsanitize-ignorelist=${INCISE_SANITIZER_IGNORELIST})
  add_link_options(-fsanitize=address,undefined)
endif()

# TBB must come before OpenVDB and VTK, which look for it themselves.
find_package(TBB CONFIG REQUIRED)
list(APPEND CMAKE_MODULE_PATH /usr/lib/x86_64-linux-gnu/cmake/OpenVDB)
find_package(OpenVDB REQUIRED)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(CGAL REQUIRED)
find_package(ZLIB REQUIRED)
find_package(yaml-cpp REQUIRED)
find_package(CLI11 CONFIG REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(Threads REQUIRED)
if(INCISE_WITH_GDCM)
  find_package(GDCM REQUIRED)
endif()
if(INCISE_WITH_RENDER)
  find_package(PNG REQUIRED)
endif()
if(INCISE_WITH_VTK)
  find_package(VTK REQUIRED COMPONENTS CommonCore CommonDataModel FiltersCore)
endif()

# Applies the project's warning set to a target of its own.
function(incise_warnings target)
  target_compile_options(${target} PRIVATE ${INCISE_WARNINGS})
endfunction()

add_subdirectory(base)
add_subdirectory(engine)
add_subdirectory(volumes)
add_subdirectory(render)
add_subdirectory(scenarios)
add_subdirectory(app)

if(INCISE_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(INCISE_BUILD_FUZZ)
  add_subdirectory(tests/fuzz)
endif()
