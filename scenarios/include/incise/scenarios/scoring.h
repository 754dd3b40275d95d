// Cut scoring: how well an achieved cut matches a reference surface.
//
// Two comparisons use the same machinery, both in rest coordinates (mm) so that deformation
// never counts as error:
//   fidelity = achieved cut vs the blade's swept surface (the simulator's error),
//   accuracy = achieved cut vs the planned incision (the trainee's score).
// Surfaces are plain triangle soups. Each is sampled deterministically (stratified, area
// weighted) and every sample is measured by its exact distance to the other soup's nearest
// triangle (an AABB tree answers the nearest-triangle queries). Samples are processed in
// parallel, but every result is independent of the thread count: per-sample values are
// written to fixed slots and reduced serially in sample order.
//
// Definitions (A = achieved cut, B = reference surface, d(x, S) = distance from x to S):
//   directed Hausdorff  h(A,B) = max over A's samples of d(a, B)
//   Hausdorff           max(h(A,B), h(B,A))
//   mean                (integral over A of d(a,B) + integral over B of d(b,A)) / (|A| + |B|)
//   RMS                 sqrt of the same with d^2
//   HD95                max(p95(A,B), p95(B,A)): the larger of the two directed 95th
//                       percentiles, p95(A,B) being the smallest sample distance of A at which
//                       the cumulative area of A's samples (sorted by distance) reaches 0.95|A|
//   completeness        share of B's area within tau of A  (area of B with d(b,A) <= tau) / |B|
//   precision           share of A's area within tau of B  (area of A with d(a,B) <= tau) / |A|
//   *_fixed             the same two shares at a fixed tolerance (0.25 mm), independent of
//                       the cell size and of tau
// Empty soups: if both are empty the surfaces agree (distances 0, shares 1). If only one is
// empty, every distance is +infinity (null in JSON) and both shares are 0.
// Integrals are sample sums, so values carry a sampling error of about the sample spacing
// (default tolerance / 4). The maxima also probe every triangle corner (with zero weight), so
// the Hausdorff distance is exact where the farthest point is a corner (over- and under-cuts,
// offsets) and otherwise a lower bound by at most about one spacing.
#pragma once

#include <array>
#include <cstdint>
#include <limits>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <nlohmann/json.hpp>

namespace incise::scenarios {

/// A triangle soup in rest coordinates. Triangles index into vertices; orientation is ignored.
struct TriangleSoup {
  std::vector<Eigen::Vector3d> vertices;              ///< mm
  std::vector<std::array<std::uint32_t, 3>> triangles; ///< vertex ids, each < vertices.size()

  bool empty() const { return triangles.empty(); }
};

/// Total area of a soup.
/// @param[in] soup triangles (degenerate ones count 0)
/// @return area in mm^2
double soupArea(const TriangleSoup& soup);

/// Area-weighted samples of a soup. Sample i stands for areas[i] mm^2 of triangle triangles[i].
struct SurfaceSamples {
  std::vector<Eigen::Vector3d> points;  ///< mm
  std::vector<double> areas;            ///< mm^2 per sample; they sum to soupArea()
  std::vector<std::uint32_t> triangles; ///< source triangle of each sample
};

/// Deterministic stratified sampling. Triangle t is cut into k^2 congruent sub-triangles with
/// k = clamp(ceil(longest edge / spacing), 1, maxSubdivisions), and each sub-triangle gives
/// one sample at its centroid weighted by area(t) / k^2. So every triangle gets at least its
/// centroid, every point of a triangle lies within about one spacing of a sample, and samples
/// come out in triangle order.
/// @param[in] soup            the surface
/// @param[in] spacingMm       target sample spacing, mm, > 0
/// @param[in] maxSubdivisions upper bound on k (at most maxSubdivisions^2 samples a triangle)
/// @return samples; throws InputError for a non-positive spacing or a bad vertex id
SurfaceSamples sampleSurface(const TriangleSoup& soup, double spacingMm, int maxSubdivisions = 64);

/// Exact closest point of triangle (a, b, c) to p (Voronoi regions of vertices, edges and
/// face; degenerate triangles fall back to their edges).
/// @return the closest point, mm
Eigen::Vector3d closestPointOnTriangle(const Eigen::Vector3d& p, const Eigen::Vector3d& a,
                                       const Eigen::Vector3d& b, const Eigen::Vector3d& c);

/// Exact Euclidean distance from p to triangle (a, b, c), mm.
double pointTriangleDistance(const Eigen::Vector3d& p, const Eigen::Vector3d& a,
                             const Eigen::Vector3d& b, const Eigen::Vector3d& c);

/// Axis-aligned bounding-box tree over a soup's triangles for nearest-triangle queries. Built
/// top-down with a median split of triangle centroids along the longest axis, at most 4
/// triangles a leaf. It copies the triangle corners it needs, so the soup may go away.
/// Queries are const and thread-safe.
class TriangleBvh {
public:
  /// Result of a nearest query; triangle == kNone when nothing lies within the search radius.
  struct Nearest {
    static constexpr std::uint32_t kNone = std::numeric_limits<std::uint32_t>::max();
    std::uint32_t triangle = kNone; ///< index into the soup's triangles
    double distanceMm = std::numeric_limits<double>::infinity(); ///< mm
    Eigen::Vector3d point = Eigen::Vector3d::Zero();              ///< closest point, mm
  };

