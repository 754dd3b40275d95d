// The boundary conditions a run applies by default, the pieces it removes as they come free and
// the wound it measures, on small slabs.
#include "incise/scenarios/runner.h"

#include <cmath>
#include <filesystem>
#include <string>

#include <gtest/gtest.h>

#include "incise/base/error.h"
#include "incise/scenarios/scenario.h"

using namespace incise::scenarios;
namespace fs = std::filesystem;

namespace {

/// A 40 x 40 x 10 mm slab (top at z = 5) in 2 mm cells, with @p volumeExtra under `volume:`,
/// @p physicsExtra under `physics:` and @p tail appended (instruments, target).
std::string slab(const std::string& volumeExtra, const std::string& physicsExtra, const std::string& tail = "") {
  return "name: slab\n"
         "volume:\n"
         "  source: \"phantom:slab?x=40&y=40&z=10&spacing=2\"\n" +
         volumeExtra +
         "tissues:\n"
         "  - name: tissue\n"
         "    iso: 500\n"
         "    material: {youngs_modulus_kpa: 30}\n"
         "simulation:\n"
         "  spacing_mm: 2\n"
         "  dt: 0.01\n"
         "  steps: 3\n"
         "  substeps: 8\n"
         "  iterations: 1\n"
         "  physics:\n"
         "    cluster_radius_mm: 6\n" +
         physicsExtra + tail;
}

RunResult run(const std::string& yaml, const std::string& name, const std::vector<std::string>& overrides = {}) {
  ParseOptions po;
  po.overrides = overrides;
  const Scenario sc = parseScenarioString(yaml, name + ".yaml", ".", po);
  const fs::path out = fs::path(INCISE_TEST_TMP) / ("scene_conditions_" + name);
  fs::remove_all(out);
  RunOptions o;
  o.outDir = out.string();
  o.progress = false;
  return runScenario(sc, o);
}

bool hasWarning(const RunReport& r, const std::string& part) {
  for (const std::string& w : r.warnings)
    if (w.find(part) != std::string::npos)
      return true;
  return false;
}

} // namespace

TEST(SceneConditions, CropFacesThroughTissueAreHeldAndOnlyThose) {
  // The crop cuts the slab's four sides (x, y within +-16 mm) but not its top or bottom; the
  // held band is one cell (2 mm) deep.
  const RunResult r = run(slab("  crop: [-16, -16, -20, 16, 16, 20]\n", "    crop_hold_mm: 2\n"), "crop");
  ASSERT_EQ(r.exitCode, 0);
  ASSERT_TRUE(r.report.boundary.has_value());
  const BoundarySection& b = *r.report.boundary;
  EXPECT_TRUE(b.anatomical);
  EXPECT_GT(b.cropFaceParticles, 0u);
  for (const char* face : {"x-", "x+", "y-", "y+"})
    EXPECT_GT(b.cropFaces.count(face), 0u) << face;
  EXPECT_EQ(b.cropFaces.count("z-") + b.cropFaces.count("z+"), 0u);
  EXPECT_LT(b.cropFaceParticles, r.report.topology.particles / 2);
  EXPECT_FALSE(hasWarning(r.report, "nothing holds the body"));
}

TEST(SceneConditions, ADeeperHoldBandHoldsMore) {
  const std::string crop = "  crop: [-16, -16, -20, 16, 16, 20]\n";
  const RunResult thin = run(slab(crop, "    crop_hold_mm: 2\n"), "band2");
  const RunResult deep = run(slab(crop, "    crop_hold_mm: 6\n"), "band6");
  ASSERT_EQ(thin.exitCode, 0);
  ASSERT_EQ(deep.exitCode, 0);
  EXPECT_GT(deep.report.boundary->cropFaceParticles, thin.report.boundary->cropFaceParticles + 100);
}

TEST(SceneConditions, BoundaryNoneHoldsNothingAndSaysSo) {
  const RunResult r = run(slab("  crop: [-10, -10, -20, 10, 10, 20]\n", "    boundary: none\n"), "none");
  ASSERT_TRUE(r.report.boundary.has_value());
  EXPECT_FALSE(r.report.boundary->anatomical);
  EXPECT_EQ(r.report.boundary->heldParticles(), 0u);
  EXPECT_TRUE(hasWarning(r.report, "nothing holds the body"));
}

