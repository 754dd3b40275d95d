incise_add_test(NAME base_test SOURCES format_test.cpp stopwatch_test.cpp LIBS incise_base)
