// The scalpel's cut on the tissue map, by face dissociation.
//
// The blade's cutting edge sweeps a surface; the caller hands it over step by step as
// triangles in rest coordinates (mm). Two modes:
//  - split (default): a cell that the swept surface separates is split along it: vertices are
//    inserted where cell edges cross the surface, the faces are split between them, the cell
//    is split by the new polygon and that polygon dissociated (both sides become cut walls).
//    Where the swept surface ends inside a cell (at the floor of the cut, at the blade's tip
//    or heel, where a step ended), the cell is first split by a front: the plane through the
//    surface's boundary edge, perpendicular to the surface, its new face left sewn. The part
//    behind the front is then split by the surface as above. When the blade goes further,
//    the part ahead is cut the same way from that front, so cutting in many small steps or
//    in one gives the same cut walls (the many-step cut has more, smaller cells). A front
//    closer than minEdgeFraction of a cell to a vertex passes through the vertex.
//  - snap: only existing faces are dissociated, those whose dual segment (between the two
//    cells' centroids) crosses the swept surface. Cheaper; staircase error O(h).
// After a dissociation the vertex and edge orbits of the face are checked: an orbit that fell
// apart becomes two particles (or edges), mass and stiffness shared by what each side holds.
// Mass is conserved to round-off: a particle's mass is always the sum over its cells of
// density * volume / vertex count, and cell volumes add up across every split.
#pragma once

#include <array>
#include <cstdint>
#include <memory>
#include <vector>

#include <Eigen/Core>

#include "incise/engine/tissue_map.h"
#include "incise/engine/topology_change.h"

namespace incise::engine {

enum class CutMode : std::uint8_t { Split, Snap };

/// Settings of a cutter.
struct CutSettings {
  CutMode mode = CutMode::Split;
  /// A crossing closer than this fraction of an edge's length to a vertex is moved to this
  /// distance, so no sliver cell is thinner than this fraction of its edges.
  double minEdgeFraction = 0.05;
};

/// A triangle of the swept surface, rest coordinates (mm).
using SweptTriangle = std::array<Eigen::Vector3d, 3>;

/// What one cut step changed, so that later stages update without rebuilding.
struct CutChange {
  std::vector<std::uint32_t> newParticles;     ///< ids appended to the map's particles
  std::vector<std::uint32_t> newParticleSource;///< for each new particle, the one it came from
  std::vector<TopologyChange::Start> newParticleStart; ///< for each new particle, where it starts
  std::vector<std::uint32_t> changedCells;     ///< cells whose particles or volume changed
  std::vector<std::uint32_t> newCells;         ///< cells appended (split off an existing one)
  std::vector<std::uint32_t> newCellSource;    ///< for each new cell, the cell it was split from
  std::vector<std::uint32_t> removedCells;     ///< cells deleted (excision)
  std::size_t dissociatedFaces = 0;            ///< faces turned into pairs of cut walls
  std::size_t splitCells = 0;                  ///< cells split by the blade (split mode)
  std::size_t waitingCells = 0;                ///< cells entered but not yet crossed
  std::size_t skippedCells = 0;                ///< cells whose cut pattern was not supported, first time only
  std::size_t sliverCells = 0;                 ///< cells too thin to split again, cut along their faces instead
  std::size_t frontCells = 0;                  ///< cells split at a front (split mode)
  std::size_t frontSnaps = 0;                  ///< vertices a front passed too close to, taken onto it
  /// The same change as remap tables, for Solver::applyTopologyChange (the map's body is
  /// already updated in place when the cutter returns).
  TopologyChange topology;
  bool topologyChanged() const { return dissociatedFaces > 0 || !removedCells.empty() || !newCells.empty(); }
};

/// Cuts one TissueMap. Holds spatial indices of the cells and of the swept surface so far.
class Cutter {
public:
  Cutter(TissueMap& map, const CutSettings& settings);
  ~Cutter();
  Cutter(const Cutter&) = delete;
  Cutter& operator=(const Cutter&) = delete;

  /// Adds this step's swept triangles and cuts every cell (or face) they complete.
  CutChange cut(const std::vector<SweptTriangle>& swept);

  /// Removes the cells whose centroid @p inside says is in the region: isolates them by
  /// dissociating every face between a removed and a kept cell, then deletes their darts.
  template <class Inside>
  CutChange excise(Inside&& inside) {
    std::vector<std::uint32_t> cells;
    for (std::uint32_t c = 0; c < cellCount(); ++c)
      if (cellAlive(c) && inside(cellCentroid(c)))
        cells.push_back(c);
    return exciseCells(cells);
  }
  CutChange exciseCells(const std::vector<std::uint32_t>& cells);

  /// Connected pieces of tissue (cells joined through sewn faces).
  std::size_t countPieces() const;
  /// The piece of every cell (0, 1, ... in order of their lowest cell; -1 for removed cells).
  std::vector<int> pieceOfCells() const;
  /// All swept triangles so far.
  const std::vector<SweptTriangle>& sweptSurface() const;

  std::size_t cellCount() const;
  bool cellAlive(std::uint32_t cell) const;
  Eigen::Vector3d cellCentroid(std::uint32_t cell) const;

private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

} // namespace incise::engine
