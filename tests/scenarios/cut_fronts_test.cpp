// Built-in cutting scenarios run end to end without physics or render: the cut reaches the
// blade where its sheet ends inside cells (off-lattice depth and direction), and the excision
// wedge comes free and is removed.
#include <filesystem>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "incise/scenarios/report.h"
#include "incise/scenarios/runner.h"
#include "incise/scenarios/scenario.h"

using namespace incise::scenarios;
namespace fs = std::filesystem;

namespace {

/// Runs built-in scenario @p name with the cut and scoring only, plus @p extra overrides,
/// into an output folder of its own (@p tag tells two runs of one scenario apart).
RunReport runCutOnly(const std::string& name, std::vector<std::string> extra = {}, const std::string& tag = "") {
  ParseOptions po;
  po.overrides = {"simulation.physics=~", "render=~", "report.html=false"};
  po.overrides.insert(po.overrides.end(), extra.begin(), extra.end());
  const Scenario sc = parseScenarioFile(builtinScenarioDir() + "/" + name + ".yaml", po);
  RunOptions ro;
  ro.outDir = (fs::path(INCISE_TEST_TMP) / ("cut-fronts-" + name + tag)).string();
  ro.force = true;
  ro.progress = false;
  return runScenario(sc, ro).report;
}

} // namespace

TEST(CutFronts, ObliqueScenarioCutsToTheBladesDepthAndEnds) {
  // 3.3 mm deep at 20 degrees to the lattice: the floor and both ends lie inside cells.
  const RunReport r = runCutOnly("oblique");
  ASSERT_TRUE(r.cut.fidelity);
  ASSERT_TRUE(r.cut.accuracy);
  const DepthError& e = r.cut.accuracy->depthError;
  EXPECT_GE(e.stations, 30u);
  EXPECT_LE(e.meanAbsMm, 0.1);
  EXPECT_LE(e.maxAbsMm, 0.3);
  EXPECT_LE(uncutArea(*r.cut.fidelity).fraction, 0.02);
  EXPECT_NEAR(r.cut.accuracy->achievedLengthMm, r.cut.accuracy->plannedLengthMm, 0.5);
  EXPECT_EQ(r.topology.pieces, 1u);
  EXPECT_TRUE(r.topology.valid);
  EXPECT_NEAR(r.topology.massG, r.topology.massInitialG, 1e-9 * r.topology.massInitialG);
}

TEST(CutFronts, ObliqueScenarioAtHalfMillimetreCellsCutsEveryCellTheBladeReaches) {
  const RunReport r = runCutOnly("oblique", {"simulation.spacing_mm=0.5", "volume.crop=auto", "volume.margin_mm=3"}, "-half-mm");
  ASSERT_TRUE(r.cut.fidelity);
  ASSERT_TRUE(r.cut.accuracy);
  EXPECT_EQ(r.cut.unsupportedCells, 0u);
  EXPECT_LE(r.cut.accuracy->depthError.meanAbsMm, 0.05);
  EXPECT_LE(r.cut.accuracy->depthError.maxAbsMm, 0.15);
  EXPECT_LE(uncutArea(*r.cut.fidelity).fraction, 0.01);
  EXPECT_TRUE(r.topology.valid);
  EXPECT_NEAR(r.topology.massG, r.topology.massInitialG, 1e-9 * r.topology.massInitialG);
}

TEST(CutFronts, ScalpIncisionOnAnMriHeadMeetsTheSplitModeBounds) {
  // Real anatomy: a 3 mm scalp incision over the curved top of an MRI head, at 1 and 0.5 mm.
  if (!fs::exists("/usr/share/mricron/templates/ch2.nii.gz"))
    GTEST_SKIP() << "the ch2 template (Debian package mricron-data) is not installed";
  struct Bound {
    const char* spacing;
    double meanAbs, maxAbs, uncut;
  };
  for (const Bound& b : {Bound{"1", 0.1, 0.3, 0.02}, Bound{"0.5", 0.05, 0.15, 0.01}}) {
    SCOPED_TRACE(std::string("cells of ") + b.spacing + " mm");
    const RunReport r = runCutOnly("scalp-mri", {std::string("simulation.spacing_mm=") + b.spacing}, b.spacing);
    ASSERT_TRUE(r.cut.fidelity);
    ASSERT_TRUE(r.cut.accuracy);
    const DepthError& e = r.cut.accuracy->depthError;
    EXPECT_GE(e.stations, 30u);
    EXPECT_LE(e.meanAbsMm, b.meanAbs);
    EXPECT_LE(e.maxAbsMm, b.maxAbs);
    EXPECT_LE(uncutArea(*r.cut.fidelity).fraction, b.uncut);
    EXPECT_GE(r.cut.accuracy->score, 97.0);
    EXPECT_TRUE(r.topology.valid);
  }
}

TEST(CutFronts, ExcisionWedgeComesFreeAndIsRemoved) {
  // The two inclined cuts cross 4 mm under the skin at y = 0: the wedge between them, 6 mm
  // wide at the skin and 30 mm long between the end caps, holds 0.5 x 6 x 4 x 30 = 360 mm^3.
  const RunReport r = runCutOnly("excision", {"volume.crop=auto", "volume.margin_mm=3", "simulation.dt=0.05"});
  ASSERT_TRUE(r.excision);
  EXPECT_GT(r.excision->removedCells, 100u);
  // Where the end caps meet the inclined cuts, almost every cell is cut to the sheets (a
  // cell left to the lattice-face fallback can cut a stray fragment loose).
  EXPECT_LE(r.cut.unsupportedCells, 5u);
  EXPECT_NEAR(r.excision->removedVolumeMm3, 360.0, 0.05 * 360.0);
  EXPECT_GT(r.excision->removedMassG, 0.0);
  // The mass that left is the removed cells' mass (the inclined cuts themselves change the
  // total by a few parts in 1e9: faces they leave not quite flat).
  EXPECT_NEAR(r.topology.massInitialG - r.topology.massG, r.excision->removedMassG, 1e-7 * r.topology.massInitialG);
  EXPECT_EQ(r.topology.pieces, 1u);
  EXPECT_TRUE(r.topology.valid);
}
