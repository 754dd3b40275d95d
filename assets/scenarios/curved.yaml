# A curved incision on the skin-pad phantom: a 44 mm arc of radius 28 mm (centre (0, -20)),
# 4 mm deep, cut with smooth interpolation. The blade's plane follows the arc: its normal is the
# arc's radial direction at each keyframe, slerped between them.
name: curved
description: Arc incision of radius 28 mm, 4 mm deep, with a smoothly interpolated blade path.

volume:
  source: phantom:skin-pad?spacing=0.5
  crop: none

tissues:
  - {name: vessel, range: [200, 3000], no_go: true, material: vessel}
  - {name: fat, range: [-300, -30], material: fat}
  - {name: skin, iso: -500, material: {preset: skin, prestrain: [0.05, 0.05, 0]}}

simulation:
  spacing_mm: 1
  duration: 7.4                 # plunge 1 s, arc 4.4 s at 10 mm/s, withdraw 1 s, 1 s settling
  substeps: 1
  iterations: 3
  physics:
    cluster_radius_mm: 12
    pins:
      - {plane: {point: [0, 0, -23], normal: [0, 0, 1]}, side: negative}
      - {box: [-41, -31, -26, -37, 31, 1]}
      - {box: [37, -31, -26, 41, 31, 1]}

instruments:
  - name: scalpel
    blade: {length_mm: 20}
    trajectory:
      interpolation: smooth     # Hermite with limited tangents: never below z = -4
      keyframes:
        - {t: 0.0,  tip: [-19.8, -0.2, 6], direction: [0, 0, -1], normal: [-0.7071, 0.7071, 0]}
        - {t: 1.0,  tip: [-19.8, -0.2, -4]}
        - {t: 1.55, tip: [-15.56, 3.28, -4], direction: [0, 0, -1], normal: [-0.5556, 0.8315, 0]}
        - {t: 2.1,  tip: [-10.72, 5.87, -4], direction: [0, 0, -1], normal: [-0.3827, 0.9239, 0]}
        - {t: 2.65, tip: [-5.46, 7.46, -4],  direction: [0, 0, -1], normal: [-0.1951, 0.9808, 0]}
        - {t: 3.2,  tip: [0, 8, -4],         direction: [0, 0, -1], normal: [0, 1, 0]}
        - {t: 3.75, tip: [5.46, 7.46, -4],   direction: [0, 0, -1], normal: [0.1951, 0.9808, 0]}
        - {t: 4.3,  tip: [10.72, 5.87, -4],  direction: [0, 0, -1], normal: [0.3827, 0.9239, 0]}
        - {t: 4.85, tip: [15.56, 3.28, -4],  direction: [0, 0, -1], normal: [0.5556, 0.8315, 0]}
        - {t: 5.4,  tip: [19.8, -0.2, -4],   direction: [0, 0, -1], normal: [0.7071, 0.7071, 0]}
        - {t: 6.4,  tip: [19.8, -0.2, 6]}

target:
  path:
    - [-19.8, -0.2, 0]
    - [-15.56, 3.28, 0]
    - [-10.72, 5.87, 0]
    - [-5.46, 7.46, 0]
    - [0, 8, 0]
    - [5.46, 7.46, 0]
    - [10.72, 5.87, 0]
    - [15.56, 3.28, 0]
    - [19.8, -0.2, 0]
  depth_mm: 4
  tolerance_mm: 1

render:
  width: 640
  height: 480
  fps: 10
  camera: {eye: [0, -100, 90], target: [0, 0, -5], up: [0, 0, 1], fov_deg: 40}
