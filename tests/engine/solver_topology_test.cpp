// The incremental topology update against the whole-body rebuild, over a sequence of cuts.
#include <array>
#include <vector>

#include <gtest/gtest.h>

#include "test_slab.h"

#include "incise/engine/clusters.h"
#include "incise/engine/simulation.h"

using namespace incise::engine;
using incise::engine::testing::slab;

namespace {

/// A vertical blade at x = x0 (heel at z0, tip at z1) moving along y, one pose pair per step.
InstrumentMotion bladeStep(double x0, double ya, double yb, double z0, double z1) {
  InstrumentMotion m;
  m.poses.push_back({{x0, ya, z0}, {x0, ya, z1}});
  m.poses.push_back({{x0, yb, z0}, {x0, yb, z1}});
  return m;
}

SimulationOptions options(bool incremental) {
  SimulationOptions o;
  SolverOptions so;
  so.clusters.radius = 1.8;
  so.incrementalTopology = incremental;
  o.physics = so;
  return o;
}

/// The graph's rows, whatever their layout.
std::vector<std::vector<std::uint32_t>> rowsOf(const CellGraph& g) {
  std::vector<std::vector<std::uint32_t>> rows(g.rows.rows());
  for (std::size_t c = 0; c < rows.size(); ++c)
    rows[c].assign(g.neighbours.begin() + g.rows.begin(c), g.neighbours.begin() + g.rows.end(c));
  return rows;
}

/// Everything the topology update builds, compared exactly (MLS F within 1e-12).
void expectSameSolvers(const Solver& a, const Solver& b, const std::string& when) {
  SCOPED_TRACE(when);
  ASSERT_EQ(a.clusterCount(), b.clusterCount());
  for (std::size_t c = 0; c < a.clusterCount(); ++c) {
    EXPECT_EQ(a.clusterCells(c), b.clusterCells(c)) << "cluster " << c;
    EXPECT_EQ(a.clusterParticles(c), b.clusterParticles(c)) << "cluster " << c;
    EXPECT_EQ(a.clusterParticles(c), cellsParticles(a.body(), a.clusterCells(c))) << "cluster " << c;
  }
  const Solver::MembershipTable ma = a.memberships(), mb = b.memberships();
  EXPECT_EQ(ma.offsets, mb.offsets);
  EXPECT_EQ(ma.clusters, mb.clusters);
  EXPECT_EQ(ma.weights, mb.weights);
  EXPECT_EQ(rowsOf(a.cellGraph()), rowsOf(b.cellGraph()));
  EXPECT_EQ(rowsOf(a.cellGraph()), rowsOf(buildCellGraph(a.body())));
  const auto fa = a.deformationGradients(), fb = b.deformationGradients();
  ASSERT_EQ(fa.size(), fb.size());
  double worst = 0;
  for (std::size_t p = 0; p < fa.size(); ++p) worst = std::max(worst, (fa[p] - fb[p]).cwiseAbs().maxCoeff());
  EXPECT_LE(worst, 1e-12);
  EXPECT_EQ(a.counters().pseudoInverseClamps, b.counters().pseudoInverseClamps);
  EXPECT_EQ(a.stateHash(), b.stateHash());
}

/// The checks that hold after a cut (the two sides of a cut wall share positions in rest
/// space, so duplicate boundary vertices are expected there).
bool healthyAfterCut(const MapValidation& v) {
  return v.cgalValid && v.closed && v.orbitCountsMatch && v.positiveVolumes && v.bodyMatches && v.outward &&
         v.massRelativeError < 1e-9;
}

} // namespace

