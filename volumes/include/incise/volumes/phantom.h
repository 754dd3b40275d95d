// Built-in procedural volumes: "phantom:NAME?key=value&key=value".
//
//   phantom:skin-pad   multi-layer incision training pad in HU, about 80 x 60 x 25 mm:
//                      epidermis/dermis (+40 HU), subcutaneous fat (-100 HU), muscle (+50 HU),
//                      a contrast-filled vessel (+300 HU) below the fat, air -1000 HU, noise.
//                      keys: spacing (mm, 0.5), noise (HU sd, 10), seed (1)
//                      Geometry (world mm): the pad spans x -40..40, y -30..30, z -25..0 with
//                      its top (the skin surface) at z = 0; skin depth 0..2 mm, fat 2..8 mm,
//                      muscle 8..25 mm; the vessel runs along x at y = 0, z = -10.5, radius 2
//                      (its top 0.5 mm below the fat). 5 mm of air surround the pad. Edges are
//                      blurred by a gaussian of half a voxel (partial volume); the noise is
//                      gaussian, a pure function of (seed, voxel index).
//   phantom:sphere     a ball, 1000 inside and 0 outside with a linear ramp 4 voxels wide
//                      across the surface, so iso 500 lies exactly on it (no noise):
//                      keys radius (mm, 20), spacing (mm, 1)
//   phantom:torus      same profile: keys major (mm, 20), minor (mm, 8), spacing (mm, 1)
//   phantom:slab       same profile, an axis-aligned box centred on the origin:
//                      keys x, y, z (mm, 40 30 10), spacing (mm, 1)
#pragma once

#include <string>

#include "incise/volumes/volume.h"

namespace incise::volumes {

/// True if @p spec names a phantom ("phantom:" prefix).
bool isPhantomSpec(const std::string& spec);

/// Builds the phantom @p spec describes. Throws InputError for an unknown name or key,
/// with the list of known ones.
Volume makePhantom(const std::string& spec, const ReadOptions& options = {});

} // namespace incise::volumes
