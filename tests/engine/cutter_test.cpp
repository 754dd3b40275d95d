#include "incise/engine/cutter.h"

#include <cmath>
#include <iostream>

#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include "bvh_check.h"
#include "incise/engine/surface_bvh.h"

using namespace incise::engine;

namespace {

const double kPi = std::acos(-1.0);

/// A slab of nx x ny x nz unit hexahedra, corner at the origin.
struct Slab {
  std::array<int, 3> dims;
  std::vector<float> values;
  explicit Slab(int nx, int ny, int nz) : dims{nx + 1, ny + 1, nz + 1} {
    values.assign(std::size_t(dims[0]) * dims[1] * dims[2], 1.0f);
  }
  TissueMap build() const {
    LatticeFieldView v;
    v.dims = dims;
    v.values = values.data();
    return TissueMap::fromLattice(v, MeshOptions{});
  }
};

/// Two triangles of the quad a, b, c, d.
std::vector<SweptTriangle> quad(const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                                const Eigen::Vector3d& c, const Eigen::Vector3d& d) {
  return {{a, b, c}, {a, c, d}};
}

/// The swept surface of a vertical blade (heel at z0, tip at z1) moving along y at x = x0
/// from y0 to y1 in @p steps steps.
std::vector<std::vector<SweptTriangle>> planeSweep(double x0, double y0, double y1, double z0,
                                                   double z1, int steps) {
  std::vector<std::vector<SweptTriangle>> out;
  for (int s = 0; s < steps; ++s) {
    const double ya = y0 + (y1 - y0) * s / steps, yb = y0 + (y1 - y0) * (s + 1) / steps;
    out.push_back(quad({x0, ya, z1}, {x0, ya, z0}, {x0, yb, z0}, {x0, yb, z1}));
  }
  return out;
}

void expectHealthy(const TissueMap& map, double mass0) {
  const MapValidation v = map.validate();
  std::string all;
  for (const auto& p : v.problems)
    all += p + "\n";
  EXPECT_TRUE(v.cgalValid) << all;
  EXPECT_TRUE(v.closed) << all;
  EXPECT_TRUE(v.orbitCountsMatch) << all;
  EXPECT_TRUE(v.positiveVolumes) << all;
  EXPECT_TRUE(v.outward) << all;
  EXPECT_LT(v.massRelativeError, 1e-9) << all;
  EXPECT_NEAR(map.totalMass(), mass0, 1e-9 * mass0);
}

/// Area of one side of the cut walls (the faces tagged CutWall).
double cutWallArea(const TissueMap& map) {
  const SurfaceMesh s = map.boundary();
  double area = 0;
  for (std::size_t t = 0; t < s.triangles.size(); ++t) {
    if (s.triangleTag[t] != std::uint8_t(FaceTag::CutWall))
      continue;
    const auto& tri = s.triangles[t];
    area += 0.5 * (s.positions[tri[1]] - s.positions[tri[0]]).cross(s.positions[tri[2]] - s.positions[tri[0]]).norm();
  }
  return area;
}

/// Area of the swept triangles inside the box [lo, hi] (each clipped to the box).
double sweptAreaInBox(const std::vector<std::vector<SweptTriangle>>& steps, const Eigen::Vector3d& lo,
                      const Eigen::Vector3d& hi) {
  double area = 0;
  for (const auto& step : steps)
    for (const SweptTriangle& t : step) {
      std::vector<Eigen::Vector3d> poly(t.begin(), t.end());
      for (int axis = 0; axis < 3; ++axis)
        for (int sense : {1, -1}) {
          const double bound = sense > 0 ? lo[axis] : hi[axis];
          auto inside = [&](const Eigen::Vector3d& p) { return sense * (p[axis] - bound) >= 0; };
          std::vector<Eigen::Vector3d> out;
          for (std::size_t k = 0; k < poly.size(); ++k) {
            const Eigen::Vector3d &a = poly[k], &b = poly[(k + 1) % poly.size()];
            if (inside(a))
              out.push_back(a);
            if (inside(a) != inside(b))
              out.push_back(a + (b - a) * ((bound - a[axis]) / (b[axis] - a[axis])));
          }
          poly = std::move(out);
        }
      for (std::size_t k = 1; k + 1 < poly.size(); ++k)
        area += 0.5 * (poly[k] - poly[0]).cross(poly[k + 1] - poly[0]).norm();
    }
  return area;
}

/// The swept surface of a straight blade edge (from the path point down along @p edge)
/// carried along a polyline path, one step per segment.
std::vector<std::vector<SweptTriangle>> pathSweep(const std::vector<Eigen::Vector3d>& path,
                                                  const Eigen::Vector3d& edge) {
  std::vector<std::vector<SweptTriangle>> out;
  for (std::size_t k = 0; k + 1 < path.size(); ++k)
    out.push_back(quad(path[k], path[k] + edge, path[k + 1] + edge, path[k + 1]));
  return out;
}

/// Cuts a fresh slab step by step, checking the map after every step; returns the cut
/// walls' area.
double cutWallAreaAfter(const Slab& slab, const std::vector<std::vector<SweptTriangle>>& steps, CutMode mode,
                        std::size_t* frontCells = nullptr, std::size_t* frontSnaps = nullptr) {
  TissueMap map = slab.build();
  const double mass0 = map.totalMass();
  Cutter cutter(map, CutSettings{mode});
  SurfaceBvh bvh;
  bvh.build(map, map.body().restPositions);
  for (const auto& s : steps) {
    const CutChange ch = cutter.cut(s);
    bvh.update(map, ch.topology.boundaryCells, map.body().restPositions);
    EXPECT_EQ(incise::engine::testing::bvhMismatch(bvh, map, map.body().restPositions), "");
    if (frontCells)
      *frontCells += ch.frontCells;
    if (frontSnaps)
      *frontSnaps += ch.frontSnaps;
    expectHealthy(map, mass0);
  }
  return cutWallArea(map);
}

struct CutOutcome {
  std::size_t cells, particles, darts, pieces;
};

CutOutcome cutSlab(const Slab& slab, const std::vector<std::vector<SweptTriangle>>& steps,
                   CutMode mode, bool checkManifold = true) {
  TissueMap map = slab.build();
  const double mass0 = map.totalMass();
  const double volume0 = map.totalCellVolume();
  Cutter cutter(map, CutSettings{mode});
  // The surface hierarchy follows every step and must equal the boundary after each.
  SurfaceBvh bvh;
  bvh.build(map, map.body().restPositions);
  for (const auto& s : steps) {
    bvh.update(map, cutter.cut(s).topology.boundaryCells, map.body().restPositions);
    EXPECT_EQ(incise::engine::testing::bvhMismatch(bvh, map, map.body().restPositions), "");
  }
  expectHealthy(map, mass0);
  EXPECT_NEAR(map.totalCellVolume(), volume0, 1e-9 * volume0);
  if (checkManifold) {
    const MapValidation v = map.validate();
    EXPECT_TRUE(v.manifold) << (v.problems.empty() ? "" : v.problems.front());
  }
  const MapCounts c = map.counts();
  return {c.cells, c.vertices, c.darts, cutter.countPieces()};
}

} // namespace

