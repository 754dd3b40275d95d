# Forceps lift a lip of the default incision (40 mm, 4 mm deep, across the skin pad): once the
# blade has passed x = -15 mm, the jaws (4 mm wide, 3 mm deep, 3 mm apart) close on the +y
# lip where it lies after gaping, lift it 6 mm and draw it 3 mm aside, hold it, and let go at
# 5 s. The forceps only grasp (type: forceps, grasp); the scalpel only cuts. The report gives
# the force the forceps apply over time (instrument_forces).
name: forceps
description: The default incision, one lip grasped by forceps, lifted, held and let go.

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

  - name: forceps
    type: forceps
    grasp:
      jaws: [[-3, -2], [0, 2]]  # blade-local: 3 mm up from the tip, 4 mm wide
      depth_mm: 3               # the jaws 3 mm apart, across the lip (along the normal, y)
      close_s: 2.5
      open_s: 5.0
    trajectory:
      interpolation: linear
      keyframes:                # pointing down, the jaws closing along y
        - {t: 0, tip: [-15, 6, 12], direction: [0, 0, -1], normal: [0, 1, 0]}
        - {t: 2, tip: [-15, 6, 12]}    # waits above the pad until the blade has passed
        - {t: 2.5, tip: [-15, 6, -2.5]} # down onto the lip, the jaws from 2.5 mm deep to above the skin
        - {t: 3.5, tip: [-15, 9, 3.5]}  # lifts it 6 mm and draws it 3 mm aside
        - {t: 5, tip: [-15, 9, 3.5]}    # holds it, and lets go
        - {t: 6, tip: [-15, 9, 12]}     # withdraws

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
