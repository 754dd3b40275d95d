// Inside of TissueMap: the CGAL map plus the flat arrays its attributes index.
#pragma once

#include <algorithm>
#include <array>
#include <vector>

#include "gmap_types.h"
#include "incise/engine/tissue_map.h"

namespace incise::engine {

struct TissueMap::Impl {
  gm::LCC lcc;
  /// Marks the darts that start an edge in their polygon's counter-clockwise order (seen from
  /// outside their cell); walking alpha0 then alpha1 from such a dart goes around the face.
  gm::LCC::size_type forwardMark = 0;
  /// Marks the darts of faces that a cut dissociated.
  gm::LCC::size_type cutMark = 0;
  /// Marks the darts of the second side of each cut wall (see FaceTag::CutWallBack).
  gm::LCC::size_type backMark = 0;
  /// Marks, in a face of more than three vertices, the forward dart to fan triangles from.
  gm::LCC::size_type apexMark = 0;

  std::vector<Material> materials;
  double cellSize = 1.0; ///< mean lattice edge length, mm

  // Particles (vertex orbits).
  std::vector<Eigen::Vector3d> rest;
  std::vector<double> mass;
  std::vector<gm::VertexAttr> vertexAttr;
  std::vector<std::uint8_t> particleAlive;
  // Edges (edge orbits).
  std::vector<double> edgeStiffness;
  std::vector<gm::EdgeAttr> edgeAttr;
  std::vector<std::uint8_t> edgeAlive;
  // Cells (volumes).
  std::vector<double> cellVolume;
  std::vector<std::uint8_t> cellTissue;
  std::vector<gm::VolumeAttr> cellAttr;
  std::vector<std::uint8_t> cellAlive; ///< 0 for cells removed by an excision

  Impl() {
    forwardMark = lcc.get_new_mark();
    cutMark = lcc.get_new_mark();
    apexMark = lcc.get_new_mark();
    backMark = lcc.get_new_mark();
  }

  std::uint32_t particleOf(gm::Dart d) const { return lcc.attribute<0>(d)->info(); }
  std::uint32_t cellOf(gm::Dart d) const { return lcc.attribute<3>(d)->info(); }
  std::uint32_t edgeOf(gm::Dart d) const { return lcc.attribute<1>(d)->info(); }

  /// The particle pair (lower id first) of every edge; {0, 0} for removed edges.
  std::vector<std::array<std::uint32_t, 2>> edgeEnds() const {
    std::vector<std::array<std::uint32_t, 2>> ends(edgeAttr.size(), {0, 0});
    for (std::size_t e = 0; e < edgeAttr.size(); ++e) {
      if (!edgeAlive[e])
        continue;
      const gm::LCC::Dart_const_handle d = edgeAttr[e]->dart();
      const std::uint32_t a = lcc.attribute<0>(d)->info(), c = lcc.attribute<0>(lcc.alpha<0>(d))->info();
      ends[e] = {std::min(a, c), std::max(a, c)};
    }
    return ends;
  }
};

} // namespace incise::engine