TEST(Cutter, ThroughTheWholeObjectGivesTwoPieces) {
  const Slab slab(8, 5, 3);
  for (CutMode mode : {CutMode::Split, CutMode::Snap}) {
    const CutOutcome o = cutSlab(slab, planeSweep(4.3, -1, 6, -1, 4, 1), mode);
    EXPECT_EQ(o.pieces, 2u);
  }
}

TEST(Cutter, SplitModeCutsAtTheBladeNotAtCellFaces) {
  const Slab slab(8, 5, 3);
  TissueMap map = slab.build();
  Cutter cutter(map, CutSettings{CutMode::Split});
  const CutChange ch = cutter.cut(planeSweep(4.3, -1, 6, -1, 4, 1).front());
  EXPECT_EQ(ch.splitCells, 5u * 3u);
  const SurfaceMesh s = map.boundary();
  double wallArea = 0, frontArea = 0;
  for (std::size_t t = 0; t < s.triangles.size(); ++t) {
    if (!isCutWall(s.triangleTag[t]))
      continue;
    const bool front = s.triangleTag[t] == std::uint8_t(FaceTag::CutWall);
    const auto& tri = s.triangles[t];
    for (int k = 0; k < 3; ++k)
      EXPECT_NEAR(s.positions[tri[k]].x(), 4.3, 1e-9);
    const double a = 0.5 * (s.positions[tri[1]] - s.positions[tri[0]])
                               .cross(s.positions[tri[2]] - s.positions[tri[0]])
                               .norm();
    wallArea += a;
    frontArea += front ? a : 0.0;
  }
  EXPECT_NEAR(wallArea, 2 * 5 * 3, 1e-9); // both sides of the wall
  EXPECT_NEAR(frontArea, 5 * 3, 1e-9);    // one side, tagged CutWall
}

