incise_add_test(NAME scoring_test SOURCES scoring_test.cpp LIBS incise_scenarios)
incise_add_test(NAME scenario_test SOURCES scenario_test.cpp LIBS incise_scenarios)
incise_add_test(NAME trajectory_test SOURCES trajectory_test.cpp LIBS incise_scenarios)