  TriangleBvh() = default;
  /// @param[in] soup the triangles; throws InputError for a bad vertex id
  explicit TriangleBvh(const TriangleSoup& soup);

  /// Nearest triangle to p within maxDistanceMm (exclusive). Ties go to the triangle met first
  /// in the (fixed) traversal order, so the answer is deterministic.
  Nearest nearest(const Eigen::Vector3d& p,
                  double maxDistanceMm = std::numeric_limits<double>::infinity()) const;

  /// The same distance as nearest(p), but the search starts with the hint triangle's distance
  /// as its bound, which prunes most of the tree when the hint is near (such as the answer for
  /// the previous of a run of nearby points). The distance never depends on the hint; on an
  /// exact tie between triangles the one returned may.
  /// @param[in] hintTriangle a soup triangle id, or Nearest::kNone for no hint
  Nearest nearest(const Eigen::Vector3d& p, std::uint32_t hintTriangle) const;

  bool empty() const { return nodes_.empty(); }
  std::size_t triangleCount() const { return triIds_.size(); }

private:
  struct Node {
    Eigen::Vector3d lo, hi;   ///< box, mm
    std::uint32_t first = 0;  ///< leaf: first slot in triIds_/corners_; inner: right child
    std::uint32_t count = 0;  ///< leaf: triangle count (> 0); inner: 0 (left child = next node)
  };
  std::vector<Node> nodes_;
  Nearest search(const Eigen::Vector3d& p, double best2, std::uint32_t slot) const;

