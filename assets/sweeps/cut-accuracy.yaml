# Error against run time on the default scenario: cell size and cut mode. It backs the
# README's "Error against run time" table:
#   incise sweep --file assets/sweeps/cut-accuracy.yaml --out sweep-cut
# The reference is the finest run (1 mm cells, split). Frames are left out (render: null):
# they cost time but no accuracy.
scenario: ../scenarios/default.yaml
set:
  - render=null
vary:
  simulation.spacing_mm: [2, 1.5, 1]
  cut.mode: [split, snap]