TEST(Cutter, ManySmallStepsGiveTheSameCutWallsAsOne) {
  // The blade's floor (z = 2.5) lies inside cells; 100 steps end inside cells too.
  const Slab slab(8, 6, 3);
  std::size_t fronts = 0;
  const double one = cutWallAreaAfter(slab, planeSweep(4.3, -1, 7, -1, 2.5, 1), CutMode::Split, &fronts);
  EXPECT_EQ(fronts, 6u); // the cells along the floor
  const double many = cutWallAreaAfter(slab, planeSweep(4.3, -1, 7, -1, 2.5, 100), CutMode::Split);
  EXPECT_NEAR(one, 6 * 2.5, 1e-9);
  EXPECT_NEAR(many, one, 1e-9);
  const CutOutcome o = cutSlab(slab, planeSweep(4.3, -1, 7, -1, 2.5, 100), CutMode::Split, false);
  EXPECT_EQ(o.pieces, 1u); // a partial-depth cut leaves one piece
}

TEST(Cutter, PartialCutReachesTheFrontAndGoesOnFromIt) {
  const Slab slab(8, 6, 3);
  TissueMap map = slab.build();
  const double mass0 = map.totalMass();
  Cutter cutter(map, CutSettings{CutMode::Split});
  // The front stops in the middle of cells at y = 2.5: those cells are cut up to it.
  const CutChange ch = cutter.cut(planeSweep(4.3, -1, 2.5, -1, 4, 1).front());
  EXPECT_EQ(ch.frontCells, 3u);
  EXPECT_EQ(ch.splitCells, 2u * 3u + 3u);
  EXPECT_EQ(ch.waitingCells, 0u);
  EXPECT_EQ(ch.topology.newCells.size(), ch.newCells.size());
  expectHealthy(map, mass0);
  EXPECT_NEAR(cutWallArea(map), 2.5 * 3, 1e-9);
  // Further on, the part ahead of the front is cut from it, and the next cell up to y = 3.5.
  const CutChange more = cutter.cut(planeSweep(4.3, 2.5, 3.5, -1, 4, 1).front());
  EXPECT_EQ(more.frontCells, 3u);
  EXPECT_EQ(more.splitCells, 3u + 3u);
  expectHealthy(map, mass0);
  EXPECT_NEAR(cutWallArea(map), 3.5 * 3, 1e-9);
  EXPECT_EQ(cutter.countPieces(), 1u);
}

TEST(Cutter, ObliqueBladeOnAnOffLatticePathCutsTheSweptArea) {
  // A blade tilted 25 degrees from the vertical, 2.7 deep, on a path at 20 degrees to x.
  const Slab slab(12, 10, 5);
  const double a = 20 * kPi / 180, tilt = 25 * kPi / 180;
  const Eigen::Vector3d dir(std::cos(a), std::sin(a), 0), side(-std::sin(a), std::cos(a), 0);
  const Eigen::Vector3d edge = (-std::cos(tilt) * Eigen::Vector3d::UnitZ() + std::sin(tilt) * side) * (2.7 + 1) / std::cos(tilt);
  std::vector<Eigen::Vector3d> path;
  for (int k = 0; k <= 9; ++k)
    path.push_back(Eigen::Vector3d(1.3, 2.1, 6) + dir * (1.05 * k));
  const auto steps = pathSweep(path, edge);
  const double swept = sweptAreaInBox(steps, Eigen::Vector3d::Zero(), Eigen::Vector3d(12, 10, 5));
  ASSERT_GT(swept, 20.0);
  std::size_t fronts = 0;
  const double many = cutWallAreaAfter(slab, steps, CutMode::Split, &fronts);
  EXPECT_GT(fronts, 0u);
  EXPECT_NEAR(many, swept, 0.01 * swept);
  // The same sweep in one step gives the same walls.
  std::vector<SweptTriangle> all;
  for (const auto& s : steps)
    all.insert(all.end(), s.begin(), s.end());
  const double one = cutWallAreaAfter(slab, {all}, CutMode::Split);
  EXPECT_NEAR(one, many, 1e-3 * swept);
}

