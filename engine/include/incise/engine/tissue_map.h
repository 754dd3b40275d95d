// The tissue as a volumetric generalized map (a CGAL 3-G-map), built by marching cubes.
//
// Lattice cubes whose corners are all inside become hexahedral 3-cells; cubes crossed by the
// iso-surface become the polyhedral cell(s) of their inside part, bounded by the inside parts
// of their faces (marching squares, ambiguous faces decided by the asymptotic decider, the
// same way from both sides) and by the marching-cubes polygons. Neighbouring cells are sewn
// by alpha3, so the boundary of the map (faces with a free alpha3) is the marching-cubes
// surface. Embeddings: a particle per vertex orbit (rest position, mass), an edge per edge
// orbit (stiffness), a tissue index and volume per 3-cell. The physics data lives in flat
// arrays indexed by ids that the CGAL attributes carry; this header exposes no CGAL type.
#pragma once

#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "incise/engine/body.h"
#include "incise/engine/lattice_field.h"

namespace incise::engine {

/// How the mesher turns a field into a map.
struct MeshOptions {
  float iso = 0.0f;                 ///< a sample is inside when its value is above iso
  std::vector<Material> materials;  ///< per tissue label; empty: one default material
  /// Crossing points closer than this fraction of an edge to a corner are moved to it, so no
  /// two vertices coincide and no face degenerates (corner values equal to the iso value).
  double minEdgeFraction = 1e-3;
};

/// What a face of the boundary is.
enum class FaceTag : std::uint8_t {
  Surface = 0, ///< the marching-cubes surface of the tissue
  CutWall = 1,     ///< a face dissociated by a cut (the side facing the cut's '+' side)
  CutWallBack = 2, ///< the other side of the same cut (coincides with a CutWall in rest space)
};
/// True for either side of a cut wall.
inline bool isCutWall(std::uint8_t tag) { return tag == 1 || tag == 2; }

/// The boundary of the map as triangles over a compact vertex list.
struct SurfaceMesh {
  std::vector<Eigen::Vector3d> positions;        ///< mm
  std::vector<std::uint32_t> vertexParticle;     ///< particle id of each vertex
  std::vector<std::array<std::uint32_t, 3>> triangles; ///< counter-clockwise seen from outside
  std::vector<std::uint8_t> triangleTissue;      ///< tissue of the cell behind the triangle
  std::vector<std::uint8_t> triangleTag;         ///< FaceTag
  double area() const;                           ///< mm^2
  double enclosedVolume() const;                 ///< mm^3, by the divergence theorem
};

/// One boundary triangle by particle ids, with the cell behind it.
struct BoundaryTriangle {
  std::array<std::uint32_t, 3> particles{}; ///< counter-clockwise seen from outside
  std::uint32_t cell = 0;                   ///< the cell whose face it is
  std::uint8_t tag = 0;                     ///< FaceTag
  bool operator==(const BoundaryTriangle& o) const {
    return particles == o.particles && cell == o.cell && tag == o.tag;
  }
};

/// Sizes of the map.
struct MapCounts {
  std::size_t darts = 0, vertices = 0, edges = 0, faces = 0, cells = 0;
  std::size_t boundaryFaces = 0;
};

/// Result of a full check of the map.
struct MapValidation {
  bool cgalValid = false;          ///< CGAL's is_valid()
  bool closed = false;             ///< no dart is 0-, 1- or 2-free
  bool manifold = false;           ///< boundary edges in exactly two triangles, vertex fans single disks
  bool noDuplicateVertices = false;///< no two boundary vertices at the same position
  bool orbitCountsMatch = false;   ///< vertex, edge and cell orbit counts equal the flat arrays
  bool positiveVolumes = false;    ///< every cell has a positive volume
  bool bodyMatches = false;        ///< body()'s cell lists and edge ends equal the darts'
  bool outward = false;            ///< the boundary, wound outward, encloses the cells' total volume (within 0.1 %)

  double massRelativeError = 0;    ///< |sum of particle masses - sum of density*cell volume| / that sum
  std::vector<std::string> problems; ///< human-readable, empty when all is well
  bool ok() const {
    return cgalValid && closed && manifold && noDuplicateVertices && orbitCountsMatch &&
           positiveVolumes && bodyMatches && outward && massRelativeError < 1e-9;
  }
};

/// Milliseconds spent in the mesher's phases.
struct MeshTimings {
  double templatesMs = 0, buildMs = 0, embedMs = 0;
};

class TissueMap {
public:
  TissueMap();
  ~TissueMap();
  TissueMap(TissueMap&&) noexcept;
  TissueMap& operator=(TissueMap&&) noexcept;

  /// Meshes @p field into a new map. Throws InputError when the field is empty, has no
  /// inside sample or too few samples (at least 2 along each axis).
  /// @param[in]  field    the lattice field (values above options.iso are inside)
  /// @param[in]  options  iso value and materials
  /// @param[out] timings  optional phase timings
  static TissueMap fromLattice(const LatticeFieldView& field, const MeshOptions& options,
                               MeshTimings* timings = nullptr);

  MapCounts counts() const;
  /// CGAL's own validity check (alpha involutions, attributes); a whole-map traversal.
  bool cgalValid() const;
  /// The full set of checks (whole-map traversals; for tests and the stats file).
  MapValidation validate() const;
  /// The boundary faces, triangulated.
  SurfaceMesh boundary() const;
  /// The boundary triangles of some cells only (a removed cell has none), read from their
  /// darts: the same triangles as boundary()'s for those cells, in the order of @p cells.
  std::vector<BoundaryTriangle> boundaryTriangles(const std::vector<std::uint32_t>& cells) const;
  /// The flat arrays the solver needs. The map owns them and keeps them up to date in place
  /// through every edit (meshing, cuts, excisions), so a solver may hold this reference for
  /// the map's lifetime: particle and cell ids only grow, removed ones stay as empty rows.
  const BodyDef& body() const;

  std::size_t particleCount() const;
  std::size_t cellCount() const;
  double totalMass() const;       ///< g
  double totalCellVolume() const; ///< mm^3
  double totalEdgeStiffness() const;
  const std::vector<Material>& materials() const;
  /// Tissue index of every cell (removed cells keep theirs).
  const std::vector<std::uint8_t>& cellTissues() const;
  /// Volume of every cell, mm^3 (0 for removed cells).
  const std::vector<double>& cellVolumes() const;

  struct Impl;

private:
  // The cutter edits the darts and the embedding together; nothing else reaches inside.
  friend class Cutter;
  Impl& impl() { return *impl_; }
  const Impl& impl() const { return *impl_; }
  std::unique_ptr<Impl> impl_;
};

} // namespace incise::engine
