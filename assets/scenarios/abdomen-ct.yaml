# A midline skin incision on the abdominal CT of TotalSegmentator (../shared/data, beside the
# repository; see its README): 122 x 101 x 112 voxels of 3 mm in HU, RAS world (y anterior, z
# superior).
#
# APPROXIMATE. At 3 mm the dermis is not resolved: under the skin surface (iso -500) lies
# subcutaneous fat (about -90 HU) some 18 mm deep at the midline, then the linea alba. The skin
# along x = 0 was read off the volume at iso -500 (trilinear): y = 289.5 mm at z = 255, 291.0
# at 260 and 265, 291.45 at 270, 290.85 at 275, 289.15 at 280 mm; the path below follows it.
# No pins: the crop's faces through the abdominal wall are held (simulation.physics.boundary).
name: abdomen-ct
description: 25 mm midline skin incision, 4 mm deep, on the anterior abdominal wall of a CT in HU.

volume:
  source: ../../../shared/data/ct-abdomen-totalsegmentator/example_ct.nii.gz
  crop: auto
  margin_mm: 15

tissues:
  - name: fat                   # named like a preset: 3 kPa
    range: [-300, -30]
  - name: skin                  # everything >= -500 HU not claimed above: skin, muscle
    iso: -500
    material: {preset: skin, prestrain: [0.1, 0, 0.1]}   # under tension along the skin (normal y)

simulation:
  spacing_mm: 1
  dt: 0.016666666666666666
  steps: 360                    # 6 s: plunge 1 s, cut 4 s, withdraw 1 s
  substeps: 1
  iterations: 3
  physics:
    cluster_radius_mm: 8

instruments:
  - name: scalpel
    blade: {length_mm: 15}
    trajectory:
      interpolation: smooth     # 4 mm under the skin, cutting towards the feet (-z)
      keyframes:
        - {t: 0, tip: [0, 302, 280], direction: [0, -1, 0], normal: [1, 0, 0]}
        - {t: 1, tip: [0, 285.15, 280]}
        - {t: 2, tip: [0, 286.85, 275]}
        - {t: 3, tip: [0, 287.45, 270]}
        - {t: 4, tip: [0, 287.0, 265]}
        - {t: 5, tip: [0, 287.0, 260]}
        - {t: 6, tip: [0, 302, 260]}

target:
  path:
    - [0, 289.15, 280]
    - [0, 290.85, 275]
    - [0, 291.45, 270]
    - [0, 291.0, 265]
    - [0, 291.0, 260]
  depth_mm: 4
  depth_direction: [0, -1, 0]
  tolerance_mm: 1

render:
  width: 640
  height: 480
  every_steps: 6
  camera: {fov_deg: 35}         # the default view: along the skin normal at the target's centre
  samples: 4
