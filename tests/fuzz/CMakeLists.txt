# libFuzzer targets, one per volume reader and one for the scenario parser (INCISE_BUILD_FUZZ;
# .ci/fuzz builds them in build-fuzz/ and runs each for a bounded time).
#   fuzz_nifti fuzz_metaimage fuzz_nrrd fuzz_vdb fuzz_dicom fuzz_dicom_series fuzz_scenario
# fuzz_seeds writes the seed files that need the project's own writer (VDB).
foreach(name nifti metaimage nrrd vdb dicom dicom_series)
  add_executable(fuzz_${name} fuzz_${name}.cpp)
  target_link_libraries(fuzz_${name} PRIVATE incise_volumes)
  target_link_options(fuzz_${name} PRIVATE -fsanitize=fuzzer)
  incise_warnings(fuzz_${name})
endforeach()

add_executable(fuzz_scenario fuzz_scenario.cpp)
target_link_libraries(fuzz_scenario PRIVATE incise_scenarios)
target_link_options(fuzz_scenario PRIVATE -fsanitize=fuzzer)
incise_warnings(fuzz_scenario)

add_executable(fuzz_seeds fuzz_seeds.cpp)
target_link_libraries(fuzz_seeds PRIVATE incise_volumes)
incise_warnings(fuzz_seeds)
