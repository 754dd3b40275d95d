# The incise command line: parses arguments and calls the modules.
add_executable(incise main.cpp)
target_link_libraries(incise PRIVATE incise_scenarios CLI11::CLI11)
incise_warnings(incise)
