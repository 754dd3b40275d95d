// The mesher's boundary compared with vtkFlyingEdges3D on the same lattice and iso value:
// vertex positions edge by edge, triangle count, symmetric Hausdorff distance, area, and the
// map's own validity. Shared by the unit (phantom) and real-data suites.
//
// Why the positions need not agree exactly, and how each reason is accounted for:
//   - The mesher moves a crossing closer than minEdgeFraction (1e-3) of an edge to a corner
//     onto that bound (so no vertex sits on a corner). Flying edges does not. Each of our
//     vertices on a lattice edge therefore has an expected offset |clamp(t) - t| from the raw
//     crossing t, recomputed here from the field; such vertices are counted as "clamped".
//   - In a few configurations with several joined ambiguous faces the mesher fans a cap
//     around an extra vertex at its centre, which lies on no lattice edge. Those vertices are
//     counted as "off-edge" and have no flying-edges partner; they are reported, not matched.
//   - Flying edges writes float points, so its positions carry a rounding error of about
//     FLT_EPSILON times the largest index; that slack is added to every tolerance.
// Why the surfaces need not agree exactly: on an ambiguous cube face (two diagonal corners
// inside, two outside) the mesher uses the asymptotic decider and VTK its fixed case table,
// so there the two may join or separate the inside differently, with other triangles, area
// and a gap of up to half a face diagonal. Triangle counts and area are therefore held to the
// peer over the cubes without an ambiguous face (where they are the same marching-cubes
// polygons, triangulated with possibly other diagonals) and reported for the whole surface.
// Everything positional is measured in lattice index units, where a cell is 1 along every
// axis whatever the spacing, so "1e-3 of a cell" is one number for anisotropic volumes too.
#pragma once

#include <algorithm>
#include <chrono>
#include <cfloat>
#include <cmath>
#include <cstdio>
#include <string>
#include <unordered_map>
#include <utility>
#include <vector>

#include <Eigen/Dense>
#include <gtest/gtest.h>

#include "flying_edges_reference.h"
#include "incise/engine/tissue_map.h"
#include "incise/scenarios/field_view.h"
#include "incise/scenarios/scoring.h"
#include "incise/volumes/field.h"
#include "incise/volumes/volume.h"

