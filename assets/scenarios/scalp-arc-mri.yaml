# A curved scalp incision over the left temple of the ch2 T1 MRI template (Debian package
# mricron-data): 181 x 217 x 181 voxels of 1 mm in MNI space (x = i - 90, y = j - 125,
# z = k - 71 mm; x < 0 is the left side). An arc of radius 20 mm about (y, z) = (0, 30) from
# 140 to 40 degrees (35 mm), 3 mm deep, cut from the side: the blade points along +x, into
# the head, and its plane turns with the arc (its normal is the arc's radial direction).
#
# APPROXIMATE. Values are raw T1 intensities (see scalp-mri.yaml). Here the scalp and the
# temporal muscle under it are 11 to 13 mm thick at iso 20, over the dark skull. The skin along
# the arc was read off the volume at iso 20 (trilinear, marching along +x), rounded to 0.1 mm.
name: scalp-arc-mri
description: 35 mm arc incision, 3 mm deep, on the side of the head (left temple) of a T1 MRI.

volume:
  source: /usr/share/mricron/templates/ch2.nii.gz
  crop: auto                    # the blade's reach and the target, plus 10 mm
  margin_mm: 10

tissues:
  - name: scalp
    iso: 20
    material: {preset: skin, prestrain_along_surface: 0.1}

simulation:
  spacing_mm: 1
  duration: 7                   # plunge 1 s, arc 4 s, withdraw 1 s, 1 s settling
  physics:
    cluster_radius_mm: 4
    # No pins: crop faces through the head are held, and the scalp's inner surface across the
    # dark skull (bone_gap_mm), as the head would hold them.
    bone_gap_mm: 6

instruments:
  - name: scalpel
    blade: {length_mm: 15}
    trajectory:
      interpolation: smooth
      keyframes:
        - {t: 0,   tip: [-89.2, -15.32, 42.86], direction: [1, 0, 0], normal: [0, -0.7660, 0.6428]}
        - {t: 1,   tip: [-76.2, -15.32, 42.86]}
        - {t: 1.1, tip: [-76.2, -15.32, 42.86]}  # a pause at depth: the arc starts level
        - {t: 1.5, tip: [-75.1, -12.18, 45.87], direction: [1, 0, 0], normal: [0, -0.6088, 0.7934]}
        - {t: 2.0, tip: [-73.8, -8.45, 48.13], direction: [1, 0, 0], normal: [0, -0.4226, 0.9063]}
        - {t: 2.5, tip: [-72.7, -4.33, 49.53], direction: [1, 0, 0], normal: [0, -0.2164, 0.9763]}
        - {t: 3.0, tip: [-72.3, 0.00, 50.00], direction: [1, 0, 0], normal: [0, 0.0000, 1.0000]}
        - {t: 3.5, tip: [-72.2, 4.33, 49.53], direction: [1, 0, 0], normal: [0, 0.2164, 0.9763]}
        - {t: 4.0, tip: [-72.0, 8.45, 48.13], direction: [1, 0, 0], normal: [0, 0.4226, 0.9063]}
        - {t: 4.5, tip: [-72.1, 12.18, 45.87], direction: [1, 0, 0], normal: [0, 0.6088, 0.7934]}
        - {t: 5.0, tip: [-72.2, 15.32, 42.86], direction: [1, 0, 0], normal: [0, 0.7660, 0.6428]}
        - {t: 6,   tip: [-85.2, 15.32, 42.86]}

target:
  path:
    - [-79.2, -15.3, 42.9]
    - [-79.0, -14.4, 43.9]
    - [-78.4, -13.4, 44.9]
    - [-78.1, -12.3, 45.8]
    - [-77.9, -11.2, 46.6]
    - [-77.2, -10.0, 47.3]
    - [-76.9, -8.8, 48.0]
    - [-76.4, -7.5, 48.5]
    - [-76.0, -6.2, 49.0]
    - [-75.7, -4.8, 49.4]
    - [-75.5, -3.5, 49.7]
    - [-75.4, -2.1, 49.9]
    - [-75.4, -0.7, 50.0]
    - [-75.3, 0.7, 50.0]
    - [-75.3, 2.1, 49.9]
    - [-75.2, 3.5, 49.7]
    - [-75.2, 4.8, 49.4]
    - [-75.1, 6.2, 49.0]
    - [-75.1, 7.5, 48.5]
    - [-75.1, 8.8, 48.0]
    - [-75.1, 10.0, 47.3]
    - [-75.0, 11.2, 46.6]
    - [-75.1, 12.3, 45.8]
    - [-75.1, 13.4, 44.9]
    - [-75.2, 14.4, 43.9]
    - [-75.2, 15.3, 42.9]
  depth_mm: 3
  depth_direction: [1, 0, 0]
  tolerance_mm: 1

render:
  width: 640
  height: 480
  every_steps: 6
  camera: {fov_deg: 35}         # the default view: along the skin normal at the target's centre
