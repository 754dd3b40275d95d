# A wedge excision on the skin-pad phantom: two inclined cuts meet 4.4 mm below the skin
# along y = 0 (a V in cross-section, 6 mm wide at the surface, x from -15 to 15 mm), two
# upright cuts close its triangular ends, and the freed wedge is removed.
#
# The blade enters and leaves each inclined cut along its own edge line, which sweeps no
# area, so it cuts only where planned. Between cuts it travels with its tip 3 mm above the skin.
# There is no target section: the planned surface here is a V, which a path plus one depth
# direction cannot describe; the report scores the cut against the blade's sweep.
name: excision
description: Wedge excision 30 mm long, 6 mm wide and 4.4 mm deep, removed once cut free.

volume:
  source: phantom:skin-pad?spacing=0.5
  crop: none

tissues:
  - {name: vessel, range: [200, 3000], no_go: true, material: vessel}
  - {name: fat, range: [-300, -30], material: fat}
  - {name: skin, iso: -500, material: {preset: skin, prestrain: [0.05, 0.05, 0]}}

simulation:
  spacing_mm: 1
  duration: 25
  substeps: 1
  iterations: 3
  physics:
    cluster_radius_mm: 12
    pins:
      - {plane: {point: [0, 0, -23], normal: [0, 0, 1]}, side: negative}

instruments:
  - name: scalpel
    blade: {length_mm: 20}
    trajectory:
      interpolation: linear
      keyframes:
        # Cut A: edge tilted towards +y (direction (0, 0.6, -0.8)), from y = -3 at the skin
        # down to y = 0.3, z = -4.4, just past the V's bottom so the two cuts cross.
        - {t: 0,    tip: [-15.5, -5.7, 3.6], direction: [0, 0.6, -0.8], normal: [0, 0.8, 0.6]}
        - {t: 1,    tip: [-15.5, 0.3, -4.4]}
        - {t: 4.1,  tip: [15.5, 0.3, -4.4]}
        - {t: 5.1,  tip: [15.5, -5.7, 3.6]}
        # Cut B, the mirror image, travelling back along -x.
        - {t: 6.6,  tip: [15.5, 5.7, 3.6], direction: [0, -0.6, -0.8], normal: [0, 0.8, -0.6]}
        - {t: 7.6,  tip: [15.5, -0.3, -4.4]}
        - {t: 10.7, tip: [-15.5, -0.3, -4.4]}
        - {t: 11.7, tip: [-15.5, 5.7, 3.6]}
        # End caps: the blade upright in the plane x = -15 (then x = 15), its tip tracing the V.
        - {t: 13.2, tip: [-15, 3.6, 0.4], direction: [0, 0, -1], normal: [1, 0, 0]}
        - {t: 13.8, tip: [-15, 0, -4.4]}
        - {t: 14.4, tip: [-15, -3.6, 0.4]}
        - {t: 15.0, tip: [-15, -3.6, 3]}
        - {t: 18.0, tip: [15, -3.6, 3]}
        - {t: 18.6, tip: [15, -3.6, 0.4]}
        - {t: 19.2, tip: [15, 0, -4.4]}
        - {t: 19.8, tip: [15, 3.6, 0.4]}
        - {t: 20.8, tip: [15, 3.6, 8]}

cut:
  mode: split
  excise:                       # the wedge lies inside this prism; pieces cut free there go
    loop: [[-15, -3, 0], [15, -3, 0], [15, 3, 0], [-15, 3, 0]]
    depth_mm: 4.5

render:
  width: 640
  height: 480
  every_steps: 10
  camera: {eye: [-40, -90, 80], target: [0, 0, -3], up: [0, 0, 1], fov_deg: 35}
  color_mode: strain