namespace incise::reference {

/// Everything one comparison measured.
struct FlyingEdgesComparison {
  // Vertices.
  std::size_t ourVertices = 0;       ///< boundary vertices of the map
  std::size_t ourOnEdge = 0;         ///< of those, on a lattice edge (two integer index coords)
  std::size_t ourClamped = 0;        ///< on-edge vertices moved by the minEdgeFraction clamp
  std::size_t ourOffEdge = 0;        ///< on no lattice edge (cap centres)
  std::size_t ourOnCorner = 0;       ///< on a lattice corner (never expected)
  std::size_t fePoints = 0;          ///< flying-edges points
  double toleranceIndex = 0;         ///< 1e-3 + float slack, index units
  double slackIndex = 0;             ///< float rounding slack of flying edges' points, index units
  double maxFeToOurs = 0;            ///< max over flying-edges points of the distance to our nearest vertex, index units
  std::size_t feUnmatched = 0;       ///< flying-edges points with none of ours within toleranceIndex
  double maxOursToFe = 0;            ///< max over our on-edge vertices of the distance to the nearest flying-edges point
  double maxExcess = 0;              ///< max over our on-edge vertices of (that distance - expected clamp offset)
  std::size_t oursUnmatched = 0;     ///< our on-edge vertices with no flying-edges point within toleranceIndex
  // Surfaces.
  std::size_t ourTriangles = 0, feTriangles = 0;
  double ourArea = 0, feArea = 0;    ///< mm^2
  double hausdorffMm = 0;            ///< symmetric, mm
  double minStepMm = 0;              ///< smallest lattice edge length, mm
  double cellMm = 0;                 ///< mean lattice edge length (SampledField::cellSize()), mm
  // The same split by the cube each triangle lies in: cubes with an ambiguous face (two
  // diagonal corners inside, two outside), where the mesher's asymptotic decider and VTK's
  // fixed case table may legitimately choose different surfaces, and all other cubes, where
  // both are the same marching-cubes polygon and must agree.
  std::size_t ambiguousCubes = 0;    ///< crossed cubes with at least one ambiguous face
  std::size_t ourTrianglesPlain = 0, feTrianglesPlain = 0; ///< triangles in cubes without one
  double ourAreaPlain = 0, feAreaPlain = 0;                ///< their area, mm^2
  std::size_t plainCubes = 0;        ///< crossed cubes without an ambiguous face
  std::size_t plainCubesOtherDiagonals = 0; ///< of those, same polygon but other triangles (same count)
  std::size_t plainCubesOtherCount = 0;     ///< of those, a different number of triangles
  // Map.
  bool valid = false;
  std::string problems;              ///< validate()'s problems, one a line
  // Timings (reported only, never asserted).
  double meshMs = 0, feMs = 0, validateMs = 0, hausdorffMs = 0, compareMs = 0;
};

namespace detail {

/// Points bucketed by the lattice cell (floor of their index coordinates) they fall in.
class PointHash {
public:
  explicit PointHash(const std::vector<Eigen::Vector3d>& pts) : pts_(pts) {
    for (std::size_t i = 0; i < pts.size(); ++i)
      buckets_[key(pts[i])].push_back(std::uint32_t(i));
  }
  /// Distance from @p q to the nearest point in the 27 cells around it (+inf if none).
  double nearest(const Eigen::Vector3d& q) const { return nearestWithId(q).first; }
  /// The same, with that point's id (UINT32_MAX if none).
  std::pair<double, std::uint32_t> nearestWithId(const Eigen::Vector3d& q) const {
    double best = INFINITY;
    std::uint32_t id = UINT32_MAX;
    const Eigen::Vector3d f(std::floor(q.x()), std::floor(q.y()), std::floor(q.z()));
    for (int dz = -1; dz <= 1; ++dz)
      for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx) {
          const auto it = buckets_.find(key(f + Eigen::Vector3d(dx, dy, dz)));
          if (it == buckets_.end())
            continue;
          for (std::uint32_t i : it->second) {
            const double d = (pts_[i] - q).norm();
            if (d < best) {
              best = d;
              id = i;
            }
          }
        }
    return {best, id};
  }

private:
  static std::int64_t key(const Eigen::Vector3d& p) {
    const std::int64_t x = std::int64_t(std::floor(p.x())) + 2, y = std::int64_t(std::floor(p.y())) + 2,
                       z = std::int64_t(std::floor(p.z())) + 2;
    return x | (y << 21) | (z << 42);
  }
  const std::vector<Eigen::Vector3d>& pts_;
  std::unordered_map<std::int64_t, std::vector<std::uint32_t>> buckets_;
};

/// True when some face of the cube at (x, y, z) has its inside corners on one diagonal only.
inline bool hasAmbiguousFace(const engine::LatticeFieldView& f, float iso, int x, int y, int z) {
  auto in = [&](int dx, int dy, int dz) { return f.values[f.index(x + dx, y + dy, z + dz)] > iso; };
  bool c[8];
  for (int b = 0; b < 8; ++b)
    c[b] = in(b & 1, b >> 1 & 1, b >> 2 & 1);
  // Each face as its four corners in cyclic order.
  static const int faces[6][4] = {{0, 2, 6, 4}, {1, 3, 7, 5}, {0, 1, 5, 4}, {2, 3, 7, 6}, {0, 1, 3, 2}, {4, 5, 7, 6}};
  for (const auto& q : faces)
    if (c[q[0]] == c[q[2]] && c[q[1]] == c[q[3]] && c[q[0]] != c[q[1]])
      return true;
  return false;
}

/// Lattice cube that the centroid of triangle @p t (index coordinates @p pts) lies in.
inline Eigen::Vector3i cubeOf(const engine::LatticeFieldView& f, const std::vector<Eigen::Vector3d>& pts,
                              const std::array<std::uint32_t, 3>& t) {
  const Eigen::Vector3d g = (pts[t[0]] + pts[t[1]] + pts[t[2]]) / 3.0;
  Eigen::Vector3i c;
  for (int k = 0; k < 3; ++k)
    c[k] = std::clamp(int(std::floor(g[k])), 0, f.dims[k] - 2);
  return c;
}

inline scenarios::TriangleSoup soup(const std::vector<Eigen::Vector3d>& v,
                                    const std::vector<std::array<std::uint32_t, 3>>& t) {
  scenarios::TriangleSoup s;
  s.vertices = v;
  s.triangles = t;
  return s;
}

} // namespace detail