TEST(SceneConditions, TheWholeVolumeHasNoCropFaces) {
  const RunResult r = run(slab("  crop: none\n", "    support: {point: [0, 0, -5], normal: [0, 0, 1]}\n"), "support");
  ASSERT_EQ(r.exitCode, 0);
  const BoundarySection& b = *r.report.boundary;
  EXPECT_EQ(b.cropFaceParticles, 0u);
  EXPECT_GT(b.supportParticles, 0u); // the slab's bottom rests on it
  EXPECT_LT(b.supportParticles, r.report.topology.particles / 2);
}

TEST(SceneConditions, RigidTissueIsHeld) {
  std::string yaml = slab("  crop: none\n", "");
  const std::string tissue = "  - name: tissue\n    iso: 500\n";
  yaml.replace(yaml.find(tissue), tissue.size(),
               "  - name: bone\n    range: [990, 2000]\n    rigid: true\n  - name: tissue\n    iso: 100\n");
  const RunResult r = run(yaml, "rigid");
  ASSERT_EQ(r.exitCode, 0);
  EXPECT_GT(r.report.boundary->rigidParticles, 0u);
  EXPECT_EQ(r.report.boundary->cropFaceParticles, 0u);
}

TEST(SceneConditions, SurfacesFacingTissueAcrossANarrowGapAreHeldAsBoneWouldHoldThem) {
  // Two 5 mm layers with 4 mm of air between them (as scalp and brain with a skull darker than
  // every tissue's range between them), in 2 mm cells: with bone_gap_mm at least the gap, the
  // two faces across it are held (each face's 21 x 21 vertices, less the rim's, whose normals
  // lean out of the gap: 2 x 19 x 19 here) and nothing else; with a
  // narrower bone gap, or none, nothing is.
  auto layers = [](const std::string& physics) {
    std::string yaml = slab("  crop: none\n", physics);
    const std::string source = "x=40&y=40&z=10&spacing=2";
    yaml.replace(yaml.find(source), source.size(), "x=40&y=40&z=14&spacing=2&gap=4");
    return yaml;
  };
  const RunResult held = run(layers("    bone_gap_mm: 6\n"), "gap6");
  const RunResult narrow = run(layers("    bone_gap_mm: 2\n"), "gap2");
  const RunResult off = run(layers(""), "gap0");
  for (const RunResult* r : {&held, &narrow, &off})
    ASSERT_EQ(r->exitCode, 0);
  const std::size_t faces = held.report.boundary->boneGapParticles;
  EXPECT_GE(faces, 2u * 19 * 19);
  EXPECT_LE(faces, 2u * 21 * 21);
  EXPECT_EQ(held.report.boundary->heldParticles(), faces);
  EXPECT_EQ(narrow.report.boundary->boneGapParticles, 0u);
  EXPECT_EQ(off.report.boundary->boneGapParticles, 0u);
  EXPECT_TRUE(hasWarning(off.report, "nothing holds the body"));
}

TEST(SceneConditions, ANegativeBoneGapIsRefused) {
  EXPECT_THROW(run(slab("", "    bone_gap_mm: -1\n"), "gapneg"), incise::InputError);
}

TEST(SceneConditions, APieceCutFreeIsRemovedAndReported) {
  // Held at x < 6; the blade goes through the whole slab across y at x = 10, freeing x > 10.
  const std::string tail =
      "instruments:\n"
      "  - blade: {length_mm: 30}\n"
      "    trajectory:\n"
      "      keyframes:\n"
      "        - {t: 0, tip: [10, -25, -8], direction: [0, 0, -1], normal: [1, 0, 0]}\n"
      "        - {t: 0.1, tip: [10, 25, -8]}\n";
  const RunResult r =
      run(slab("  crop: none\n", "    pins: [{plane: {point: [6, 0, 0], normal: [1, 0, 0]}, side: negative}]\n", tail),
          "freed", {"simulation.steps=30", "simulation.gravity=[0, 0, -1000]"});
  ASSERT_EQ(r.exitCode, 0);
  ASSERT_EQ(r.report.freedPieces.size(), 1u);
  const FreedPiece& f = r.report.freedPieces.front();
  EXPECT_GT(f.cells, 0u);
  // The freed part is about 10 x 40 x 10 mm of the 40 x 40 x 10 mm slab.
  EXPECT_GT(f.volumeMm3, 2000.0);
  EXPECT_LT(f.volumeMm3, 6000.0);
  EXPECT_GT(f.massG, 0.0);
  EXPECT_GT(f.timeS, 0.0);
  EXPECT_EQ(r.report.topology.pieces, 1u);
  EXPECT_TRUE(hasWarning(r.report, "removed as excised"));
}