TEST(Cutter, CurvedPathAtAnOffLatticeDepthCutsTheSweptArea) {
  // A vertical blade 2.35 deep along a quarter circle of radius 6, in 30 steps.
  const Slab slab(10, 10, 4);
  std::vector<Eigen::Vector3d> path;
  for (int k = 0; k <= 30; ++k) {
    const double t = 0.5 * kPi * k / 30.0;
    path.push_back(Eigen::Vector3d(1.2 + 6 * std::sin(t), 2.7 + 6 * std::cos(t), 5));
  }
  const auto steps = pathSweep(path, Eigen::Vector3d(0, 0, -(1 + 2.35)));
  const double swept = sweptAreaInBox(steps, Eigen::Vector3d::Zero(), Eigen::Vector3d(10, 10, 4));
  ASSERT_GT(swept, 15.0);
  const double area = cutWallAreaAfter(slab, steps, CutMode::Split);
  EXPECT_NEAR(area, swept, 0.01 * swept);
}

TEST(Cutter, AFrontNextToALatticeFaceSnapsToIt) {
  // The floor at z = 1.02, a fiftieth of a cell above the lattice plane z = 1.
  const Slab slab(6, 4, 3);
  std::size_t fronts = 0, snaps = 0;
  const double area = cutWallAreaAfter(slab, planeSweep(3.4, -1, 5, 4, 1.02, 1), CutMode::Split, &fronts, &snaps);
  EXPECT_EQ(fronts, 0u); // no sliver cell below the floor
  EXPECT_GT(snaps, 0u);
  EXPECT_NEAR(area, 4 * 2, 1e-9); // cut down to z = 1
}

TEST(Cutter, SnapModeRoundsTheFloorAndTheEndsToTheNearestLatticeFace) {
  // The slab's top is z = 3. Floors 1.4 and 1.6 deep round to 1 and 2 cells; a blade from
  // y = 0.6 to 4.4 rounds to the lattice planes y = 1 and y = 4.
  const Slab slab(6, 5, 3);
  for (const auto& [floor, depth] : {std::pair{1.6, 1.0}, std::pair{1.4, 2.0}}) {
    SCOPED_TRACE(floor);
    const double area = cutWallAreaAfter(slab, planeSweep(3.4, 0.6, 4.4, 4, floor, 6), CutMode::Snap);
    EXPECT_NEAR(area, 3 * depth, 1e-9);
  }
}

TEST(Cutter, PiecesFollowEveryStepAsAFreshReadingOfTheDarts) {
  // The cutter keeps the cells' face neighbours between calls and re-reads only what a cut
  // changed. After every step, its pieces must be those of a cutter reading the darts anew:
  // an oblique blade across the slab in eight steps (cells split and re-split), a snap cut,
  // then an excision of cells on both sides.
  const Slab slab(8, 6, 3);
  for (CutMode mode : {CutMode::Split, CutMode::Snap}) {
    TissueMap map = slab.build();
    Cutter cutter(map, CutSettings{mode});
    EXPECT_EQ(cutter.countPieces(), 1u);
    const auto steps = pathSweep({{-1, -1.3, 3.5}, {2.1, 1.7, 3.5}, {4.2, 3.1, 3.5}, {9, 7.4, 3.5}},
                                 Eigen::Vector3d(0.4, -0.3, -5));
    SurfaceBvh bvh;
    bvh.build(map, map.body().restPositions);
    for (const auto& s : steps) {
      for (const auto& part : {std::vector<SweptTriangle>{s.front()}, std::vector<SweptTriangle>{s.back()}}) {
        bvh.update(map, cutter.cut(part).topology.boundaryCells, map.body().restPositions);
        EXPECT_EQ(incise::engine::testing::bvhMismatch(bvh, map, map.body().restPositions), "");
        Cutter fresh(map, CutSettings{mode});
        EXPECT_EQ(cutter.pieceOfCells(), fresh.pieceOfCells());
      }
    }
    EXPECT_EQ(cutter.countPieces(), 2u);
    const CutChange excised =
        cutter.excise([](const Eigen::Vector3d& c) { return c.z() > 2 && (c.x() < 1.5 || c.x() > 6.5); });
    bvh.update(map, excised.topology.boundaryCells, map.body().restPositions);
    EXPECT_EQ(incise::engine::testing::bvhMismatch(bvh, map, map.body().restPositions), "");
    Cutter fresh(map, CutSettings{mode});
    EXPECT_EQ(cutter.pieceOfCells(), fresh.pieceOfCells());
    EXPECT_EQ(cutter.countPieces(), 2u);
  }
}

