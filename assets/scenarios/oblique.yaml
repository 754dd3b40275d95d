# An off-lattice incision on the skin-pad phantom: 40 mm long, 3.3 mm deep, on a path at
# 20 degrees to the lattice's x axis. Neither the depth (not a multiple of the cell size) nor
# the direction lines up with the cells, so the cut's floor and both its ends lie inside
# cells, which shows how closely the achieved cut follows the blade.
#
# The pad (volumes/phantom.h) is 80 x 60 x 25 mm, skin top at z = 0, centred on x = y = 0;
# its vessel runs along x under y = 0 at z = -10.5 mm, well below this cut.
name: oblique
description: Straight 40 mm incision, 3.3 mm deep, at 20 degrees to the lattice axes, across the skin pad.

volume:
  source: phantom:skin-pad?spacing=0.5
  crop: none

tissues:
  - {name: vessel, range: [200, 3000], no_go: true, material: vessel}
  - {name: fat, range: [-300, -30], material: fat}
  - {name: skin, iso: -500, material: {preset: skin, prestrain: [0.2, 0.2, 0]}}

simulation:
  spacing_mm: 1
  dt: 0.016666666666666666      # 60 steps per second
  steps: 360                    # 6 s: plunge 1 s, cut 4 s, withdraw 1 s
  substeps: 1
  iterations: 3
  gravity: [0, 0, -9810]
  physics:
    cluster_radius_mm: 12
    pins:
      - {plane: {point: [-38, 0, 0], normal: [1, 0, 0]}, side: negative}
      - {plane: {point: [38, 0, 0], normal: [1, 0, 0]}, side: positive}
      - {plane: {point: [0, -28, 0], normal: [0, 1, 0]}, side: negative}
      - {plane: {point: [0, 28, 0], normal: [0, 1, 0]}, side: positive}
      - {plane: {point: [0, 0, -23], normal: [0, 0, 1]}, side: negative}

instruments:
  - name: scalpel
    type: scalpel
    blade: {length_mm: 20}
    trajectory:
      interpolation: linear
      keyframes:                # upright, the blade's plane along the path (20 degrees from x)
        - {t: 0, tip: [-18.794, -6.840, 8], direction: [0, 0, -1], normal: [-0.342020, 0.939693, 0]}
        - {t: 1, tip: [-18.794, -6.840, -3.3]}
        - {t: 5, tip: [18.794, 6.840, -3.3]}
        - {t: 6, tip: [18.794, 6.840, 8]}

target:
  path: [[-18.794, -6.840, 0], [18.794, 6.840, 0]]
  depth_mm: 3.3
  tolerance_mm: 1

cut:
  mode: split

render:
  width: 640
  height: 480
  every_steps: 6
  camera: {eye: [0, -110, 80], target: [0, 0, -5], up: [0, 0, 1], fov_deg: 40}
  background: [0.08, 0.08, 0.1]
  samples: 4
  color_mode: tissue

report:
  html: true
  key_frames: true
