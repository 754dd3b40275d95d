// Inside of TissueMap: the CGAL map plus the flat arrays its attributes index.
#pragma once

#include <algorithm>
#include <array>
#include <vector>

#include "csr_patch.h"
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

  /// The physical embedding as the solver reads it: rest positions and masses (vertex
  /// orbits), cell particle lists, volumes and tissues (3-cells), edge ends and stiffness
  /// (edge orbits), materials. The map's operations and the cutter keep it up to date in
  /// place; nothing else holds a copy. The references below name its arrays.
  BodyDef body;
  std::vector<Material>& materials = body.materials;
  double cellSize = 1.0; ///< mean lattice edge length, mm
  bool mirrored = false;  ///< the lattice's index-to-world matrix mirrors (det < 0)

  // Particles (vertex orbits).
  std::vector<Eigen::Vector3d>& rest = body.restPositions;
  std::vector<double>& mass = body.masses;
  std::vector<gm::VertexAttr> vertexAttr;
  std::vector<std::uint8_t> particleAlive;
  // Edges (edge orbits).
  std::vector<double>& edgeStiffness = body.edgeStiffness;
  std::vector<gm::EdgeAttr> edgeAttr;
  std::vector<std::uint8_t> edgeAlive;
  // Cells (volumes).
  std::vector<double>& cellVolume = body.cellVolumes;
  std::vector<std::uint8_t>& cellTissue = body.cellTissue;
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

  /// The particle pair (lower id first) of edge e; {0, 0} for a removed edge.
  std::array<std::uint32_t, 2> edgeEndsOf(std::size_t e) const {
    if (!edgeAlive[e])
      return {0, 0};
    const gm::LCC::Dart_const_handle d = edgeAttr[e]->dart();
    const std::uint32_t a = lcc.attribute<0>(d)->info(), c = lcc.attribute<0>(lcc.alpha<0>(d))->info();
    return {std::min(a, c), std::max(a, c)};
  }

  /// The particle pair of every edge, from the darts.
  std::vector<std::array<std::uint32_t, 2>> edgeEnds() const {
    std::vector<std::array<std::uint32_t, 2>> ends(edgeAttr.size());
    for (std::size_t e = 0; e < edgeAttr.size(); ++e)
      ends[e] = edgeEndsOf(e);
    return ends;
  }

  /// Distinct particles of every cell, in increasing id order, from the darts.
  std::vector<std::vector<std::uint32_t>> cellParticleLists() const {
    std::vector<std::vector<std::uint32_t>> perCell(cellVolume.size());
    for (auto d = lcc.darts().begin(); d != lcc.darts().end(); ++d)
      perCell[lcc.attribute<3>(d)->info()].push_back(lcc.attribute<0>(d)->info());
    for (auto& ids : perCell) {
      std::sort(ids.begin(), ids.end());
      ids.erase(std::unique(ids.begin(), ids.end()), ids.end());
    }
    return perCell;
  }

  /// Fills the body's cell lists and edge ends from the darts (a whole-map traversal: once,
  /// after meshing).
  void rebuildBodyTopology() {
    body.cellOffsets.assign(1, 0);
    body.cellParticles.clear();
    for (const auto& ids : cellParticleLists()) {
      body.cellParticles.insert(body.cellParticles.end(), ids.begin(), ids.end());
      body.cellOffsets.push_back(std::uint32_t(body.cellParticles.size()));
    }
    body.edges = edgeEnds();
    detail::prewarm(cellSpare.offsets, body.cellOffsets.size() + body.cellOffsets.size() / 4);
    detail::prewarm(cellSpare.data, body.cellParticles.size() + body.cellParticles.size() / 4);
  }

  /// Particles of cell c in the body's cell lists.
  const std::uint32_t* cellBegin(std::uint32_t c) const { return body.cellParticles.data() + body.cellOffsets[c]; }
  const std::uint32_t* cellEnd(std::uint32_t c) const { return body.cellParticles.data() + body.cellOffsets[c + 1]; }

  /// Replaces the particle lists of some cells (and appends cells up to cellVolume.size()) in
  /// one linear pass over the CSR arrays: untouched rows are copied as they are.
  /// @param[in] cells sorted cell ids
  /// @param[in] rows  the new sorted particle list of each
  void replaceCellRows(const std::vector<std::uint32_t>& cells, const std::vector<std::vector<std::uint32_t>>& rows) {
    if (cells.empty() && body.cellOffsets.size() == cellVolume.size() + 1)
      return;
    detail::patchCsr(cellVolume.size(), cells, rows, body.cellOffsets, body.cellParticles, cellSpare.offsets,
                     cellSpare.data);
  }
  detail::CsrSpare<std::uint32_t> cellSpare; ///< buffers for replaceCellRows
};

} // namespace incise::engine