/// Meshes @p field at @p iso with the mesher and with flying edges and measures how the two
/// surfaces agree (see the top of this file).
/// @param[in] field the lattice (as sampleField or a test builds it)
/// @param[in] iso   inside is above iso (volume units)
inline FlyingEdgesComparison compareWithFlyingEdges(const engine::LatticeFieldView& field, float iso) {
  using Clock = std::chrono::steady_clock;
  auto ms = [](Clock::time_point t0) { return std::chrono::duration<double, std::milli>(Clock::now() - t0).count(); };
  FlyingEdgesComparison c;

  auto t0 = Clock::now();
  engine::MeshOptions mo;
  mo.iso = iso;
  const engine::TissueMap map = engine::TissueMap::fromLattice(field, mo);
  c.meshMs = ms(t0);

  t0 = Clock::now();
  const ReferenceSurface fe = flyingEdges(field, iso);
  c.feMs = ms(t0);

  t0 = Clock::now();
  const engine::SurfaceMesh ours = map.boundary();
  auto tv = Clock::now();
  const engine::MapValidation v = map.validate();
  c.validateMs = ms(tv);
  c.valid = v.ok();
  for (const auto& p : v.problems)
    c.problems += p + "\n";

  // World -> index through the inverse of the field's affine map.
  Eigen::Matrix3d a;
  Eigen::Vector3d b;
  for (int r = 0; r < 3; ++r) {
    for (int k = 0; k < 3; ++k)
      a(r, k) = field.indexToWorld[4 * r + k];
    b[r] = field.indexToWorld[4 * r + 3];
  }
  const Eigen::Matrix3d inv = a.inverse();
  std::vector<Eigen::Vector3d> ourIndex(ours.positions.size());
  for (std::size_t i = 0; i < ours.positions.size(); ++i)
    ourIndex[i] = inv * (ours.positions[i] - b);

  const int maxDim = std::max({field.dims[0], field.dims[1], field.dims[2]});
  c.slackIndex = 4.0 * FLT_EPSILON * maxDim + 1e-9;
  c.toleranceIndex = mo.minEdgeFraction + c.slackIndex;
  c.ourVertices = ours.positions.size();
  c.fePoints = fe.indexPoints.size();

  // Our vertices: on an edge (and which), clamped, off-edge.
  std::vector<double> expectedOffset(ourIndex.size(), -1.0); // < 0: not on an edge
  for (std::size_t i = 0; i < ourIndex.size(); ++i) {
    const Eigen::Vector3d& q = ourIndex[i];
    int integerAxes = 0, axis = -1;
    for (int k = 0; k < 3; ++k) {
      if (std::abs(q[k] - std::round(q[k])) < 1e-6)
        ++integerAxes;
      else
        axis = k;
    }
    if (integerAxes == 3) {
      ++c.ourOnCorner;
      continue;
    }
    if (integerAxes < 2) {
      ++c.ourOffEdge;
      continue;
    }
    ++c.ourOnEdge;
    Eigen::Vector3i lo(int(std::lround(q.x())), int(std::lround(q.y())), int(std::lround(q.z())));
    lo[axis] = int(std::floor(q[axis]));
    Eigen::Vector3i hi = lo;
    hi[axis] += 1;
    const bool inLattice = lo.minCoeff() >= 0 && hi.x() < field.dims[0] && hi.y() < field.dims[1] &&
                           hi.z() < field.dims[2];
    double offset = 0;
    if (inLattice) {
      const double f0 = field.values[field.index(lo.x(), lo.y(), lo.z())];
      const double f1 = field.values[field.index(hi.x(), hi.y(), hi.z())];
      const double t = (double(iso) - f0) / (f1 - f0);
      const double tc = std::clamp(t, mo.minEdgeFraction, 1.0 - mo.minEdgeFraction);
      if (std::isfinite(t) && tc != t) {
        offset = std::abs(tc - t);
        ++c.ourClamped;
      }
    }
    expectedOffset[i] = offset;
  }

  const detail::PointHash ourHash(ourIndex), feHash(fe.indexPoints);
  for (const Eigen::Vector3d& p : fe.indexPoints) {
    const double d = ourHash.nearest(p);
    c.maxFeToOurs = std::max(c.maxFeToOurs, d);
    if (!(d <= c.toleranceIndex))
      ++c.feUnmatched;
  }
  for (std::size_t i = 0; i < ourIndex.size(); ++i) {
    if (expectedOffset[i] < 0)
      continue;
    const double d = feHash.nearest(ourIndex[i]);
    c.maxOursToFe = std::max(c.maxOursToFe, d);
    c.maxExcess = std::max(c.maxExcess, d - expectedOffset[i]);
    if (!(d <= c.toleranceIndex))
      ++c.oursUnmatched;
  }

  c.ourTriangles = ours.triangles.size();
  c.feTriangles = fe.triangles.size();
  c.ourArea = ours.area();
  c.feArea = fe.area();
  c.minStepMm = INFINITY;
  for (int k = 0; k < 3; ++k) {
    c.minStepMm = std::min(c.minStepMm, a.col(k).norm());
    c.cellMm += a.col(k).norm() / 3.0;
  }

  // Split by cube: ambiguous-face cubes versus the rest.
  {
    std::unordered_map<std::int64_t, bool> ambiguous;
    auto isAmbiguous = [&](const Eigen::Vector3i& q) {
      const std::int64_t key = std::int64_t(q.x()) + std::int64_t(field.dims[0]) * (q.y() + std::int64_t(field.dims[1]) * q.z());
      auto it = ambiguous.find(key);
      if (it == ambiguous.end()) {
        it = ambiguous.emplace(key, detail::hasAmbiguousFace(field, iso, q.x(), q.y(), q.z())).first;
        c.ambiguousCubes += it->second;
      }
      return it->second;
    };
    auto triArea = [](const std::vector<Eigen::Vector3d>& w, const std::array<std::uint32_t, 3>& t) {
      return 0.5 * (w[t[1]] - w[t[0]]).cross(w[t[2]] - w[t[0]]).norm();
    };
    // Per plain cube, its triangles as sorted triples of our vertex ids (flying-edges points
    // are renamed to our nearest vertex), to tell a different triangulation of the same
    // polygon from a different polygon.
    using Triples = std::vector<std::array<std::uint32_t, 3>>;
    std::unordered_map<std::int64_t, std::pair<Triples, Triples>> perCube;
    auto cubeKey = [&](const Eigen::Vector3i& q) {
      return std::int64_t(q.x()) + std::int64_t(field.dims[0]) * (q.y() + std::int64_t(field.dims[1]) * q.z());
    };
    auto sorted = [](std::array<std::uint32_t, 3> t) {
      std::sort(t.begin(), t.end());
      return t;
    };
    const detail::PointHash ourIds(ourIndex);
    std::vector<std::uint32_t> feToOurs(fe.indexPoints.size());
    for (std::size_t i = 0; i < fe.indexPoints.size(); ++i)
      feToOurs[i] = ourIds.nearestWithId(fe.indexPoints[i]).second;
    for (const auto& t : ours.triangles) {
      const Eigen::Vector3i q = detail::cubeOf(field, ourIndex, t);
      if (!isAmbiguous(q)) {
        ++c.ourTrianglesPlain;
        c.ourAreaPlain += triArea(ours.positions, t);
        perCube[cubeKey(q)].first.push_back(sorted(t));
      }
    }
    for (const auto& t : fe.triangles) {
      const Eigen::Vector3i q = detail::cubeOf(field, fe.indexPoints, t);
      if (!isAmbiguous(q)) {
        ++c.feTrianglesPlain;
        c.feAreaPlain += triArea(fe.points, t);
        perCube[cubeKey(q)].second.push_back(sorted({feToOurs[t[0]], feToOurs[t[1]], feToOurs[t[2]]}));
      }
    }
    for (auto& [key, lists] : perCube) {
      ++c.plainCubes;
      if (lists.first.size() != lists.second.size()) {
        ++c.plainCubesOtherCount;
        continue;
      }
      std::sort(lists.first.begin(), lists.first.end());
      std::sort(lists.second.begin(), lists.second.end());
      if (lists.first != lists.second)
        ++c.plainCubesOtherDiagonals;
    }
  }

  scenarios::DistanceOptions dopt;
  dopt.toleranceMm = c.cellMm;
  dopt.spacingMm = c.cellMm / 2; // plus every triangle corner, which the scoring probes exactly
  const auto th = Clock::now();
  c.hausdorffMm = scenarios::compareSurfaces(detail::soup(ours.positions, ours.triangles),
                                             detail::soup(fe.points, fe.triangles), dopt)
                      .hausdorffMm;
  c.hausdorffMs = ms(th);
  c.compareMs = ms(t0);
  return c;
}