  std::vector<std::uint32_t> triIds_;              ///< soup triangle id per slot
  std::vector<std::uint32_t> slotOf_;              ///< slot per soup triangle id
  std::vector<std::array<Eigen::Vector3d, 3>> corners_; ///< triangle corners per slot, mm
};

/// One direction of a surface comparison: the samples of a "from" surface measured against a
/// "to" surface.
struct DirectedDistance {
  double maxMm = 0.0;          ///< directed Hausdorff over samples and corners, mm (+inf when
                               ///< "to" is empty)
  double meanMm = 0.0;         ///< area-weighted mean distance, mm
  double rmsMm = 0.0;          ///< area-weighted RMS distance, mm
  double areaMm2 = 0.0;        ///< area of the "from" surface, mm^2
  double areaWithinMm2 = 0.0;  ///< area of "from" within tolerance of "to", mm^2
  double areaWithinFixedMm2 = 0.0; ///< area of "from" within the fixed tolerance of "to", mm^2
  double p95Mm = 0.0;          ///< directed percentile (DistanceOptions::percentile), mm
  std::size_t sampleCount = 0; ///< samples of "from"
};

/// Options of a surface comparison.
struct DistanceOptions {
  double toleranceMm = 1.0;     ///< tau for completeness and precision, mm, > 0
  double spacingMm = 0.0;       ///< sample spacing, mm; 0 = toleranceMm / 4
  double percentile = 0.95;     ///< the "95" of HD95, in (0, 1]
  int maxSubdivisions = 64;     ///< cap on per-triangle subdivisions (see sampleSurface)
  double fixedToleranceMm = 0.25; ///< tolerance of completeness_fixed / precision_fixed, mm, > 0
};

/// Symmetric comparison of an achieved surface A against a reference B (see the definitions
/// at the top of this file). Also the fidelity result (B = the swept surface).
struct SurfaceDistance {
  double hausdorffMm = 0.0; ///< mm; +inf when exactly one surface is empty
  double hd95Mm = 0.0;      ///< mm; +inf likewise
  double meanMm = 0.0;      ///< mm; +inf likewise
  double rmsMm = 0.0;       ///< mm; +inf likewise
  double completeness = 1.0; ///< share of B's area within tolerance of A, [0, 1]
  double precision = 1.0;    ///< share of A's area within tolerance of B, [0, 1]
  double completenessFixed = 1.0; ///< share of B's area within the fixed tolerance of A
  double precisionFixed = 1.0;    ///< share of A's area within the fixed tolerance of B
  double fixedToleranceMm = 0.25; ///< the fixed tolerance used, mm
  double toleranceMm = 1.0;  ///< the tau used, mm
  double spacingMm = 0.25;   ///< the sample spacing used, mm
  DirectedDistance achievedToReference; ///< A's samples against B
  DirectedDistance referenceToAchieved; ///< B's samples against A
};

/// Compares achieved A with reference B.
/// @param[in] achieved  A, mm
/// @param[in] reference B, mm
/// @param[in] options   tolerance and sampling; throws InputError for invalid values
SurfaceDistance compareSurfaces(const TriangleSoup& achieved, const TriangleSoup& reference,
                                const DistanceOptions& options = {});

/// Fidelity of the simulated cut: the achieved cut faces against the blade's swept surface.
/// Same as compareSurfaces(achieved, swept, options).
SurfaceDistance scoreFidelity(const TriangleSoup& achieved, const TriangleSoup& swept,
                              const DistanceOptions& options = {});

/// The planned incision: a path on the skin and a depth into the tissue.
struct PlannedIncision {
  std::vector<Eigen::Vector3d> path; ///< mm, points on the skin in cutting order, >= 2, distinct
  std::vector<double> depthMm;       ///< mm, > 0: one per path point, or one value for all
  double toleranceMm = 1.0;          ///< tau, mm, > 0
  /// Unit directions into the tissue per path point (the negated skin normal); empty: every
  /// point uses defaultInward. They should be roughly perpendicular to the path.
  std::vector<Eigen::Vector3d> inward;
  Eigen::Vector3d defaultInward{0.0, 0.0, -1.0}; ///< into the tissue; default: skin normal +z
};

/// True when a depth direction crosses a path segment clearly enough to measure depth along
/// it: at least 10 degrees from the segment (depth is measured along the direction, so nearer
/// to parallel a small step along the path reads as a large depth). Any lengths.
bool depthDirectionCrosses(const Eigen::Vector3d& segment, const Eigen::Vector3d& direction);

/// Length of a polyline, mm.
double pathLengthMm(const std::vector<Eigen::Vector3d>& path);

/// The planned cut surface: a triangle strip whose vertex 2i is path[i] and vertex 2i+1 is
/// path[i] + depth[i] * inward[i]; segment i gives triangles 2i and 2i+1.
/// @param[in] plan validated here; throws InputError naming the field and the fix
TriangleSoup buildPlannedSurface(const PlannedIncision& plan);

/// Cut faces that the cutter tagged as lying in one no-go structure, with creation times.
struct NoGoFaces {
  std::string name = "no-go";             ///< structure name, for the report
  TriangleSoup faces;                     ///< mm
  std::vector<double> creationTimesS;     ///< s, one per triangle (empty: time unknown)
};

/// No-go contact of one structure, or of all together.
struct NoGoResult {
  std::string name;     ///< structure name ("" for the total)
  bool touched = false; ///< any tagged cut face
  double areaMm2 = 0.0; ///< area of the tagged faces, mm^2
  double firstTimeS = std::numeric_limits<double>::infinity(); ///< s; +inf if none (or unknown)
};

/// Options of the accuracy comparison; the tolerance comes from the plan.
struct AccuracyOptions {
  double spacingMm = 0.0;         ///< sample spacing, mm; 0 = plan tolerance / 4
  double stationSpacingMm = 1.0;  ///< target distance between depth stations along the path, mm
  double lengthDepthMm = 0.5;     ///< achieved length counts cut deeper than this, mm
  double lateralWindowMm = 0.0;   ///< depth and length see cut within this sideways offset of
                                  ///< the plan, mm; 0 = 3 * plan tolerance
  double percentile = 0.95;       ///< the "95" of HD95
  int maxSubdivisions = 64;       ///< cap on per-triangle subdivisions (see sampleSurface)
};

/// Per-station profile along the incision, for plots. Station k sits at arc length arcMm[k];
/// stations split [0, planned length] into equal slabs of about stationSpacingMm, and the
/// station's slab is the part of space whose projection on the path falls in its interval.
struct DepthProfile {
  std::vector<double> arcMm;             ///< station arc length along the path, mm
  std::vector<double> plannedDepthMm;    ///< planned depth (interpolated), mm
  std::vector<double> achievedDepthMm;   ///< deepest achieved cut in the slab, mm (0 if none)
  std::vector<double> depthErrorMm;      ///< achieved - planned, mm; > 0 over-cut
  std::vector<double> lateralDeviationMm; ///< area-weighted mean sideways offset of the
                                          ///< achieved cut in the slab, mm (0 if none)
  std::vector<std::uint8_t> hasCut;      ///< 1: achieved cut within the lateral window
  std::vector<std::uint8_t> hasSamples;  ///< 1: any achieved cut in the slab (deviation valid)
};

/// Signed depth error statistics over the stations (a station without cut counts -planned).
struct DepthError {
  double meanMm = 0.0;    ///< mean signed error, mm
  double maxMm = 0.0;     ///< largest signed error (worst over-cut), mm
  double minMm = 0.0;     ///< smallest signed error (worst under-cut), mm
  double meanAbsMm = 0.0; ///< mean |error|, mm
  double maxAbsMm = 0.0;  ///< largest |error|, mm
  double tooDeepMm = 0.0;    ///< mean error over the stations cut too deep (error > deadband), mm; 0 if none
  double tooShallowMm = 0.0; ///< mean error over the stations cut too shallow (error < -deadband), mm (<= 0); 0 if none
  std::size_t tooDeepStations = 0, tooShallowStations = 0, stations = 0;
};
/// Depth errors within this many mm of zero count as neither too deep nor too shallow.
constexpr double kDepthDeadbandMm = 0.01;

/// Accuracy of an achieved cut against the plan.
struct AccuracyResult {
  SurfaceDistance distance;       ///< achieved (A) vs planned surface (B), tau = plan tolerance
  DepthError depthError;          ///< over the stations
  DepthProfile profile;           ///< per station
  double plannedLengthMm = 0.0;   ///< path length, mm
  double achievedLengthMm = 0.0;  ///< extent along the path of cut deeper than lengthDepthMm, mm
  double plannedAreaMm2 = 0.0;    ///< mm^2
  double achievedAreaMm2 = 0.0;   ///< mm^2
  double damageAreaMm2 = 0.0;     ///< achieved area farther than tolerance from the plan, mm^2
  NoGoResult noGo;                ///< all structures together
  std::vector<NoGoResult> noGoStructures; ///< per structure, in input order
  double score = 0.0;             ///< cutScore(*this), 0..100
};

/// Scores an achieved cut against the plan.
///
/// Depth and length use the path frame of the segment nearest to each achieved triangle's
/// centroid, an oblique frame: arc length s along the segment (not clamped at the path's two
/// ends), depth along the segment's inward direction as given (the mean of its two points'; not
/// made perpendicular to the segment, so the planned surface has exactly its planned depth) and
/// sideways offset from the plane of the two. Each achieved triangle is clipped exactly against the station slabs
/// and the lateral window, so the deepest point of a slab is exact for straight paths.
/// Achieved length = max s - min s over the achieved cut that lies deeper than lengthDepthMm
/// and within the lateral window (0 if none); gaps inside that extent are not subtracted.
///
/// @param[in] achieved the achieved cut-wall faces in rest space, mm
/// @param[in] plan     the planned incision (validated; InputError on bad values)
/// @param[in] noGo     cut faces tagged per no-go structure (may be empty)
/// @param[in] options  sampling and station settings
AccuracyResult scoreAccuracy(const TriangleSoup& achieved, const PlannedIncision& plan,
                             const std::vector<NoGoFaces>& noGo = {},
                             const AccuracyOptions& options = {});

// The cut score, 0..100, exactly as cutScore() computes it:
//
//   tau    = plan tolerance (mm)
//   C      = completeness            P = precision
//   e_dev  = min(1, mean_mm / tau)                       (symmetric mean deviation)
//   e_dep  = min(1, depth_error.mean_abs_mm / tau)
//   e_dmg  = min(1, damage_area_mm2 / planned_area_mm2)
//   score  = 100 * ( 0.30 * C + 0.20 * P + 0.20 * (1 - e_dev)
//                    + 0.20 * (1 - e_dep) + 0.10 * (1 - e_dmg) )
//   score  = 0                 if the achieved cut is empty
//   score  = min(score, 40)    if any no-go structure was touched
//
// A perfect cut scores 100; each error term only lowers it, and a cut that is everywhere
// worse than one tolerance scores 0 (before the no-go cap).

/// The cut score of an accuracy result (formula above).
double cutScore(const AccuracyResult& result);

/// JSON of a surface comparison: hausdorff_mm, hd95_mm, mean_mm, rms_mm (null when
/// infinite), completeness, precision, tolerance_mm, spacing_mm, area_achieved_mm2,
/// area_reference_mm2.
nlohmann::json toJson(const SurfaceDistance& distance);

/// JSON of an accuracy result: the surface keys above plus depth_error_mm {mean, max, min,
/// mean_abs, max_abs}, length_mm {planned, achieved}, damage_area_mm2, no_go {touched,
/// area_mm2, first_time_s (null if none), structures [...]}, score, and profile {arc_mm,
/// planned_depth_mm, achieved_depth_mm, depth_error_mm, lateral_deviation_mm} (arrays, one
/// entry a station; achieved depth is 0 where the station has no cut, lateral deviation null
/// where its slab holds no achieved cut). Non-finite numbers are written as null.
nlohmann::json toJson(const AccuracyResult& result);

} // namespace incise::scenarios
