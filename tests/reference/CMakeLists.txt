# The mesher checked against a peer: VTK's flying edges on the same lattices. Only these
# tests (and the mesher benchmark) link VTK; the engine never does.
if(INCISE_WITH_VTK)
  incise_add_test(NAME flying_edges_phantom_test SOURCES flying_edges_phantom_test.cpp
                  LIBS incise_scenarios ${VTK_LIBRARIES})
  incise_add_test(NAME flying_edges_test SOURCES flying_edges_test.cpp
                  LIBS incise_scenarios ${VTK_LIBRARIES} LABELS realdata)
endif()
