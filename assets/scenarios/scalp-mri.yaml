# A short coronal scalp incision on the ch2 T1 MRI template (Debian package mricron-data):
# 181 x 217 x 181 voxels of 1 mm in MNI space (x = i - 90, y = j - 125, z = k - 71 mm).
#
# APPROXIMATE. Values are raw T1 intensities (0..255), not HU: air is 0, skin and subcutaneous
# tissue 50..170, cortical bone dark (13..30), brain 45..85. At iso 20 the outer surface is
# the skin; the dark skull falls partly outside, leaving a gap between the scalp shell and the
# brain (held by simulation.physics.bone_gap_mm), which is harmless for a 3 mm incision that
# stays in the scalp (about 9 mm thick here).
# The skin surface along the path was read off the volume at iso 20 (top of the head at y = 0:
# z = 99 mm at x = 0, 96.4 mm at x = +-15 mm); the surface points below are rounded to 0.1 mm.
name: scalp-mri
description: 30 mm coronal scalp incision, 3 mm deep, on the top of the ch2 T1 head template.

volume:
  source: /usr/share/mricron/templates/ch2.nii.gz
  crop: auto                    # the blade's reach and the target, plus 10 mm
  margin_mm: 10

tissues:
  - name: scalp
    iso: 20
    # Under 10 % tension along the skin wherever it faces (the direction across the skin is
    # the volume's gradient), none through it, so the incision gapes as skin does.
    material: {preset: skin, prestrain_along_surface: 0.1}

simulation:
  spacing_mm: 1
  duration: 6
  physics:
    cluster_radius_mm: 4
    # No pins: the crop's faces through the head are held 3 mm deep (simulation.physics.boundary
    # and crop_hold_mm), as the head beyond them would hold them, and the scalp's inner surface
    # where it faces the brain across the dark skull (up to 6 mm), as the skull would hold it.
    bone_gap_mm: 6

instruments:
  - name: scalpel
    blade: {length_mm: 15}
    trajectory:
      interpolation: smooth     # follows the curve of the skull, 3 mm under the skin
      keyframes:
        - {t: 0,   tip: [-15, 0, 105], rotation: [0, 0, 0]}   # upright, plane normal +y
        - {t: 1,   tip: [-15, 0, 95.0]}
        - {t: 1.5, tip: [-10, 0, 95.5]}
        - {t: 2,   tip: [-5, 0, 96.0]}
        - {t: 2.5, tip: [0, 0, 96.0]}
        - {t: 3,   tip: [5, 0, 95.5]}
        - {t: 3.5, tip: [10, 0, 94.8]}
        - {t: 4,   tip: [15, 0, 93.4]}
        - {t: 5,   tip: [15, 0, 105]}

target:
  path:
    - [-15, 0, 98.0]
    - [-10, 0, 98.5]
    - [-5, 0, 99.0]
    - [0, 0, 99.0]
    - [5, 0, 98.5]
    - [10, 0, 97.8]
    - [15, 0, 96.4]
  depth_mm: 3
  tolerance_mm: 1

render:
  width: 640
  height: 480
  every_steps: 6
  camera: {fov_deg: 35}         # the default view: along the skin normal at the target's centre
