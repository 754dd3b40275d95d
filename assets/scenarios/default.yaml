# The default scenario: a straight 40 mm incision, 4 mm deep, across the skin-pad phantom.
#
# The pad (volumes/phantom.h) is 80 x 60 x 25 mm, skin top at z = 0, centred on x = y = 0:
# 2 mm of dermis (+40 HU) over 6 mm of fat (-100 HU) over muscle (+50 HU), with a
# contrast-filled vessel (+300 HU, radius 2 mm) running along x under y = 0 at z = -10.5 mm,
# straight below the planned cut: its top is 4.5 mm below the incision's floor.
#
# Classification is by value on a smooth, noisy field, so it is approximate: partial-volume
# samples on a boundary fall into whichever range holds their blended value, and muscle
# (+50 HU) cannot be told from dermis (+40 HU) at 10 HU noise, so both are "skin" here.
name: default
description: Straight 40 mm incision, 4 mm deep, across the skin pad; the vessel below is a no-go structure.

volume:
  source: phantom:skin-pad?spacing=0.5
  crop: none                    # the whole pad, so the pinned borders below are real borders

tissues:
  - name: vessel
    range: [200, 3000]          # contrast, +300 HU
    no_go: true                 # named like a preset: the vessel material (500 kPa)
  - name: fat
    range: [-300, -30]          # subcutaneous fat, -100 HU; the fat preset (3 kPa)
  - name: skin                  # listed last: everything >= -500 HU not claimed above
    iso: -500                   # the outer surface, half way from air (-1000) to dermis (+40)
    material:
      preset: skin              # 100 kPa, Poisson ratio 0.45, 1100 kg/m^3, 10 Pa s
      prestrain: [0.2, 0.2, 0]  # under tension along the skin (in vivo 10-20 %), not through it

simulation:
  spacing_mm: 1
  dt: 0.016666666666666666      # 60 steps per second
  steps: 360                    # 6 s: plunge 1 s, cut 4 s, withdraw 1 s
  # Implicit steps: one substep is stable at any stiffness; the iterations set how close each
  # step comes to the converged answer (the report's stability.residual says how close).
  substeps: 1
  iterations: 3
  gravity: [0, 0, -9810]
  physics:
    cluster_radius_mm: 12        # the discretisation of the energy: smaller clusters bend more truly and cost more iterations
    pins:                       # the pad's sides and bottom are held, as on a training board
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
      keyframes:                # the blade held upright (edge straight down), cutting along +x
        - {t: 0, tip: [-20, 0, 8], direction: [0, 0, -1], normal: [0, 1, 0]}
        - {t: 1, tip: [-20, 0, -4]}   # plunge to 4 mm; orientation carries over
        - {t: 5, tip: [20, 0, -4]}    # 40 mm at 10 mm/s
        - {t: 6, tip: [20, 0, 8]}     # withdraw

target:
  path: [[-20, 0, 0], [20, 0, 0]]
  depth_mm: 4
  tolerance_mm: 1

cut:
  mode: split

render:
  width: 640
  height: 480
  every_steps: 6                # 10 frames per second of simulated time
  camera: {eye: [0, -110, 80], target: [0, 0, -5], up: [0, 0, 1], fov_deg: 40}
  background: [0.08, 0.08, 0.1]
  samples: 4
  color_mode: tissue

report:
  html: true
  key_frames: true