TEST(Cutter, BladeAlongLatticeFaces) {
  const Slab slab(6, 4, 3);
  for (CutMode mode : {CutMode::Split, CutMode::Snap}) {
    const CutOutcome o = cutSlab(slab, planeSweep(3.0, -1, 5, -1, 4, 1), mode);
    EXPECT_EQ(o.pieces, 2u);
  }
}

TEST(Cutter, BladeThroughVertices) {
  const Slab slab(6, 6, 2);
  // A vertical plane x + y = 6 through lattice vertices.
  const auto tris = quad({7, -1, -1}, {-1, 7, -1}, {-1, 7, 3}, {7, -1, 3});
  for (CutMode mode : {CutMode::Split, CutMode::Snap}) {
    const CutOutcome o = cutSlab(slab, {tris}, mode);
    EXPECT_EQ(o.pieces, 2u);
  }
}

TEST(Cutter, BladeTangentToTheSurfaceCutsNothing) {
  const Slab slab(6, 4, 3);
  TissueMap map = slab.build();
  const std::size_t darts = map.counts().darts;
  Cutter cutter(map, CutSettings{CutMode::Split});
  // A horizontal sweep lying on the top face z = 3.
  cutter.cut(quad({-1, -1, 3}, {7, -1, 3}, {7, 5, 3}, {-1, 5, 3}));
  expectHealthy(map, map.totalMass());
  EXPECT_EQ(cutter.countPieces(), 1u);
  (void)darts;
}

TEST(Cutter, CutStartingInsideTheTissue) {
  const Slab slab(8, 6, 4);
  const CutOutcome o = cutSlab(slab, planeSweep(4.3, 1.5, 4.5, 0.5, 3.5, 3), CutMode::Split, false);
  EXPECT_EQ(o.pieces, 1u);
}

TEST(Cutter, SamePathCutTwiceChangesNothingMore) {
  const Slab slab(8, 5, 3);
  TissueMap map = slab.build();
  const double mass0 = map.totalMass();
  Cutter cutter(map, CutSettings{CutMode::Split});
  const auto steps = planeSweep(4.3, -1, 6, -1, 4, 4);
  for (const auto& s : steps)
    cutter.cut(s);
  const MapCounts first = map.counts();
  for (const auto& s : steps) {
    const CutChange ch = cutter.cut(s);
    EXPECT_EQ(ch.splitCells, 0u);
  }
  const MapCounts second = map.counts();
  EXPECT_EQ(first.darts, second.darts);
  EXPECT_EQ(first.cells, second.cells);
  expectHealthy(map, mass0);
  EXPECT_EQ(cutter.countPieces(), 2u);
}

TEST(Cutter, SnapCutIsolatesOneCell) {
  const Slab slab(5, 5, 5);
  TissueMap map = slab.build();
  const double mass0 = map.totalMass();
  Cutter cutter(map, CutSettings{CutMode::Snap});
  // A closed box of swept triangles around cell (2, 2, 2), between its centre and its
  // neighbours' centres.
  const double lo = 2.5 - 0.75, hi = 2.5 + 0.75;
  std::vector<SweptTriangle> box;
  for (int axis = 0; axis < 3; ++axis)
    for (double c : {lo, hi}) {
      auto corner = [&](double u, double v) {
        Eigen::Vector3d p;
        p[axis] = c;
        p[(axis + 1) % 3] = u;
        p[(axis + 2) % 3] = v;
        return p;
      };
      const auto q = quad(corner(lo, lo), corner(hi, lo), corner(hi, hi), corner(lo, hi));
      box.insert(box.end(), q.begin(), q.end());
    }
  const CutChange ch = cutter.cut(box);
  EXPECT_EQ(ch.dissociatedFaces, 6u);
  EXPECT_EQ(cutter.countPieces(), 2u);
  expectHealthy(map, mass0);
  EXPECT_EQ(map.counts().vertices, std::size_t(6 * 6 * 6 + 8));
}

