# A retractor holds the incision open: the default incision (40 mm, 4 mm deep, across the
# skin pad), and behind the blade a 10 x 10 mm retractor plate, 1 mm thick, that goes down
# into the wound at x = -5 mm once the blade has passed and then draws the +y lip aside,
# the plate ending 9 mm from the cut line (the lip gapes about 6 mm by itself). The retractor only pushes (type: retractor, its contact body); the scalpel only cuts.
name: retractor
description: The default incision, held open behind the blade by a retractor that draws one lip aside.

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

  - name: retractor
    type: retractor
    contact:
      body: [[-10, -5], [0, 5]]   # blade-local: 10 mm up from its tip, 10 mm along x
      thickness_mm: 1
      friction: 0.3
    trajectory:
      interpolation: linear
      keyframes:                # the plate upright in the x-z plane (normal along y)
        - {t: 0, tip: [-5, 0, 8], direction: [0, 0, -1], normal: [0, 1, 0]}
        - {t: 2.6, tip: [-5, 0, 8]}   # waits above the pad until the blade has passed x = -5
        - {t: 3.4, tip: [-5, 0, -3]}  # down into the wound, 3 mm deep
        - {t: 4.6, tip: [-5, 9, -3]}  # draws the +y lip aside (9 mm from the cut line)
        - {t: 6, tip: [-5, 9, -3]}    # and holds it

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
