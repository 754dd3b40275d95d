#include "incise/engine/surface_bvh.h"

#include <cmath>
#include <random>
#include <set>

#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include "bvh_check.h"
#include "incise/engine/cutter.h"
#include "test_slab.h"

using namespace incise::engine;
using incise::engine::testing::bvhMismatch;
using incise::engine::testing::slab;

namespace {

std::vector<SweptTriangle> quad(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Eigen::Vector3d& c,
                                const Eigen::Vector3d& d) {
  return {{a, b, c}, {a, c, d}};
}

/// Positions of a slab twisted about its long axis and bent, with a little noise.
std::vector<Eigen::Vector3d> deformed(const std::vector<Eigen::Vector3d>& rest, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> noise(-0.05, 0.05);
  std::vector<Eigen::Vector3d> x;
  for (const Eigen::Vector3d& p : rest) {
    const double angle = 0.08 * p.x();
    const Eigen::Vector3d q = Eigen::AngleAxisd(angle, Eigen::Vector3d::UnitX()) * (p - Eigen::Vector3d(0, 2, 1.5));
    x.push_back(q + Eigen::Vector3d(0, 2, 1.5 - 0.02 * p.x() * p.x()) + Eigen::Vector3d(noise(rng), noise(rng), noise(rng)));
  }
  return x;
}

Aabb boxOf(const BoundaryTriangle& t, const std::vector<Eigen::Vector3d>& x) {
  Aabb b;
  for (std::uint32_t p : t.particles)
    b.add(x[p]);
  return b;
}

/// Every triangle pair the hierarchy must report, by brute force over all pairs.
std::vector<std::pair<TriangleRef, TriangleRef>> bruteForcePairs(const SurfaceBvh& bvh, const TissueMap& map,
                                                                 const std::vector<Eigen::Vector3d>& x, double margin) {
  std::vector<TriangleRef> refs;
  for (const BoundaryTriangle& t : bvh.triangles()) {
    const std::uint32_t k = refs.empty() || refs.back().cell != t.cell ? 0 : refs.back().k + 1;
    refs.push_back({t.cell, k});
  }
  (void)map;
  std::vector<std::pair<TriangleRef, TriangleRef>> out;
  for (std::size_t i = 0; i < refs.size(); ++i)
    for (std::size_t j = i + 1; j < refs.size(); ++j) {
      const BoundaryTriangle &a = bvh.triangle(refs[i]), &b = bvh.triangle(refs[j]);
      bool shared = false;
      for (std::uint32_t p : a.particles)
        for (std::uint32_t q : b.particles)
          shared = shared || p == q;
      if (!shared && boxOf(a, x).inflated(margin).overlaps(boxOf(b, x)))
        out.push_back({refs[i], refs[j]});
    }
  return out;
}

} // namespace

TEST(SurfaceBvh, HoldsTheBoundaryOfAFreshMap) {
  const TissueMap map = slab(6, 4, 3);
  SurfaceBvh bvh;
  bvh.build(map, map.body().restPositions);
  EXPECT_EQ(bvhMismatch(bvh, map, map.body().restPositions), "");
  EXPECT_EQ(bvh.leafCount(), 6u * 4 * 3 - 4 * 2 * 1); // every cell but the inner ones
  EXPECT_EQ(bvh.triangleCount(), 2u * 2 * (6 * 4 + 4 * 3 + 6 * 3));
  EXPECT_LE(bvh.height(), 8u); // 64 leaves, balanced
}

TEST(SurfaceBvh, RefitFollowsADeformationAndQueriesMatchBruteForce) {
  const TissueMap map = slab(10, 4, 3);
  SurfaceBvh bvh;
  bvh.build(map, map.body().restPositions);
  const std::vector<Eigen::Vector3d> x = deformed(map.body().restPositions, 7);
  EXPECT_NE(bvh.check(x), ""); // the rest boxes do not hold the moved triangles
  bvh.refit(x);
  EXPECT_EQ(bvh.check(x), "");
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> at(-1, 11), size(0.1, 3);
  for (int q = 0; q < 50; ++q) {
    Aabb box;
    const Eigen::Vector3d c(at(rng), at(rng) * 0.5, at(rng) * 0.4);
    box.add(c);
    box = box.inflated(size(rng));
    std::set<std::array<std::uint32_t, 4>> found, expected;
    bvh.query(box, x, [&](const TriangleRef&, const BoundaryTriangle& t) {
      found.insert({t.particles[0], t.particles[1], t.particles[2], t.cell});
    });
    for (const BoundaryTriangle& t : bvh.triangles())
      if (boxOf(t, x).overlaps(box))
        expected.insert({t.particles[0], t.particles[1], t.particles[2], t.cell});
    EXPECT_EQ(found, expected) << "query " << q;
  }
}

