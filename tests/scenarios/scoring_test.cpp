// Tests of the cut-scoring metrics against answers derived independently of the code:
// closed-form distances between planes and strips, brute-force nearest queries, and exact
// areas of the planned strip within tolerance.
#include "incise/scenarios/scoring.h"

#include <cmath>
#include <random>

#include <Eigen/Geometry>
#include <gtest/gtest.h>
#include <tbb/global_control.h>

#include "incise/base/error.h"

namespace incise::scenarios {
namespace {

using Eigen::Vector3d;

// Axis-aligned rectangle [x0, x1] x [y0, y1] at height z, split into nx x ny quads.
TriangleSoup rectangle(double x0, double x1, double y0, double y1, double z, int nx = 4,
                       int ny = 4) {
  TriangleSoup s;
  for (int j = 0; j <= ny; ++j)
    for (int i = 0; i <= nx; ++i)
      s.vertices.emplace_back(x0 + (x1 - x0) * i / nx, y0 + (y1 - y0) * j / ny, z);
  auto id = [&](int i, int j) { return static_cast<std::uint32_t>(j * (nx + 1) + i); };
  for (int j = 0; j < ny; ++j)
    for (int i = 0; i < nx; ++i) {
      s.triangles.push_back({id(i, j), id(i + 1, j), id(i + 1, j + 1)});
      s.triangles.push_back({id(i, j), id(i + 1, j + 1), id(i, j + 1)});
    }
  return s;
}

TriangleSoup concat(const TriangleSoup& a, const TriangleSoup& b) {
  TriangleSoup s = a;
  const auto off = static_cast<std::uint32_t>(a.vertices.size());
  s.vertices.insert(s.vertices.end(), b.vertices.begin(), b.vertices.end());
  for (auto t : b.triangles)
    s.triangles.push_back({t[0] + off, t[1] + off, t[2] + off});
  return s;
}

// Straight incision along +x on the flat skin z = 0, cut downwards.
PlannedIncision straightPlan(double x0, double x1, double y, double depth, int points,
                             double tol = 1.0) {
  PlannedIncision p;
  for (int i = 0; i < points; ++i)
    p.path.emplace_back(x0 + (x1 - x0) * i / (points - 1), y, 0.0);
  p.depthMm = {depth};
  p.toleranceMm = tol;
  return p;
}

// Reference distance by a different route: project on the plane, test the barycentric
// coordinates, otherwise the nearest of the three edges.
double referenceDistance(const Vector3d& p, const Vector3d& a, const Vector3d& b,
                         const Vector3d& c) {
  const Vector3d n = (b - a).cross(c - a).normalized();
  const Vector3d q = p - (p - a).dot(n) * n;
  const double area = (b - a).cross(c - a).dot(n);
  const double u = (c - b).cross(q - b).dot(n) / area;
  const double v = (a - c).cross(q - c).dot(n) / area;
  const double w = 1.0 - u - v;
  if (u >= 0 && v >= 0 && w >= 0)
    return std::abs((p - a).dot(n));
  auto seg = [&](const Vector3d& s, const Vector3d& e) {
    const double t = std::clamp((p - s).dot(e - s) / (e - s).squaredNorm(), 0.0, 1.0);
    return (s + t * (e - s) - p).norm();
  };
  return std::min({seg(a, b), seg(b, c), seg(c, a)});
}

TEST(PointTriangleDistance, MatchesReferenceInEveryRegion) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> U(-2.0, 2.0);
  int face = 0, edgeOrVertex = 0;
  for (int it = 0; it < 20000; ++it) {
    const Vector3d a(U(rng), U(rng), U(rng)), b(U(rng), U(rng), U(rng)), c(U(rng), U(rng), U(rng));
    if ((b - a).cross(c - a).norm() < 1e-3)
      continue;
    const Vector3d p(2 * U(rng), 2 * U(rng), 2 * U(rng));
    const double ref = referenceDistance(p, a, b, c);
    const Vector3d q = closestPointOnTriangle(p, a, b, c);
    EXPECT_NEAR(pointTriangleDistance(p, a, b, c), ref, 1e-9 * (1 + ref)) << "case " << it;
    EXPECT_NEAR((q - p).norm(), ref, 1e-9 * (1 + ref));
    const Vector3d n = (b - a).cross(c - a).normalized();
    (std::abs(std::abs((p - a).dot(n)) - ref) < 1e-12 ? face : edgeOrVertex)++;
  }
  // Both kinds of region were exercised.
  EXPECT_GT(face, 500);
  EXPECT_GT(edgeOrVertex, 500);
}

TEST(PointTriangleDistance, VertexEdgeFaceExamples) {
  const Vector3d a(0, 0, 0), b(1, 0, 0), c(0, 1, 0);
  EXPECT_DOUBLE_EQ(pointTriangleDistance({0.2, 0.2, 3}, a, b, c), 3.0);                 // face
  EXPECT_DOUBLE_EQ(pointTriangleDistance({-3, -4, 0}, a, b, c), 5.0);                   // vertex a
  EXPECT_DOUBLE_EQ(pointTriangleDistance({0.5, -2, 0}, a, b, c), 2.0);                  // edge ab
  EXPECT_NEAR(pointTriangleDistance({1, 1, 0}, a, b, c), std::sqrt(0.5), 1e-15);         // edge bc
  EXPECT_DOUBLE_EQ(pointTriangleDistance({3, 0, 4}, a, b, c), std::sqrt(4.0 + 16.0));   // vertex b
  // A degenerate triangle (collinear) still answers by its edges.
  EXPECT_DOUBLE_EQ(pointTriangleDistance({0.5, 1, 0}, a, b, {2, 0, 0}), 1.0);
}

TEST(TriangleBvh, NearestMatchesBruteForce) {
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> U(0.0, 10.0), S(-0.5, 0.5);
  for (int soupSize : {1, 3, 17, 500}) {
    TriangleSoup soup;
    for (int t = 0; t < soupSize; ++t) {
      const Vector3d c(U(rng), U(rng), U(rng));
      for (int v = 0; v < 3; ++v)
        soup.vertices.push_back(c + Vector3d(S(rng), S(rng), S(rng)));
      const auto b = static_cast<std::uint32_t>(3 * t);
      soup.triangles.push_back({b, b + 1, b + 2});
    }
    const TriangleBvh bvh(soup);
    ASSERT_EQ(bvh.triangleCount(), static_cast<std::size_t>(soupSize));
    for (int q = 0; q < 300; ++q) {
      const Vector3d p(2 * U(rng) - 5, 2 * U(rng) - 5, 2 * U(rng) - 5);
      double best = std::numeric_limits<double>::infinity();
      for (const auto& t : soup.triangles)
        best = std::min(best, pointTriangleDistance(p, soup.vertices[t[0]], soup.vertices[t[1]],
                                                    soup.vertices[t[2]]));
      const auto hit = bvh.nearest(p);
      ASSERT_NE(hit.triangle, TriangleBvh::Nearest::kNone);
      EXPECT_NEAR(hit.distanceMm, best, 1e-12);
      const auto& t = soup.triangles[hit.triangle];
      EXPECT_NEAR(pointTriangleDistance(p, soup.vertices[t[0]], soup.vertices[t[1]],
                                        soup.vertices[t[2]]),
                  best, 1e-12);
      EXPECT_NEAR((hit.point - p).norm(), best, 1e-12);
      // Any hint gives the same distance.
      const auto hint = static_cast<std::uint32_t>(rng() % soup.triangles.size());
      EXPECT_EQ(bvh.nearest(p, hint).distanceMm, hit.distanceMm);
      EXPECT_EQ(bvh.nearest(p, TriangleBvh::Nearest::kNone).distanceMm, hit.distanceMm);
      // A radius below the answer finds nothing.
      EXPECT_EQ(bvh.nearest(p, 0.999 * best).triangle, TriangleBvh::Nearest::kNone);
    }
  }
  EXPECT_TRUE(TriangleBvh(TriangleSoup{}).empty());
}

TEST(SampleSurface, AreaWeightsSumToAreaAndEveryTriangleIsSampled) {
  TriangleSoup s = rectangle(0, 3, 0, 2, 0, 3, 1);
  s.vertices.emplace_back(100, 0, 0);
  s.vertices.emplace_back(100.001, 0, 0);
  s.vertices.emplace_back(100, 0.001, 0);
  const auto n = static_cast<std::uint32_t>(s.vertices.size());
  s.triangles.push_back({n - 3, n - 2, n - 1}); // tiny: gets its centroid
  const SurfaceSamples smp = sampleSurface(s, 0.25);
  double total = 0;
  std::vector<int> perTri(s.triangles.size(), 0);
  for (std::size_t i = 0; i < smp.points.size(); ++i) {
    total += smp.areas[i];
    perTri[smp.triangles[i]]++;
  }
  EXPECT_NEAR(total, soupArea(s), 1e-12);
  EXPECT_NEAR(soupArea(s), 6.0 + 0.5e-6, 1e-12);
  for (int c : perTri)
    EXPECT_GE(c, 1);
  EXPECT_EQ(perTri.back(), 1);
  // 1 x 2 right triangles with spacing 0.25: the hypotenuse (sqrt 5) needs k = 9.
  EXPECT_EQ(perTri[0], 81);
  EXPECT_THROW(sampleSurface(s, 0.0), InputError);
}

TEST(CompareSurfaces, ParallelPlanesOffsetByD) {
  const double d = 0.7;
  const TriangleSoup a = rectangle(0, 10, 0, 5, 0, 3, 2), b = rectangle(0, 10, 0, 5, d, 5, 4);
  DistanceOptions opt;
  opt.toleranceMm = 1.0;
  const SurfaceDistance r = compareSurfaces(a, b, opt);
  EXPECT_NEAR(r.hausdorffMm, d, 1e-12);
  EXPECT_NEAR(r.hd95Mm, d, 1e-12);
  EXPECT_NEAR(r.meanMm, d, 1e-12);
  EXPECT_NEAR(r.rmsMm, d, 1e-12);
  EXPECT_DOUBLE_EQ(r.completeness, 1.0);
  EXPECT_DOUBLE_EQ(r.precision, 1.0);
  EXPECT_NEAR(r.achievedToReference.areaMm2, 50.0, 1e-9);
  opt.toleranceMm = 0.5;
  const SurfaceDistance tight = compareSurfaces(a, b, opt);
  EXPECT_DOUBLE_EQ(tight.completeness, 0.0);
  EXPECT_DOUBLE_EQ(tight.precision, 0.0);
}

TEST(CompareSurfaces, PlaneAgainstItselfIsZero) {
  const TriangleSoup a = rectangle(-3, 4, 1, 6, 2.5, 5, 3);
  const SurfaceDistance r = scoreFidelity(a, a);
  EXPECT_LT(r.hausdorffMm, 1e-12);
  EXPECT_LT(r.hd95Mm, 1e-12);
  EXPECT_LT(r.meanMm, 1e-12);
  EXPECT_LT(r.rmsMm, 1e-12);
  EXPECT_DOUBLE_EQ(r.completeness, 1.0);
  EXPECT_DOUBLE_EQ(r.precision, 1.0);
}

TEST(CompareSurfaces, Hd95IsTheLargerOfTheTwoDirectedPercentiles) {
  // A = B (100 mm^2) plus a 10 mm^2 flap 3 mm above it. Pooled, 200 of 210 mm^2 lie at
  // distance 0 (95.2 %), which would give 0; directed from A only 100 of 110 mm^2 (90.9 %) do,
  // so p95(A, B) = 3 mm, p95(B, A) = 0 and HD95 = 3 mm.
  const TriangleSoup b = rectangle(0, 10, 0, 10, 0);
  const TriangleSoup a = concat(b, rectangle(2, 7, 2, 4, 3.0, 1, 1));
  const SurfaceDistance r = compareSurfaces(a, b, DistanceOptions{});
  EXPECT_NEAR(r.achievedToReference.p95Mm, 3.0, 1e-12);
  EXPECT_LT(r.referenceToAchieved.p95Mm, 1e-12);
  EXPECT_NEAR(r.hd95Mm, 3.0, 1e-12);
}

TEST(CompareSurfaces, FixedToleranceSharesDoNotDependOnTau) {
  // A is B lifted by 0.5 mm: within tau = 1 everywhere, never within the fixed 0.25 mm.
  const TriangleSoup b = rectangle(0, 10, 0, 10, 0);
  const TriangleSoup a = rectangle(0, 10, 0, 10, 0.5);
  DistanceOptions opt;
  opt.toleranceMm = 1.0;
  const SurfaceDistance r = compareSurfaces(a, b, opt);
  EXPECT_DOUBLE_EQ(r.completeness, 1.0);
  EXPECT_DOUBLE_EQ(r.completenessFixed, 0.0);
  EXPECT_DOUBLE_EQ(r.precisionFixed, 0.0);
  opt.toleranceMm = 0.1;
  EXPECT_DOUBLE_EQ(compareSurfaces(a, b, opt).completenessFixed, 0.0);
}

TEST(ScoreAccuracy, TooDeepAndTooShallowAreMeansOverTheirOwnStations) {
  // Planned 4 mm over 20 mm; cut 5 mm deep over the first half and 3.5 mm over the second.
  // The signed mean (+0.25 mm) hides both errors; the split shows them.
  const TriangleSoup achieved = concat(buildPlannedSurface(straightPlan(0, 9.8, 0, 5, 8)),
                                       buildPlannedSurface(straightPlan(10.2, 20, 0, 3.5, 8)));
  const AccuracyResult r = scoreAccuracy(achieved, straightPlan(0, 20, 0, 4, 21));
  ASSERT_EQ(r.depthError.stations, 20u);
  EXPECT_EQ(r.depthError.tooDeepStations, 10u);
  EXPECT_EQ(r.depthError.tooShallowStations, 10u);
  EXPECT_NEAR(r.depthError.tooDeepMm, 1.0, 1e-9);
  EXPECT_NEAR(r.depthError.tooShallowMm, -0.5, 1e-9);
  EXPECT_NEAR(r.depthError.meanMm, 0.25, 1e-9);
  EXPECT_NEAR(r.depthError.meanAbsMm, 0.75, 1e-9);
}

TEST(CompareSurfaces, Hd95IsTheAreaWeightedPercentileOfEachDirection) {
  // A = B plus a 1 mm^2 flap 3 mm above it. Pooled area 201 mm^2, of which 200 at distance 0.
  const TriangleSoup b = rectangle(0, 10, 0, 10, 0);
  const TriangleSoup a = concat(b, rectangle(2, 3, 2, 3, 3.0, 1, 1));
  DistanceOptions opt;
  SurfaceDistance r = compareSurfaces(a, b, opt);
  EXPECT_NEAR(r.hausdorffMm, 3.0, 1e-12);
  EXPECT_LT(r.hd95Mm, 1e-12);
  EXPECT_NEAR(r.meanMm, 3.0 / 201.0, 1e-12);
  EXPECT_NEAR(r.rmsMm, std::sqrt(9.0 / 201.0), 1e-12);
  EXPECT_NEAR(r.precision, 100.0 / 101.0, 1e-12);
  EXPECT_DOUBLE_EQ(r.completeness, 1.0);
  opt.percentile = 0.999; // 200 / 201 < 0.999
  EXPECT_NEAR(compareSurfaces(a, b, opt).hd95Mm, 3.0, 1e-12);
}

TEST(PlannedSurface, StripAndLength) {
  PlannedIncision p = straightPlan(0, 20, 0, 5, 21);
  const TriangleSoup s = buildPlannedSurface(p);
  EXPECT_EQ(s.triangles.size(), 40u);
  EXPECT_NEAR(soupArea(s), 100.0, 1e-9);
  EXPECT_NEAR(pathLengthMm(p.path), 20.0, 1e-12);
  for (std::size_t i = 0; i < s.vertices.size(); i += 2)
    EXPECT_NEAR((s.vertices[i + 1] - s.vertices[i] - Vector3d(0, 0, -5)).norm(), 0, 1e-12);
  p.depthMm = {1, 2};
  EXPECT_THROW(buildPlannedSurface(p), InputError);
  p.depthMm = {-1};
  EXPECT_THROW(buildPlannedSurface(p), InputError);
  p.depthMm = {5};
  p.path.resize(1);
  EXPECT_THROW(buildPlannedSurface(p), InputError);
}

TEST(Accuracy, PerfectCutScores100) {
  const PlannedIncision plan = straightPlan(0, 20, 0, 5, 21);
  const TriangleSoup achieved = buildPlannedSurface(straightPlan(0, 20, 0, 5, 6));
  const AccuracyResult r = scoreAccuracy(achieved, plan);
  EXPECT_LT(r.distance.hausdorffMm, 1e-9);
  EXPECT_DOUBLE_EQ(r.distance.completeness, 1.0);
  EXPECT_DOUBLE_EQ(r.distance.precision, 1.0);
  EXPECT_NEAR(r.depthError.meanAbsMm, 0.0, 1e-9);
  EXPECT_NEAR(r.depthError.maxAbsMm, 0.0, 1e-9);
  EXPECT_NEAR(r.plannedLengthMm, 20.0, 1e-12);
  EXPECT_NEAR(r.achievedLengthMm, 20.0, 1e-9);
  EXPECT_NEAR(r.damageAreaMm2, 0.0, 1e-12);
  EXPECT_EQ(r.profile.arcMm.size(), 20u);
  EXPECT_NEAR(r.score, 100.0, 1e-6);
}

TEST(Accuracy, LateralShiftWithinAndBeyondTolerance) {
  const PlannedIncision plan = straightPlan(0, 20, 0, 5, 21);
  const AccuracyResult in = scoreAccuracy(buildPlannedSurface(straightPlan(0, 20, 0.5, 5, 9)), plan);
  EXPECT_DOUBLE_EQ(in.distance.completeness, 1.0);
  EXPECT_DOUBLE_EQ(in.distance.precision, 1.0);
  EXPECT_NEAR(in.distance.meanMm, 0.5, 1e-9);
  EXPECT_NEAR(in.distance.hausdorffMm, 0.5, 1e-9);
  EXPECT_NEAR(in.depthError.maxAbsMm, 0.0, 1e-9);
  EXPECT_NEAR(in.damageAreaMm2, 0.0, 1e-12);
  for (std::size_t k = 0; k < in.profile.arcMm.size(); ++k) {
    EXPECT_TRUE(in.profile.hasSamples[k]);
    EXPECT_NEAR(in.profile.lateralDeviationMm[k], 0.5, 1e-9);
  }
  const AccuracyResult out = scoreAccuracy(buildPlannedSurface(straightPlan(0, 20, 1.5, 5, 9)), plan);
  EXPECT_DOUBLE_EQ(out.distance.completeness, 0.0);
  EXPECT_DOUBLE_EQ(out.distance.precision, 0.0);
  EXPECT_NEAR(out.distance.hd95Mm, 1.5, 1e-9);
  EXPECT_NEAR(out.damageAreaMm2, 100.0, 1e-9);
  EXPECT_NEAR(out.depthError.maxAbsMm, 0.0, 1e-9); // within the 3 mm lateral window
  EXPECT_LT(out.score, in.score);
}

TEST(Accuracy, TooShallowCut) {
  const PlannedIncision plan = straightPlan(0, 20, 0, 5, 21);
  const AccuracyResult r = scoreAccuracy(buildPlannedSurface(straightPlan(0, 20, 0, 3, 11)), plan);
  EXPECT_NEAR(r.depthError.meanMm, -2.0, 1e-9);
  EXPECT_NEAR(r.depthError.maxMm, -2.0, 1e-9);
  EXPECT_NEAR(r.depthError.minMm, -2.0, 1e-9);
  for (double d : r.profile.achievedDepthMm)
    EXPECT_NEAR(d, 3.0, 1e-9);
  // The planned strip is within 1 mm of the achieved one down to depth 4 of 5.
  EXPECT_NEAR(r.distance.completeness, 0.8, 0.01);
  EXPECT_DOUBLE_EQ(r.distance.precision, 1.0);
  EXPECT_NEAR(r.distance.hausdorffMm, 2.0, 0.01);
  EXPECT_NEAR(r.achievedLengthMm, 20.0, 1e-9);
}

TEST(Accuracy, HalfLengthCut) {
  const PlannedIncision plan = straightPlan(0, 20, 0, 5, 21);
  const AccuracyResult r = scoreAccuracy(buildPlannedSurface(straightPlan(0, 10, 0, 5, 4)), plan);
  EXPECT_NEAR(r.achievedLengthMm / r.plannedLengthMm, 0.5, 1e-9);
  // Planned points up to 1 mm past the cut's end are within tolerance: (10 + 1) / 20.
  EXPECT_NEAR(r.distance.completeness, 0.55, 0.01);
  EXPECT_DOUBLE_EQ(r.distance.precision, 1.0);
  EXPECT_NEAR(r.depthError.meanMm, -2.5, 1e-9);
  EXPECT_NEAR(r.depthError.minMm, -5.0, 1e-9);
  EXPECT_EQ(r.profile.hasCut[5], 1);
  EXPECT_EQ(r.profile.hasCut[15], 0);
}

TEST(Accuracy, ScoreIsMonotoneInLateralError) {
  const PlannedIncision plan = straightPlan(0, 20, 0, 5, 21);
  double previous = 101.0;
  for (int i = 0; i <= 12; ++i) {
    const double shift = 0.25 * i;
    const double s = scoreAccuracy(buildPlannedSurface(straightPlan(0, 20, shift, 5, 9)), plan).score;
    EXPECT_LE(s, previous) << "shift " << shift;
    if (shift <= 1.0) {
      EXPECT_LT(s, previous) << "shift " << shift;
    }
    EXPECT_GE(s, 0.0);
    previous = s;
  }
  // Depth errors lower it too.
  double prevDepth = 101.0;
  for (double depth : {5.0, 4.5, 4.0, 3.5}) {
    const double s = scoreAccuracy(buildPlannedSurface(straightPlan(0, 20, 0, depth, 9)), plan).score;
    EXPECT_LT(s, prevDepth) << "depth " << depth;
    prevDepth = s;
  }
}

TEST(Accuracy, EmptyCutIsHandledWithoutNaN) {
  const PlannedIncision plan = straightPlan(0, 20, 0, 5, 21);
  const AccuracyResult r = scoreAccuracy(TriangleSoup{}, plan);
  EXPECT_DOUBLE_EQ(r.distance.completeness, 0.0);
  EXPECT_DOUBLE_EQ(r.distance.precision, 0.0);
  EXPECT_TRUE(std::isinf(r.distance.hausdorffMm));
  EXPECT_EQ(r.score, 0.0);
  EXPECT_EQ(r.achievedLengthMm, 0.0);
  EXPECT_NEAR(r.depthError.meanMm, -5.0, 1e-12);
  const nlohmann::json j = toJson(r);
  EXPECT_TRUE(j["hausdorff_mm"].is_null());
  EXPECT_TRUE(j["hd95_mm"].is_null());
  EXPECT_TRUE(j["mean_mm"].is_null());
  EXPECT_TRUE(j["rms_mm"].is_null());
  EXPECT_EQ(j["completeness"].get<double>(), 0.0);
  const std::string text = j.dump();
  EXPECT_EQ(text.find("nan"), std::string::npos);
  EXPECT_EQ(text.find("inf"), std::string::npos);
  // Both empty: the surfaces agree.
  const SurfaceDistance both = compareSurfaces(TriangleSoup{}, TriangleSoup{});
  EXPECT_EQ(both.hausdorffMm, 0.0);
  EXPECT_EQ(both.completeness, 1.0);
}

TEST(Accuracy, NoGoContactCapsTheScore) {
  const PlannedIncision plan = straightPlan(0, 20, 0, 5, 21);
  const TriangleSoup achieved = buildPlannedSurface(plan);
  NoGoFaces nerve;
  nerve.name = "nerve";
  nerve.faces = rectangle(5, 7, 0, 1, -4, 1, 1); // 2 mm^2 in two triangles
  nerve.creationTimesS = {2.5, 1.25};
  NoGoFaces untouched;
  untouched.name = "artery";
  const AccuracyResult r = scoreAccuracy(achieved, plan, {untouched, nerve});
  EXPECT_TRUE(r.noGo.touched);
  EXPECT_NEAR(r.noGo.areaMm2, 2.0, 1e-12);
  EXPECT_DOUBLE_EQ(r.noGo.firstTimeS, 1.25);
  ASSERT_EQ(r.noGoStructures.size(), 2u);
  EXPECT_FALSE(r.noGoStructures[0].touched);
  EXPECT_TRUE(r.noGoStructures[1].touched);
  EXPECT_DOUBLE_EQ(r.score, 40.0);
  const nlohmann::json j = toJson(r);
  EXPECT_EQ(j["no_go"]["touched"], true);
  EXPECT_DOUBLE_EQ(j["no_go"]["first_time_s"].get<double>(), 1.25);
  EXPECT_TRUE(j["no_go"]["structures"][0]["first_time_s"].is_null());
  nerve.creationTimesS = {1.0};
  EXPECT_THROW(scoreAccuracy(achieved, plan, {nerve}), InputError);
}

TEST(Accuracy, JsonKeys) {
  const PlannedIncision plan = straightPlan(0, 20, 0, 5, 21);
  const nlohmann::json j = toJson(scoreAccuracy(buildPlannedSurface(straightPlan(0, 10, 0.5, 4, 5)), plan));
  for (const char* key : {"hausdorff_mm", "hd95_mm", "mean_mm", "rms_mm", "completeness",
                          "precision", "damage_area_mm2", "score"})
    EXPECT_TRUE(j.contains(key)) << key;
  EXPECT_NEAR(j["depth_error_mm"]["max"].get<double>(), -1.0, 1e-9);
  EXPECT_NEAR(j["length_mm"]["planned"].get<double>(), 20.0, 1e-12);
  EXPECT_NEAR(j["length_mm"]["achieved"].get<double>(), 10.0, 1e-9);
  EXPECT_EQ(j["profile"]["arc_mm"].size(), 20u);
  EXPECT_FALSE(j["no_go"]["touched"].get<bool>());
}

TEST(Accuracy, CurvedPathDepthFollowsTheArc) {
  // Quarter circle of radius 10 in the skin plane, cut 4 mm deep; achieved = plan.
  PlannedIncision plan;
  for (int i = 0; i <= 40; ++i) {
    const double a = M_PI / 2 * i / 40;
    plan.path.emplace_back(10 * std::cos(a), 10 * std::sin(a), 0.0);
  }
  plan.depthMm = {4.0};
  const AccuracyResult r = scoreAccuracy(buildPlannedSurface(plan), plan);
  EXPECT_NEAR(r.plannedLengthMm, 40 * 20 * std::sin(M_PI / 160), 1e-9);
  EXPECT_NEAR(r.depthError.maxAbsMm, 0.0, 1e-9);
  EXPECT_NEAR(r.achievedLengthMm, r.plannedLengthMm, 1e-6);
  EXPECT_NEAR(r.score, 100.0, 1e-6);
}

TEST(Accuracy, DepthIsMeasuredAlongTheDepthDirectionOnASlopingPath) {
  // A path over a ridge (slopes of +-30 degrees) cut vertically: the planned surface itself
  // has its planned depth at every station, although the depth perpendicular to a sloping
  // segment is only cos(30) of it.
  PlannedIncision plan;
  const double slope = std::tan(M_PI / 6);
  for (int i = 0; i <= 20; ++i) {
    const double x = i - 10.0;
    plan.path.emplace_back(x, 0.0, -slope * std::abs(x));
  }
  plan.depthMm = {3.0};
  const AccuracyResult r = scoreAccuracy(buildPlannedSurface(plan), plan);
  EXPECT_NEAR(r.depthError.maxAbsMm, 0.0, 1e-9);
  EXPECT_NEAR(r.score, 100.0, 1e-6);
  // The same cut 0.5 mm deeper, straight down: +0.5 mm everywhere, whatever the slope.
  PlannedIncision deeper = plan;
  deeper.depthMm = {3.5};
  const AccuracyResult d = scoreAccuracy(buildPlannedSurface(deeper), plan);
  EXPECT_NEAR(d.depthError.meanMm, 0.5, 1e-9);
  EXPECT_NEAR(d.depthError.minMm, 0.5, 1e-9);
  EXPECT_EQ(d.depthError.tooDeepStations, d.depthError.stations);
}

TEST(Accuracy, ADepthDirectionAlongThePathIsAnInputError) {
  PlannedIncision plan = straightPlan(0, 20, 0, 3, 3);
  plan.defaultInward = Vector3d(1.0, 0.0, -0.1); // 5.7 degrees from the path
  EXPECT_THROW(scoreAccuracy(buildPlannedSurface(straightPlan(0, 20, 0, 3, 3)), plan), InputError);
}

TEST(Scoring, ResultsDoNotDependOnThreadCount) {
  // A bumpy achieved cut so that distances vary from sample to sample.
  const PlannedIncision plan = straightPlan(0, 30, 0, 5, 31);
  TriangleSoup achieved = buildPlannedSurface(straightPlan(0, 28, 0.3, 4.2, 57));
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> U(-0.4, 0.4);
  for (auto& v : achieved.vertices)
    v += Vector3d(U(rng), U(rng), U(rng));
  std::string one, two;
  {
    tbb::global_control c(tbb::global_control::max_allowed_parallelism, 1);
    one = toJson(scoreAccuracy(achieved, plan)).dump();
  }
  {
    tbb::global_control c(tbb::global_control::max_allowed_parallelism, 2);
    two = toJson(scoreAccuracy(achieved, plan)).dump();
  }
  EXPECT_EQ(one, two);
}

TEST(Scoring, BadSoupIsAnInputError) {
  TriangleSoup s = rectangle(0, 1, 0, 1, 0, 1, 1);
  s.triangles.push_back({0, 1, 99});
  EXPECT_THROW(soupArea(s), InputError);
  EXPECT_THROW(compareSurfaces(s, s), InputError);
}

} // namespace
} // namespace incise::scenarios
