#include "incise/engine/clusters.h"

#include <algorithm>
#include <set>

#include <gtest/gtest.h>

#include "incise/base/error.h"
#include "incise/engine/cutter.h"
#include "incise/engine/lattice_body.h"
#include "test_slab.h"

namespace incise::engine {
namespace {

TEST(CellGraph, LatticeCellsTouchTheirTwentySixNeighbours) {
  const BodyDef body = makeLatticeBody({3, 3, 3}, 1.0);
  const CellGraph g = buildCellGraph(body);
  const std::uint32_t centre = latticeCellId({3, 3, 3}, 1, 1, 1);
  EXPECT_EQ(g.rows.size(centre), 26u);
  const std::uint32_t corner = latticeCellId({3, 3, 3}, 0, 0, 0);
  EXPECT_EQ(g.rows.size(corner), 7u);
}

TEST(SeedClusters, CoverEveryCellWithConnectedClusters) {
  const BodyDef body = makeLatticeBody({8, 6, 5}, 2.0);
  const CellGraph g = buildCellGraph(body);
  ClusterOptions o;
  o.radius = 4.0;
  const ClusterLayout layout = seedClusters(body, g, o);
  ASSERT_GT(layout.cells.size(), 4u);
  std::vector<int> cover(body.cellCount(), 0);
  for (const auto& cells : layout.cells) {
    EXPECT_EQ(connectedPieces(cells, g).size(), 1u);
    for (std::uint32_t c : cells) ++cover[c];
  }
  for (int n : cover) EXPECT_GE(n, 1);
  // Overlap: on average a cell is in more than one cluster.
  double mean = 0.0;
  for (int n : cover) mean += n;
  EXPECT_GT(mean / cover.size(), 1.5);
}

TEST(SeedClusters, AreDeterministic) {
  const BodyDef body = makeLatticeBody({7, 5, 4}, 1.0);
  const CellGraph g = buildCellGraph(body);
  ClusterOptions o;
  o.count = 12;
  const auto a = seedClusters(body, g, o), b = seedClusters(body, g, o);
  EXPECT_EQ(a.cells, b.cells);
  EXPECT_EQ(a.seedCell, b.seedCell);
}

TEST(SeedClusters, CountSetsRoughlyTheNumberOfClusters) {
  const BodyDef body = makeLatticeBody({20, 20, 10}, 1.0);
  const CellGraph g = buildCellGraph(body);
  ClusterOptions o;
  o.count = 50;
  const auto layout = seedClusters(body, g, o);
  EXPECT_GE(layout.cells.size(), 25u);
  EXPECT_LE(layout.cells.size(), 100u);
}

TEST(SeedClusters, RadiusBelowACellIsAnInputError) {
  const BodyDef body = makeLatticeBody({3, 3, 3}, 2.0);
  const CellGraph g = buildCellGraph(body);
  ClusterOptions o;
  o.radius = 1.0;
  try {
    seedClusters(body, g, o);
    FAIL() << "expected InputError";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("clusters.radius"), std::string::npos);
  }
}

TEST(SeedClusters, NeverJoinCellsSeparatedByACut) {
  const BodyDef whole = makeLatticeBody({8, 3, 3}, 1.0);
  TopologyChange change;
  const BodyDef cut = cutBodyAlongPlane(whole, {4.0, 0, 0}, {1, 0, 0}, &change);
  const CellGraph g = buildCellGraph(cut);
  ClusterOptions o;
  o.radius = 5.0; // large enough to reach across the cut
  const auto layout = seedClusters(cut, g, o);
  const auto centroids = cellCentroids(cut);
  for (const auto& cells : layout.cells) {
    std::set<bool> sides;
    for (std::uint32_t c : cells) sides.insert(centroids[c].x() > 4.0);
    EXPECT_EQ(sides.size(), 1u);
  }
}

TEST(SeedClusters, StayInOneTissue) {
  const std::vector<Material> mats{Material{}, Material{}};
  const BodyDef body = makeLatticeBody({6, 3, 3}, 1.0, mats,
                                       [](int i, int, int) { return std::uint8_t(i < 3 ? 0 : 1); });
  const CellGraph g = buildCellGraph(body);
  ClusterOptions o;
  o.radius = 3.0;
  for (const auto& cells : seedClusters(body, g, o).cells) {
    std::set<int> t;
    for (std::uint32_t c : cells) t.insert(body.cellTissue[c]);
    EXPECT_EQ(t.size(), 1u);
  }
}

TEST(ConnectedPieces, SplitDisjointSets) {
  const BodyDef body = makeLatticeBody({5, 1, 1}, 1.0);
  const CellGraph g = buildCellGraph(body);
  const auto pieces = connectedPieces({0, 1, 3, 4}, g);
  ASSERT_EQ(pieces.size(), 2u);
  EXPECT_EQ(pieces[0], (std::vector<std::uint32_t>{0, 1}));
  EXPECT_EQ(pieces[1], (std::vector<std::uint32_t>{3, 4}));
}

TEST(PiecesAroundCuts, CellsAcrossACutThatEndsInsideTheSetLeaveIt) {
  // A 10 x 4 x 6 slab cut from its top (z = 6) down to z = 2.5 at x = 5.5, off the lattice.
  TissueMap map = testing::slab(10, 4, 6);
  Cutter cutter(map, CutSettings{});
  const Eigen::Vector3d a(5.5, -1, 7), b(5.5, 5, 7), c(5.5, 5, 2.5), d(5.5, -1, 2.5);
  cutter.cut({SweptTriangle{a, b, c}, SweptTriangle{a, c, d}});
  const BodyDef& body = map.body();
  const CellGraph g = buildCellGraph(body);
  const auto centroids = cellCentroids(body);
  // Every cell within 4 mm of a seed just left of the cut near the top: one connected set
  // (joined under the cut's floor).
  std::uint32_t seed = 0;
  const Eigen::Vector3d at(4.5, 2.5, 5.5);
  for (std::uint32_t k = 0; k < centroids.size(); ++k)
    if ((centroids[k] - at).norm() < (centroids[seed] - at).norm()) seed = k;
  std::vector<std::uint32_t> cells;
  for (std::uint32_t k = 0; k < centroids.size(); ++k)
    if ((centroids[k] - centroids[seed]).norm() <= 4.0) cells.push_back(k);
  ASSERT_EQ(connectedPieces(cells, g).size(), 1u);
  const auto pieces = piecesAroundCuts(body, g, cells, seed, 1.25, 0.5);
  ASSERT_GE(pieces.size(), 2u);
  ASSERT_TRUE(std::binary_search(pieces[0].begin(), pieces[0].end(), seed));
  // The seed's piece holds no cell across the cut above its floor; the cells there, right
  // of the cut and above z = 3.5, are all in other pieces.
  std::size_t across = 0;
  for (std::uint32_t k : cells)
    if (centroids[k].x() > 5.5 && centroids[k].z() > 3.5) {
      ++across;
      EXPECT_FALSE(std::binary_search(pieces[0].begin(), pieces[0].end(), k)) << "cell " << k;
    }
  EXPECT_GT(across, 8u);
  std::size_t total = 0;
  for (const auto& p : pieces) total += p.size();
  EXPECT_EQ(total, cells.size());
  // Without the cut the same set is one piece.
  TissueMap whole = testing::slab(10, 4, 6);
  const CellGraph gw = buildCellGraph(whole.body());
  const auto cw = cellCentroids(whole.body());
  std::vector<std::uint32_t> wholeCells;
  for (std::uint32_t k = 0; k < cw.size(); ++k)
    if ((cw[k] - centroids[seed]).norm() <= 4.0) wholeCells.push_back(k);
  ASSERT_TRUE(std::binary_search(wholeCells.begin(), wholeCells.end(), seed));
  EXPECT_EQ(piecesAroundCuts(whole.body(), gw, wholeCells, seed, 1.25, 0.5).size(), 1u);
}

TEST(Degenerate, FlatLineAndTinySetsCannotDefineARotation) {
  using V = Eigen::Vector3d;
  EXPECT_TRUE(isDegeneratePointSet({V(0, 0, 0), V(1, 0, 0), V(0, 1, 0)}, 1e-6));
  EXPECT_TRUE(isDegeneratePointSet({V(0, 0, 0), V(1, 0, 0), V(0, 1, 0), V(1, 1, 0)}, 1e-6));
  EXPECT_TRUE(isDegeneratePointSet({V(0, 0, 0), V(1, 0, 0), V(2, 0, 0), V(3, 0, 0)}, 1e-6));
  EXPECT_FALSE(isDegeneratePointSet({V(0, 0, 0), V(1, 0, 0), V(0, 1, 0), V(0, 0, 1)}, 1e-6));
}

TEST(CharacteristicCellSize, IsTheCubeRootOfTheCellVolume) {
  EXPECT_NEAR(characteristicCellSize(makeLatticeBody({2, 2, 2}, 1.5)), 1.5, 1e-12);
}

} // namespace
} // namespace incise::engine