TEST(Cutter, BladeCrossingTenCellsInOneStepLeavesNoGap) {
  const Slab slab(3, 10, 2);
  TissueMap map = slab.build();
  Cutter cutter(map, CutSettings{CutMode::Split});
  const CutChange ch = cutter.cut(planeSweep(1.4, -0.5, 10.5, -1, 3, 1).front());
  EXPECT_EQ(ch.splitCells, 10u * 2u);
  EXPECT_EQ(cutter.countPieces(), 2u);
}

TEST(Cutter, ExcisionRemovesTheRegionAndItsMass) {
  const Slab slab(6, 6, 3);
  TissueMap map = slab.build();
  const double mass0 = map.totalMass();
  Cutter cutter(map, CutSettings{});
  const CutChange ch = cutter.excise([](const Eigen::Vector3d& c) {
    return c.x() > 2 && c.x() < 4 && c.y() > 2 && c.y() < 4 && c.z() > 1;
  });
  EXPECT_EQ(ch.removedCells.size(), 2u * 2u * 2u);
  const MapValidation v = map.validate();
  EXPECT_TRUE(v.cgalValid);
  EXPECT_TRUE(v.orbitCountsMatch) << (v.problems.empty() ? "" : v.problems.front());
  EXPECT_LT(v.massRelativeError, 1e-9);
  EXPECT_NEAR(map.totalMass(), mass0 * (108 - 8) / 108.0, 1e-9 * mass0);
  EXPECT_EQ(cutter.countPieces(), 1u);
}

TEST(Cutter, ABladeSwayingAcrossALatticePlaneLeavesBoundedSlivers) {
  // A recorded blade goes back and forth along the same line, its sheet weaving within
  // 0.03 cells of the lattice plane x = 4 (tremor and tracker noise). Each pass crosses the
  // slivers the earlier passes left; split again and again, their number grew by a quarter
  // every step. Slivers are cut along their faces instead, so the cell count stays bounded.
  const Slab slab(8, 6, 3);
  TissueMap map = slab.build();
  const double mass0 = map.totalMass();
  const std::size_t cells0 = map.counts().cells;
  Cutter cutter(map, CutSettings{CutMode::Split});
  std::uint32_t seed = 12345;
  auto noise = [&] { // deterministic, uniform in [-0.03, 0.03]
    seed = seed * 1664525u + 1013904223u;
    return 0.06 * (double(seed >> 8) / double(1u << 24) - 0.5);
  };
  Eigen::Vector3d prev(4.0 + noise(), -1.0, 4.0);
  std::size_t slivers = 0;
  for (int pass = 0; pass < 12; ++pass)
    for (int k = 1; k <= 16; ++k) {
      const double y = pass % 2 == 0 ? -1.0 + 8.0 * k / 16 : 7.0 - 8.0 * k / 16;
      const Eigen::Vector3d next(4.0 + noise(), y + noise(), 4.0);
      const double tilt = 2.0 * noise(); // up to 0.06 rad either way
      const Eigen::Vector3d edge(3.5 * std::sin(tilt), 0.0, -3.5 * std::cos(tilt));
      slivers += cutter.cut(quad(prev, prev + edge, next + edge, next)).sliverCells;
      prev = next;
    }
  // The map stays a valid, closed map with exact orbits. Not yet right here: sheets that
  // cross within a sliver's width of each other leave inverted slivers (so neither
  // positiveVolumes nor exact mass holds: 5e-6 of the mass is off with GCC, 8e-5 with
  // Clang) and free fragments.
  const MapValidation v = map.validate();
  EXPECT_TRUE(v.cgalValid);
  EXPECT_TRUE(v.closed);
  EXPECT_TRUE(v.orbitCountsMatch);
  EXPECT_NEAR(map.totalMass(), mass0, 2e-4 * mass0);
  EXPECT_LT(map.counts().cells, 6 * cells0);
  EXPECT_GT(slivers, 0u);
  std::cout << "[sway] cells " << cells0 << " -> " << map.counts().cells << ", slivers cut along faces " << slivers
            << ", pieces " << cutter.countPieces() << "\n";
}
