// What a topology change (a cut, an excision) did to a body, as remap tables: the cutter
// makes one per step and the solver takes it without looking at the rest of the body.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <vector>

namespace incise::engine {

/// The edit of a BodyDef made in place by one topology change.
///
/// Ids are stable: particles 0..oldParticleCount-1 and cells 0..oldCellCount-1 keep their
/// ids; new particles and cells are appended. A new particle copies the state (position,
/// velocity, pin) of its source; a new cell joins the clusters of its source. Sources are ids
/// from before the change, even when the change split a piece off something it had itself
/// created. Particles are never removed; one left in no cell has no cluster and falls as a
/// loose particle. Removed cells stay in the body as empty rows.
struct TopologyChange {
  std::uint32_t oldParticleCount = 0; ///< particles before the change
  std::uint32_t oldCellCount = 0;     ///< cells before the change
  /// New particle oldParticleCount + k <- newParticleSources[k] (an id below oldParticleCount).
  std::vector<std::uint32_t> newParticleSources;
  /// Where a new particle starts: (1 - weight) x[from[0]] + weight x[from[1]] (position and
  /// velocity), from ids below its own (particles from before the change, or new ones made
  /// before it). A vertex a cut inserts on an edge starts between the edge's ends, where it
  /// lies in the deformed tissue. Parallel to newParticleSources, or empty: every new particle
  /// starts at its source. A particle split off a pinned one starts at its source.
  struct Start {
    std::array<std::uint32_t, 2> from{0, 0};
    double weight = 0.0;
  };
  std::vector<Start> newParticleStarts;
  /// New cells as pairs {new id, source cell id below oldCellCount}.
  std::vector<std::array<std::uint32_t, 2>> newCells;
  /// Kept cells whose particle list or volume changed (sorted).
  std::vector<std::uint32_t> changedCells;
  /// Cells removed (excision); their rows are empty now.
  std::vector<std::uint32_t> removedCells;
  /// Every particle whose cells or edges changed: the particles of the changed, new and
  /// removed cells before and after the change, and the new particles (sorted, unique).
  std::vector<std::uint32_t> touchedParticles;
  /// Faces turned into pairs of cut walls.
  std::size_t dissociatedFaces = 0;
  /// Cells whose boundary triangles may differ from before (faces dissociated, particles
  /// split, cells new or removed), sorted: what a surface hierarchy reads again.
  std::vector<std::uint32_t> boundaryCells;

  /// True when the body's topology changed.
  bool changed() const {
    return dissociatedFaces > 0 || !removedCells.empty() || !newCells.empty() ||
           !newParticleSources.empty() || !changedCells.empty();
  }
};

} // namespace incise::engine
