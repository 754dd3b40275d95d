// Clusters for clustered shape matching: overlapping groups of cells, seeded evenly over
// the body. A cluster only ever holds cells of one tissue that are connected through shared
// particles, so a cut (which un-shares particles) can never be bridged by a cluster.
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "incise/engine/body.h"
#include "incise/engine/row_slots.h"
#include "incise/engine/topology_change.h"

namespace incise::engine {

/// How clusters are seeded. Either field may be left at 0 to derive it.
struct ClusterOptions {
  /// Target number of clusters; 0: derived from `radius` (one seed per radius^3 of volume).
  std::size_t count = 0;
  /// Cluster radius, mm: a cluster holds the connected cells whose centroids lie within this
  /// distance of its seed cell's centroid. 0: the seed spacing when `count` is set, else
  /// 2 cell sizes. Must be at least one cell size (InputError otherwise).
  double radius = 0.0;
  /// A cluster whose rest moment matrix has smallest/largest eigenvalue below this ratio is
  /// degenerate (coplanar or collinear particles): it cannot define a rotation.
  double degenerateRatio = 1e-6;
};

/// Cell adjacency through shared particles: the neighbours of cell c are
/// neighbours[rows.begin(c) .. rows.end(c)), sorted, without c itself.
struct CellGraph {
  RowSlots rows;                         ///< one row per cell
  std::vector<std::uint32_t> neighbours; ///< cell ids
};

/// Cells of every particle: the cells of particle p are cells[rows.begin(p) .. rows.end(p)),
/// sorted.
struct ParticleCells {
  RowSlots rows;                    ///< one row per particle
  std::vector<std::uint32_t> cells; ///< cell ids
};

/// Builds the particle -> cells incidence of a body.
ParticleCells particleCellIncidence(const BodyDef& body);

/// Brings the incidence and the cell graph of a body up to date after a topology change that
/// edited the body in place: only the rows of the touched particles, of the changed, new and
/// removed cells and of their neighbours are recomputed, in place where they fit; the other
/// rows stay as they are. The rows equal particleCellIncidence and buildCellGraph of the
/// updated body.
/// @param[in]     body        the updated body
/// @param[in]     change      what changed (TopologyChange::touchedParticles must be complete)
/// @param[in,out] ioIncidence the incidence of the body before the change
/// @param[in,out] ioGraph     the cell graph of the body before the change
/// @return the cells whose graph row was recomputed (sorted)
std::vector<std::uint32_t> updateCellGraph(const BodyDef& body, const TopologyChange& change,
                                           ParticleCells& ioIncidence, CellGraph& ioGraph);

/// Which cells each cluster holds.
struct ClusterLayout {
  std::vector<std::vector<std::uint32_t>> cells; ///< per cluster, sorted cell ids
  std::vector<std::uint32_t> seedCell;           ///< per cluster, the cell it was grown from
  double radius = 0.0;                           ///< the radius used, mm
};

/// Builds the cell adjacency graph of a body (cells sharing at least one particle).
/// @param[in] body the body
/// @return the graph, one row per cell
CellGraph buildCellGraph(const BodyDef& body);

/// Centroid (mean of its particles' rest positions) of cell c, mm; zero for a cell without
/// particles.
Eigen::Vector3d cellCentroid(const BodyDef& body, std::uint32_t c);

/// Centroid (mean of its particles' rest positions) of every cell, mm.
std::vector<Eigen::Vector3d> cellCentroids(const BodyDef& body);

/// A typical cell size: the cube root of the mean cell volume (mm), or the mean edge length
/// when volumes are missing.
double characteristicCellSize(const BodyDef& body);

/// Seeds clusters on a regular grid (spacing from count or radius) and grows each from the
/// cell nearest its grid point, through the graph, over same-tissue cells within the radius.
/// Cells still uncovered afterwards seed further clusters in id order. Deterministic.
/// @param[in] body    the body
/// @param[in] graph   its cell graph (buildCellGraph)
/// @param[in] options count / radius; throws InputError when the radius is below a cell size
/// @return one cell list per cluster, covering every cell
ClusterLayout seedClusters(const BodyDef& body, const CellGraph& graph,
                           const ClusterOptions& options);

/// Grows one cluster from `seed` over connected cells of the seed's tissue whose centroid
/// (taken from `centroids`, any space) lies within `radius` of the seed's centroid.
/// @return sorted cell ids, containing `seed`
std::vector<std::uint32_t> growCluster(const BodyDef& body, const CellGraph& graph,
                                       const std::vector<Eigen::Vector3d>& centroids,
                                       std::uint32_t seed, double radius);

/// Splits a set of cells into its connected pieces (through `graph`).
/// @param[in] cells sorted cell ids
/// @return the pieces, each sorted, ordered by their smallest cell id
std::vector<std::vector<std::uint32_t>> connectedPieces(const std::vector<std::uint32_t>& cells,
                                                        const CellGraph& graph);

/// Splits a set of cells into pieces that do not reach around a cut: its connected pieces,
/// and within each the cells reached from `seed` (or the piece's first cell) only by a detour,
/// a path through the graph longer than `detour` times the straight distance plus `slack` mm
/// (centroid to centroid, rest positions). Those cells form further pieces, so a cluster never
/// holds the two sides of a cut that ends inside it. Deterministic.
/// @param[in] cells sorted cell ids
/// @return the pieces, each sorted: each connected piece's near part, then its far parts
std::vector<std::vector<std::uint32_t>> piecesAroundCuts(const BodyDef& body, const CellGraph& graph,
                                                         const std::vector<std::uint32_t>& cells,
                                                         std::uint32_t seed, double detour, double slack);

/// The sorted, unique particles used by a set of cells.
std::vector<std::uint32_t> cellsParticles(const BodyDef& body,
                                          const std::vector<std::uint32_t>& cells);

/// True when the particles cannot define a rotation: fewer than 4 of them, or their
/// (unweighted) moment matrix has smallest/largest eigenvalue below `ratio` (coplanar,
/// collinear, coincident).
bool isDegenerateParticleSet(const std::vector<Eigen::Vector3d>& positions,
                             const std::vector<std::uint32_t>& particles, double ratio);

/// The same test on a list of points.
bool isDegeneratePointSet(const std::vector<Eigen::Vector3d>& points, double ratio);

} // namespace incise::engine
