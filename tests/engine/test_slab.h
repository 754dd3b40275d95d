// A test body shared by the engine suites: a slab of unit cells.
#pragma once

#include <array>
#include <vector>

#include "incise/engine/tissue_map.h"

namespace incise::engine::testing {

/// An nx x ny x nz slab of unit cells, corner at the origin (the field is only read while
/// the map is built).
inline TissueMap slab(int nx, int ny, int nz) {
  const std::array<int, 3> dims{nx + 1, ny + 1, nz + 1};
  const std::vector<float> values(std::size_t(dims[0]) * dims[1] * dims[2], 1.0f);
  LatticeFieldView v;
  v.dims = dims;
  v.values = values.data();
  return TissueMap::fromLattice(v, MeshOptions{});
}

} // namespace incise::engine::testing