TEST(SurfaceBvh, FollowsCutsAndExcisionsAndCatchesAMissedCell) {
  TissueMap map = slab(8, 6, 3);
  Cutter cutter(map, CutSettings{CutMode::Split});
  SurfaceBvh bvh;
  bvh.build(map, map.body().restPositions);
  // An oblique blade, off the lattice, across the whole slab in 12 steps: it severs it.
  const Eigen::Vector3d down(0.3, -0.2, -4.6);
  for (int s = 0; s < 12; ++s) {
    const Eigen::Vector3d a(-1 + 0.83 * s, -1.2 + 0.71 * s, 3.6), b = a + Eigen::Vector3d(0.83, 0.71, 0);
    const CutChange ch = cutter.cut(quad(a, a + down, b + down, b));
    const BvhUpdate u = bvh.update(map, ch.topology.boundaryCells, map.body().restPositions);
    EXPECT_EQ(bvhMismatch(bvh, map, map.body().restPositions), "") << "step " << s;
    EXPECT_LE(u.cellsRead, ch.topology.boundaryCells.size());
  }
  EXPECT_EQ(cutter.countPieces(), 2u);
  const CutChange ex = cutter.excise([](const Eigen::Vector3d& c) { return c.x() < 2.5 && c.z() > 1; });
  bvh.update(map, ex.topology.boundaryCells, map.body().restPositions);
  EXPECT_EQ(bvhMismatch(bvh, map, map.body().restPositions), "");
  // A change that is not handed on leaves the tree behind, and the check says so.
  const CutChange missed =
      cutter.cut(quad({5.5, -1, 3.5}, {5.5, -1, -1}, {5.5, 7, -1}, {5.5, 7, 3.5}));
  ASSERT_FALSE(missed.topology.boundaryCells.empty());
  bvh.update(map, {}, map.body().restPositions);
  EXPECT_NE(bvhMismatch(bvh, map, map.body().restPositions), "");
  bvh.update(map, missed.topology.boundaryCells, map.body().restPositions);
  EXPECT_EQ(bvhMismatch(bvh, map, map.body().restPositions), "");
}

TEST(SurfaceBvh, StaysShallowUnderManyInsertions) {
  // A long cut inserts leaves along a line, the worst order for a tree built by insertion.
  TissueMap map = slab(40, 6, 2);
  Cutter cutter(map, CutSettings{CutMode::Split});
  SurfaceBvh bvh;
  bvh.build(map, map.body().restPositions);
  for (int s = 0; s < 80; ++s) {
    const double y0 = 3.1, x0 = -1 + 0.525 * s, x1 = x0 + 0.525;
    const CutChange ch = cutter.cut(quad({x0, y0, 2.5}, {x0, y0, 1.3}, {x1, y0, 1.3}, {x1, y0, 2.5}));
    bvh.update(map, ch.topology.boundaryCells, map.body().restPositions);
  }
  EXPECT_EQ(bvhMismatch(bvh, map, map.body().restPositions), "");
  const double leaves = double(bvh.leafCount());
  EXPECT_LE(double(bvh.height()), 3.0 * std::log2(leaves + 1.0) + 9.0);
}

TEST(SurfaceBvh, SelfCandidatesMatchBruteForce) {
  TissueMap map = slab(8, 4, 3);
  Cutter cutter(map, CutSettings{CutMode::Split});
  SurfaceBvh bvh;
  bvh.build(map, map.body().restPositions);
  const CutChange ch = cutter.cut(quad({4.3, -1, 3.5}, {4.3, -1, 1.2}, {4.3, 5, 1.2}, {4.3, 5, 3.5}));
  bvh.update(map, ch.topology.boundaryCells, map.body().restPositions);
  for (unsigned seed : {0u, 1u}) {
    const std::vector<Eigen::Vector3d> x =
        seed == 0 ? map.body().restPositions : deformed(map.body().restPositions, seed);
    bvh.refit(x);
    for (double margin : {0.0, 0.3}) {
      const auto pairs = bvh.selfCandidates(x, margin);
      EXPECT_EQ(pairs, bruteForcePairs(bvh, map, x, margin)) << "seed " << seed << " margin " << margin;
      // The two walls of the cut lie on each other at rest: they must be among the candidates.
      if (seed == 0) {
        std::size_t walls = 0;
        for (const auto& [a, b] : pairs)
          walls += isCutWall(bvh.triangle(a).tag) && isCutWall(bvh.triangle(b).tag);
        EXPECT_GT(walls, 0u);
      }
    }
  }
}
