#include "incise/engine/cutter.h"

#include <Eigen/Geometry>
#include <gtest/gtest.h>

using namespace incise::engine;

namespace {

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
  EXPECT_LT(v.massRelativeError, 1e-9) << all;
  EXPECT_NEAR(map.totalMass(), mass0, 1e-9 * mass0);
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
  for (const auto& s : steps)
    cutter.cut(s);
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

TEST(Cutter, ManySmallStepsGiveTheSameTopologyAsOne) {
  const Slab slab(8, 6, 3);
  const CutOutcome one = cutSlab(slab, planeSweep(4.3, -1, 7, -1, 2.5, 1), CutMode::Split, false);
  const CutOutcome many = cutSlab(slab, planeSweep(4.3, -1, 7, -1, 2.5, 100), CutMode::Split, false);
  EXPECT_EQ(one.cells, many.cells);
  EXPECT_EQ(one.particles, many.particles);
  EXPECT_EQ(one.darts, many.darts);
  EXPECT_EQ(one.pieces, 1u); // a partial-depth cut leaves one piece
}

TEST(Cutter, PartialCutWaitsUntilTheFrontCrossesACell) {
  const Slab slab(8, 6, 3);
  TissueMap map = slab.build();
  Cutter cutter(map, CutSettings{CutMode::Split});
  // The front stops in the middle of cells at y = 2.5: those cells wait.
  const CutChange ch = cutter.cut(planeSweep(4.3, -1, 2.5, -1, 4, 1).front());
  EXPECT_EQ(ch.splitCells, 2u * 3u);
  EXPECT_EQ(ch.waitingCells, 3u);
  const CutChange more = cutter.cut(planeSweep(4.3, 2.5, 3.5, -1, 4, 1).front());
  EXPECT_EQ(more.splitCells, 3u);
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