/// A volume sampled on its own voxel lattice (no resampling), as `incise mesh` does without
/// --spacing: the voxel lattice, its index->world transform and a one-sample outside border.
struct LoadedField {
  volumes::Volume volume;
  volumes::SampledField field;
  engine::LatticeFieldView view() const { return scenarios::latticeView(field); }
};

/// Reads @p pathOrSpec (file or "phantom:...") and samples it on its voxel lattice.
inline LoadedField loadField(const std::string& pathOrSpec) {
  LoadedField l;
  l.volume = volumes::readVolume(pathOrSpec);
  l.field = volumes::sampleField(l.volume, volumes::FieldOptions{});
  return l;
}

/// One line with every figure of @p c, for the test log.
inline std::string summary(const std::string& name, float iso, const FlyingEdgesComparison& c) {
  char buf[2048];
  std::snprintf(buf, sizeof buf,
                "%s iso %g: triangles ours %zu / flying edges %zu (%+.3f%%); area ours %.1f / fe %.1f mm2 "
                "(%+.4f%%); Hausdorff %.4f mm (cell %.3f mm, smallest step %.3f mm); %zu cubes with an ambiguous face; "
                "elsewhere triangles ours %zu / fe %zu, area ours %.1f / fe %.1f mm2 (%+.5f%%), %zu cubes, %zu triangulated "
                "with other diagonals, %zu with another triangle count; vertices ours %zu (on edge %zu, clamped %zu, "
                "off edge %zu, on corner %zu) / fe %zu; max fe->ours %.2e, ours->fe %.2e, excess over clamp "
                "%.2e index units (tolerance %.2e); unmatched fe %zu, ours %zu; valid %d; "
                "mesh %.0f ms, fe %.0f ms, compare %.0f ms (validate %.0f, Hausdorff %.0f)",
                name.c_str(), double(iso), c.ourTriangles, c.feTriangles,
                100.0 * (double(c.ourTriangles) - double(c.feTriangles)) / double(std::max<std::size_t>(c.feTriangles, 1)),
                c.ourArea, c.feArea, 100.0 * (c.ourArea - c.feArea) / std::max(c.feArea, 1e-300), c.hausdorffMm,
                c.cellMm, c.minStepMm, c.ambiguousCubes, c.ourTrianglesPlain, c.feTrianglesPlain, c.ourAreaPlain,
                c.feAreaPlain, 100.0 * (c.ourAreaPlain - c.feAreaPlain) / std::max(c.feAreaPlain, 1e-300), c.plainCubes,
                c.plainCubesOtherDiagonals, c.plainCubesOtherCount, c.ourVertices, c.ourOnEdge, c.ourClamped, c.ourOffEdge, c.ourOnCorner, c.fePoints,
                c.maxFeToOurs, c.maxOursToFe, c.maxExcess, c.toleranceIndex, c.feUnmatched, c.oursUnmatched,
                int(c.valid), c.meshMs, c.feMs, c.compareMs, c.validateMs, c.hausdorffMs);
  return buf;
}

