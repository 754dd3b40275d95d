// The OpenVDB grid behind a Volume, for the sources and tests of volumes/ only. The public
// headers name no OpenVDB type, so a module that only passes volumes around does not compile
// OpenVDB's headers.
#pragma once

#include <memory>
#include <utility>

#include <openvdb/openvdb.h>

#include "incise/volumes/volume.h"

namespace incise::volumes {

/// Holds the grid a Volume points to. A Volume never changes its VolumeGrid: setGrid gives
/// it a new one, so copies taken before keep theirs (the grid itself is shared, as an
/// openvdb::FloatGrid::Ptr is).
struct VolumeGrid {
  openvdb::FloatGrid::Ptr grid;

  static const std::shared_ptr<const VolumeGrid>& of(const Volume& volume) { return volume.grid_; }
  static void set(Volume& volume, openvdb::FloatGrid::Ptr grid) {
    volume.grid_ = std::make_shared<const VolumeGrid>(VolumeGrid{std::move(grid)});
  }
};

/// The grid of @p volume; null for a default-constructed Volume.
inline openvdb::FloatGrid::Ptr gridOf(const Volume& volume) {
  const auto& holder = VolumeGrid::of(volume);
  return holder ? holder->grid : nullptr;
}

/// Gives @p volume the voxels of @p grid; index space and transform as volume.h describes.
/// @param[out] volume the volume to fill
/// @param[in]  grid   the voxels (shared, not copied)
inline void setGrid(Volume& volume, openvdb::FloatGrid::Ptr grid) {
  VolumeGrid::set(volume, std::move(grid));
}

} // namespace incise::volumes