TEST(SolverTopology, IncrementalUpdateMatchesAFullRebuildOverASequenceOfCuts) {
  Simulation inc(slab(8, 6, 4), options(true));
  Simulation full(slab(8, 6, 4), options(false));
  PinGroup left;
  for (std::uint32_t p = 0; p < inc.map().body().particleCount(); ++p)
    if (inc.map().body().restPositions[p].x() < 0.5) left.particles.push_back(p);
  inc.setPins({left});
  full.setPins({left});
  double t = 0;
  std::size_t changes = 0;
  // Two passes: a partial-depth cut across the slab at x = 4.3 (split cells, front inside
  // cells), then a second one at x = 6.6 that reaches the bottom.
  const std::array<std::array<double, 3>, 2> passes{{{4.3, 1.7, 5.0}, {6.6, -1.0, 5.0}}};
  for (const auto& pass : passes)
    for (int s = 0; s < 8; ++s) {
      const double ya = -1.0 + s, yb = ya + 1.0;
      t += 1.0 / 60.0;
      const StepResult ra = inc.step(t, {bladeStep(pass[0], ya, yb, pass[1], pass[2])});
      const StepResult rb = full.step(t, {bladeStep(pass[0], ya, yb, pass[1], pass[2])});
      ASSERT_TRUE(ra.unstable.empty()) << ra.unstable;
      ASSERT_TRUE(rb.unstable.empty()) << rb.unstable;
      EXPECT_EQ(ra.cut.topology.touchedParticles, rb.cut.topology.touchedParticles);
      if (ra.cut.topology.changed()) ++changes;
      expectSameSolvers(*inc.solver(), *full.solver(), "after step " + std::to_string(s));
    }
  EXPECT_GT(changes, 4u);
  EXPECT_GT(inc.solver()->lastTopologyStats().clustersTouched + changes, 0u);
  const MapValidation v = inc.map().validate();
  EXPECT_TRUE(healthyAfterCut(v)) << (v.problems.empty() ? "" : v.problems.front());
  // And the state stays the same over further steps.
  for (int s = 0; s < 20; ++s) {
    t += 1.0 / 60.0;
    inc.step(t, std::vector<InstrumentMotion>{});
    full.step(t, std::vector<InstrumentMotion>{});
  }
  expectSameSolvers(*inc.solver(), *full.solver(), "20 steps after the cuts");
}

TEST(SolverTopology, ExcisionMatchesAFullRebuild) {
  Simulation inc(slab(6, 4, 3), options(true));
  Simulation full(slab(6, 4, 3), options(false));
  double t = 0;
  // Cut a block free with two cuts, then remove it.
  for (double x : {1.5, 4.5})
    for (int s = 0; s < 6; ++s) {
      t += 1.0 / 60.0;
      inc.step(t, {bladeStep(x, -1.0 + s, s + 0.0, -1.0, 4.0)});
      full.step(t, {bladeStep(x, -1.0 + s, s + 0.0, -1.0, 4.0)});
    }
  std::vector<std::uint32_t> doomed;
  const std::vector<int> piece = inc.cutter().pieceOfCells();
  for (std::uint32_t c = 0; c < piece.size(); ++c)
    if (piece[c] >= 0 && inc.cutter().cellCentroid(c).x() > 1.5 && inc.cutter().cellCentroid(c).x() < 4.5)
      doomed.push_back(c);
  ASSERT_FALSE(doomed.empty());
  const CutChange ca = inc.excise(doomed);
  full.excise(doomed);
  EXPECT_EQ(ca.removedCells.size(), doomed.size());
  expectSameSolvers(*inc.solver(), *full.solver(), "after the excision");
  const MapValidation v = inc.map().validate();
  EXPECT_TRUE(healthyAfterCut(v)) << (v.problems.empty() ? "" : v.problems.front());
}

TEST(SolverTopology, ClustersACutDoesNotTouchKeepTheirIndex) {
  // Pieces of a cluster that falls apart are appended and a removed cluster's slot takes the
  // last one, so at most touched + removed indices change: the memberships of the rest of the
  // body stay valid without being rewritten.
  Simulation sim(slab(10, 6, 4), options(true));
  const Solver& solver = *sim.solver();
  std::vector<std::vector<std::uint32_t>> before;
  for (std::size_t c = 0; c < solver.clusterCount(); ++c) before.push_back(solver.clusterCells(c));
  ASSERT_GT(before.size(), 20u);
  double t = 0;
  std::size_t touched = 0, removed = 0, split = 0;
  for (int s = 0; s < 8; ++s) {
    t += 1.0 / 60.0;
    sim.step(t, {bladeStep(2.4, -1.0 + s, s + 0.0, -1.0, 5.0)});
    const TopologyStats& st = solver.lastTopologyStats();
    touched += st.clustersTouched;
    split += st.clustersSplit;
    removed += st.piecesMerged + st.piecesDropped;
  }
  ASSERT_GT(split, 0u); // pieces were appended: with pieces placed in order, every later index would shift
  std::size_t changedIndices = 0;
  for (std::size_t c = 0; c < before.size(); ++c)
    if (c >= solver.clusterCount() || solver.clusterCells(c) != before[c]) ++changedIndices;
  EXPECT_LE(changedIndices, touched + removed);
  EXPECT_LT(changedIndices, before.size() / 2);
}