/// Prints and records the summary line of @p c; returns it for assertion messages.
inline std::string report(const std::string& name, float iso, const FlyingEdgesComparison& c) {
  const std::string s = summary(name, iso, c);
  std::printf("[flying-edges] %s\n", s.c_str());
  ::testing::Test::RecordProperty("summary", s);
  return s;
}

/// The checks that hold whatever the ambiguous faces: (a) vertex positions, (b) triangle
/// counts within 1% and (d) area within 0.5% over the cubes without an ambiguous face, (c)
/// symmetric Hausdorff distance under one cell (the mean lattice step: where the two differ
/// on an ambiguous face the surfaces part by up to half a face diagonal, which on an
/// anisotropic lattice exceeds the smallest step) and (e) the map's validity.
inline void expectAgreement(const std::string& name, float iso, const FlyingEdgesComparison& c) {
  const std::string s = report(name, iso, c);
  ASSERT_GT(c.feTriangles, 0u) << "flying edges found no surface: " << s;
  // (a) positions: both directions within 1e-3 of a cell (plus float slack), and our vertices
  // off their flying-edges partner by no more than the clamp explains.
  EXPECT_EQ(c.feUnmatched, 0u) << "flying-edges points with none of our vertices within "
                               << c.toleranceIndex << " index units (max " << c.maxFeToOurs << "): " << s;
  EXPECT_EQ(c.oursUnmatched, 0u) << "our on-edge vertices with no flying-edges point within "
                                 << c.toleranceIndex << " index units (max " << c.maxOursToFe << "): " << s;
  EXPECT_LE(c.maxExcess, c.slackIndex) << "an on-edge vertex is farther from flying edges than its clamp offset: " << s;
  EXPECT_EQ(c.ourOnEdge, c.fePoints) << "one vertex per crossed edge expected on both sides: " << s;
  EXPECT_EQ(c.ourOnCorner, 0u) << "boundary vertices on lattice corners: " << s;
  // (b) triangle counts within 1% where no face is ambiguous.
  ASSERT_GT(c.feTrianglesPlain, 0u) << s;
  const double triRel =
      std::abs(double(c.ourTrianglesPlain) - double(c.feTrianglesPlain)) / double(c.feTrianglesPlain);
  EXPECT_LE(triRel, 0.01) << "triangle counts outside ambiguous cubes ours " << c.ourTrianglesPlain
                          << " vs flying edges " << c.feTrianglesPlain << " differ by " << 100 * triRel << "%: " << s;
  // (c) symmetric Hausdorff distance under one cell.
  EXPECT_LT(c.hausdorffMm, c.cellMm) << "Hausdorff " << c.hausdorffMm << " mm vs cell " << c.cellMm << " mm: " << s;
  // (d) area within 0.5% where no face is ambiguous (the rest: other diagonals of the same
  // marching-cubes polygons).
  const double areaRel = std::abs(c.ourAreaPlain - c.feAreaPlain) / c.feAreaPlain;
  EXPECT_LE(areaRel, 0.005) << "areas outside ambiguous cubes ours " << c.ourAreaPlain << " vs flying edges "
                            << c.feAreaPlain << " mm2 differ by " << 100 * areaRel << "%: " << s;
  // (e) the map itself.
  EXPECT_TRUE(c.valid) << "validate() failed:\n" << c.problems << s;
}

/// (b) and (d) over the whole surface: triangle counts within 1% and area within 0.5%. They
/// hold where ambiguous faces are rare (smooth phantoms, CT skin); where many are decided
/// differently by the asymptotic decider and VTK's case table they need not.
inline void expectWholeSurfaceAgreement(const std::string& name, float iso, const FlyingEdgesComparison& c) {
  const std::string s = summary(name, iso, c);
  ASSERT_GT(c.feTriangles, 0u) << "flying edges found no surface: " << s;
  const double triRel = std::abs(double(c.ourTriangles) - double(c.feTriangles)) / double(c.feTriangles);
  EXPECT_LE(triRel, 0.01) << "triangle counts ours " << c.ourTriangles << " vs flying edges " << c.feTriangles
                          << " differ by " << 100 * triRel << "%: " << s;
  const double areaRel = std::abs(c.ourArea - c.feArea) / c.feArea;
  EXPECT_LE(areaRel, 0.005) << "areas ours " << c.ourArea << " vs flying edges " << c.feArea << " mm2 differ by "
                            << 100 * areaRel << "%: " << s;
}

} // namespace incise::reference
