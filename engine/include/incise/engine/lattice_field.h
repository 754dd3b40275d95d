// A read-only view of a scalar field sampled on a lattice: what the mesher meshes.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>

namespace incise::engine {

/// Sample (x, y, z) is values[x + y*dims[0] + z*dims[0]*dims[1]]; its world position (mm)
/// is indexToWorld * (x, y, z, 1) with indexToWorld a row-major 3x4 affine map.
/// labels, when not null, gives a tissue index per sample (255 = unlabelled).
struct LatticeFieldView {
  std::array<int, 3> dims{0, 0, 0};
  std::array<double, 12> indexToWorld{1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0};
  const float* values = nullptr;
  const std::uint8_t* labels = nullptr;

  std::size_t index(int x, int y, int z) const {
    return std::size_t(x) + std::size_t(dims[0]) * (std::size_t(y) + std::size_t(dims[1]) * std::size_t(z));
  }
};

} // namespace incise::engine
