# incise_base: header-only error types, atomic files, base64, timing and number formatting
# that every module may use.
add_library(incise_base INTERFACE)
target_include_directories(incise_base INTERFACE ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(incise_base INTERFACE nlohmann_json::nlohmann_json)