TEST(SceneConditions, AWoundUnderPrestrainGapes) {
  // Pinned on all four sides, prestrained, cut 20 mm along x at mid-depth of the slab.
  std::string yaml = slab("  crop: [-16, -16, -20, 16, 16, 20]\n", "",
                          "instruments:\n"
                          "  - blade: {length_mm: 20}\n"
                          "    trajectory:\n"
                          "      keyframes:\n"
                          "        - {t: 0, tip: [-10, 0, 0], direction: [0, 0, -1], normal: [0, 1, 0]}\n"
                          "        - {t: 0.5, tip: [10, 0, 0]}\n"
                          "target: {path: [[-10, 0, 5], [10, 0, 5]], depth_mm: 5}\n");
  const std::string material = "material: {youngs_modulus_kpa: 30}";
  yaml.replace(yaml.find(material), material.size(), "material: {youngs_modulus_kpa: 30, prestrain: 0.2}");
  const RunResult r = run(yaml, "wound", {"simulation.steps=70"});
  ASSERT_EQ(r.exitCode, 0);
  ASSERT_TRUE(r.report.wound.has_value());
  const WoundSection& w = *r.report.wound;
  EXPECT_GE(w.stations, 10u);
  EXPECT_GT(w.meanMm, 0.05);
  EXPECT_GE(w.maxMm, w.meanMm);
  EXPECT_EQ(w.arcMm.size(), w.gapeMm.size());
  // The skin around the wound: measured, and it sinks more under a stronger pull down.
  EXPECT_GT(w.sagVertices, 50u);
  EXPECT_GE(w.sagMaxMm, w.sagP95Mm);
  const RunResult heavy = run(yaml, "wound-heavy", {"simulation.steps=70", "simulation.gravity=[0, 0, -200000]"});
  ASSERT_EQ(heavy.exitCode, 0);
  ASSERT_TRUE(heavy.report.wound.has_value());
  EXPECT_GT(heavy.report.wound->sagP95Mm, w.sagP95Mm + 0.05);
}

TEST(SceneConditions, TheMriHeadScenesHoldTheScalpAndOpenTheWound) {
  // The built-in incisions on the top and on the side of the ch2 MRI head, with physics and
  // no pins: the crop faces and the scalp's inner surface across the dark skull hold it, the
  // skin around the wound stays within 0.5 mm, the wound opens, nothing inverts.
  if (!fs::exists("/usr/share/mricron/templates/ch2.nii.gz"))
    GTEST_SKIP() << "the ch2 template (Debian package mricron-data) is not installed";
  for (const char* name : {"scalp-mri", "scalp-arc-mri"}) {
    SCOPED_TRACE(name);
    ParseOptions po;
    po.overrides = {"render=~", "report.html=false"};
    const Scenario sc = parseScenarioFile(builtinScenarioDir() + "/" + name + ".yaml", po);
    RunOptions o;
    o.outDir = (fs::path(INCISE_TEST_TMP) / (std::string("scene_conditions_") + name)).string();
    o.force = true;
    o.progress = false;
    const RunResult r = runScenario(sc, o);
    ASSERT_EQ(r.exitCode, 0);
    ASSERT_TRUE(r.report.wound && r.report.stability && r.report.boundary);
    EXPECT_GT(r.report.boundary->boneGapParticles, 100u);
    EXPECT_EQ(r.report.boundary->scenarioPinParticles, 0u);
    EXPECT_EQ(r.report.stability->counters.invertedClusters, 0u);
    EXPECT_GT(r.report.wound->sagVertices, 100u);
    EXPECT_LT(r.report.wound->sagP95Mm, 0.5);
    EXPECT_GT(r.report.wound->midMm, 0.5);
    EXPECT_LT(r.report.wound->maxMm, 2.8); // the half-space bound (README, "Wounds")
    EXPECT_GE(r.report.cut.accuracy->score, 97.0);
  }
}

TEST(SceneConditions, AnUnknownBoundaryIsRefusedWithTheChoices) {
  try {
    parseScenarioString(slab("", "    boundary: sometimes\n"), "bad.yaml", ".");
    FAIL() << "boundary: sometimes was accepted";
  } catch (const incise::InputError& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("bad.yaml"), std::string::npos) << m;
    EXPECT_NE(m.find("simulation.physics.boundary"), std::string::npos) << m;
    EXPECT_NE(m.find("anatomical"), std::string::npos) << m;
  }
}
