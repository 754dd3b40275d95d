# A class's scenario: the default incision (40 mm along x at y = 0 across the skin pad, 4 mm
# deep, the vessel below it a no-go structure) with the pass criteria of a course, for
# `incise score-class`. Each trainee's recorded trajectory (the .csv and .json files beside it) replaces
# instruments[0]'s file; the recordings are in the tracker's frame, registered here.
#
# The tissue is rigid (no physics section): accuracy is measured in rest coordinates, so the
# tissue's response does not change a score, and a class scores in seconds a trainee.
name: class
description: Straight 40 mm incision, 4 mm deep, across the skin pad, scored against a course's criteria.

volume:
  source: phantom:skin-pad?spacing=0.5
  crop: auto
  margin_mm: 4

tissues:
  - name: vessel
    range: [200, 3000]
    no_go: true
  - name: fat
    range: [-300, -30]
  - name: skin
    iso: -500

simulation:
  spacing_mm: 1
  dt: 0.016666666666666666      # 60 steps per second
  duration: 9.5                 # the slowest built-in trainee takes 9 s

instruments:
  - name: scalpel
    blade: {length_mm: 20}
    trajectory:
      file: expert.csv
      units: mm
      jitter_mm: 0.1
      registration:             # tracker to world: 90 degrees about z, then (100, 50, -200) mm
        matrix: [[0, -1, 0, 100], [1, 0, 0, 50], [0, 0, 1, -200], [0, 0, 0, 1]]

target:
  path: [[-20, 0, 0], [20, 0, 0]]
  depth_mm: 4
  tolerance_mm: 1

cut:
  mode: split

render:
  width: 320
  height: 240
  fps: 2
  camera: {eye: [0, -52, 38], target: [0, 0, -4], up: [0, 0, 1], fov_deg: 40}   # the pad fills the frame

criteria:
  - {name: on line (every station within 2 mm), metric: cut.accuracy.profile.lateral_deviation_mm, max_abs: 2}
  - {name: depth within 1 mm, metric: cut.accuracy.profile.depth_error_mm, max_abs: 1}
  - {name: no no-go structure touched, metric: cut.accuracy.no_go.touched, equals: false}
  - {name: done within 8 s, metric: kinematics.time_s, max: 8}
