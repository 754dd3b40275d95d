// Checks a surface hierarchy against a fresh whole-map reading of the boundary.
#pragma once

#include <algorithm>
#include <array>
#include <string>
#include <vector>

#include "incise/engine/surface_bvh.h"
#include "incise/engine/tissue_map.h"

namespace incise::engine::testing {

/// Empty when @p bvh is sound at @p positions and its leaves hold exactly the triangles of
/// map.boundary() (by particles and tag); otherwise what differs.
inline std::string bvhMismatch(const SurfaceBvh& bvh, const TissueMap& map,
                               const std::vector<Eigen::Vector3d>& positions) {
  if (std::string problem = bvh.check(positions); !problem.empty())
    return problem;
  using Key = std::array<std::uint32_t, 4>;
  // A triangle keyed by its particles from the lowest id on, so the winding counts but not
  // the vertex a face's walk happened to start from.
  auto key = [](std::uint32_t a, std::uint32_t b, std::uint32_t c, std::uint8_t tag) {
    while (a > b || a > c) {
      const std::uint32_t t = a;
      a = b;
      b = c;
      c = t;
    }
    return Key{a, b, c, tag};
  };
  std::vector<Key> fromTree, fromMap;
  for (const BoundaryTriangle& t : bvh.triangles())
    fromTree.push_back(key(t.particles[0], t.particles[1], t.particles[2], t.tag));
  const SurfaceMesh s = map.boundary();
  for (std::size_t t = 0; t < s.triangles.size(); ++t) {
    const auto& v = s.triangles[t];
    fromMap.push_back(key(s.vertexParticle[v[0]], s.vertexParticle[v[1]], s.vertexParticle[v[2]], s.triangleTag[t]));
  }
  std::sort(fromTree.begin(), fromTree.end());
  std::sort(fromMap.begin(), fromMap.end());
  if (fromTree != fromMap)
    return "leaves hold " + std::to_string(fromTree.size()) + " triangles, the boundary has " +
           std::to_string(fromMap.size()) + (fromTree.size() == fromMap.size() ? " (different ones)" : "");
  return "";
}

} // namespace incise::engine::testing
