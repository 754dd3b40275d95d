// `incise run` end to end on small slab scenes: stage planning, warnings, determinism across
// thread counts, step-size independence of the cut, and the cut metrics against answers
// worked out from the geometry.
#include <gtest/gtest.h>

#include <cmath>
#include <iostream>
#include <set>

#include "app_test_util.h"

using namespace incise::apptest;

namespace {

/// Runs @p scenario (a file) into dir/name with @p extra arguments; returns report.json.
nlohmann::json runOk(const fs::path& dir, const fs::path& scenario, const std::string& name,
                     const std::string& extra = "") {
  const fs::path out = dir / name;
  const auto r = runIncise("run " + shellQuote(scenario.string()) + " --out " +
                               shellQuote(out.string()) + " " + extra,
                           dir);
  EXPECT_EQ(r.exitCode, 0) << r.err;
  if (!fs::is_regular_file(out / "report.json"))
    return nlohmann::json::object();
  return readJson(out / "report.json");
}

const nlohmann::json* stage(const nlohmann::json& report, const std::string& name) {
  for (const auto& s : report["stages"])
    if (s["name"] == name)
      return &s;
  return nullptr;
}

bool hasWarning(const nlohmann::json& report, const std::string& text) {
  for (const auto& w : report["warnings"])
    if (w.get<std::string>().find(text) != std::string::npos)
      return true;
  return false;
}

} // namespace

// ---- stages and warnings ---------------------------------------------------------------------

TEST(RunStages, EveryStageIsListedWithRanAndAReasonWhenSkipped) {
  const fs::path dir = testDir();
  const fs::path sc = SlabCut{}.write(dir / "s.yaml"); // no physics, no render
  const auto report = runOk(dir, sc, "out");
  ASSERT_TRUE(report.contains("stages"));
  std::set<std::string> names;
  for (const auto& s : report["stages"]) {
    ASSERT_TRUE(s["name"].is_string()) << s;
    ASSERT_TRUE(s["ran"].is_boolean()) << s;
    names.insert(s["name"].get<std::string>());
    if (!s["ran"].get<bool>()) {
      ASSERT_TRUE(s.contains("reason")) << s;
      EXPECT_FALSE(s["reason"].get<std::string>().empty()) << s;
    }
  }
  for (const char* n : {"read", "crop", "classify", "mesh", "cut", "excise", "physics", "plasticity",
                        "collision", "grasp", "render", "score", "report"})
    EXPECT_TRUE(names.count(n)) << "stage " << n << " missing from report.stages";

  const auto* render = stage(report, "render");
  ASSERT_NE(render, nullptr);
  EXPECT_FALSE((*render)["ran"].get<bool>());
  EXPECT_NE((*render)["reason"].get<std::string>().find("render"), std::string::npos);
  EXPECT_FALSE(fs::exists(dir / "out" / "frames"));
  EXPECT_FALSE(report.contains("render"));

  const auto* physics = stage(report, "physics");
  ASSERT_NE(physics, nullptr);
  EXPECT_FALSE((*physics)["ran"].get<bool>());
  EXPECT_NE((*physics)["reason"].get<std::string>().find("physics"), std::string::npos);
  EXPECT_FALSE(report.contains("stability")); // no solver, no counters
  EXPECT_FALSE((*stage(report, "plasticity"))["ran"].get<bool>());

  for (const char* n : {"read", "classify", "mesh", "cut", "score", "report"})
    EXPECT_TRUE((*stage(report, n))["ran"].get<bool>()) << n;
  EXPECT_FALSE((*stage(report, "excise"))["ran"].get<bool>());
  EXPECT_FALSE((*stage(report, "crop"))["ran"].get<bool>()); // crop: none
  // The output set the runner documents for a run without render.
  for (const char* f : {"report.json", "meshes/cut_walls.vtp", "meshes/swept.vtp",
                        "meshes/planned.vtp", "meshes/surface_final.vtp"})
    EXPECT_TRUE(fs::is_regular_file(dir / "out" / f)) << f;
  EXPECT_FALSE(fs::exists(dir / "out" / "report.html")); // report.html: false
  EXPECT_TRUE(leftovers(dir).empty());
}

namespace {

/// The slab cut with physics in four steps of @p dt: plunged after one, at its end after three.
SlabCut shortPhysicsCut(double dt) {
  SlabCut cut;
  cut.physics = true;
  cut.steps = 4;
  cut.dt = dt;
  cut.times = {0, dt, 3 * dt, 4 * dt};
  return cut;
}

} // namespace

TEST(RunStages, PhysicsStageRunsWithAPhysicsSection) {
  const fs::path dir = testDir();
  SlabCut cut = shortPhysicsCut(0.05);
  const auto report = runOk(dir, cut.write(dir / "s.yaml"), "out");
  const auto* physics = stage(report, "physics");
  ASSERT_NE(physics, nullptr);
  EXPECT_TRUE((*physics)["ran"].get<bool>());
  EXPECT_FALSE(physics->contains("reason"));
  ASSERT_TRUE(report.contains("stability"));
  EXPECT_EQ(report["stability"]["nan_count"], 0);
}

TEST(RunStages, CollisionStageRunsWithAContactBodyAndReportsItsContacts) {
  // A retractor plate (8 x 6 mm, 1 mm thick, lying flat) pressed 1 mm into the slab's top
  // beside the cut; the scalpel still cuts.
  const fs::path dir = testDir();
  SlabCut cut = shortPhysicsCut(0.05);
  cut.moreInstruments = "  - name: plate\n    type: retractor\n"
                        "    contact: {body: [[-4, -3], [4, 3]], thickness_mm: 1}\n"
                        "    trajectory:\n      keyframes:\n"
                        "        - {t: 0, tip: [0, -5, 5.6], direction: [1, 0, 0], normal: [0, 0, 1]}\n"
                        "        - {t: 0.2, tip: [0, -5, 3.5]}\n";
  const auto report = runOk(dir, cut.write(dir / "s.yaml"), "out");
  const auto* collision = stage(report, "collision");
  ASSERT_NE(collision, nullptr);
  EXPECT_TRUE((*collision)["ran"].get<bool>()) << *collision;
  ASSERT_TRUE(report.contains("collision"));
  EXPECT_EQ(report["collision"]["steps"], 4);
  EXPECT_GT(report["collision"]["max_contacts"].get<int>(), 0);
  EXPECT_TRUE(report["timing"]["stage_ms"].contains("collision"));
  EXPECT_GT(report["cut"]["dissociated_faces"].get<int>(), 0); // the scalpel cut as before
  // Without a contact body the stage is skipped, and says why.
  cut.moreInstruments.clear();
  const auto plain = runOk(dir, cut.write(dir / "p.yaml"), "plain");
  EXPECT_FALSE((*stage(plain, "collision"))["ran"].get<bool>());
  EXPECT_NE((*stage(plain, "collision"))["reason"].get<std::string>().find("contact"), std::string::npos);
  EXPECT_FALSE(plain.contains("collision"));
}

TEST(RunStages, GraspStageRunsWithForcepsAndReportsTheirForce) {
  // Forceps close at 0.1 s on the slab's top beside the cut (jaws 4 mm wide, 3 mm down, 4 mm
  // apart), lift it 2 mm and let go at 0.35 s.
  const fs::path dir = testDir();
  SlabCut cut = shortPhysicsCut(0.1);
  const auto forceps = [&](double z) {
    return "  - name: f\n    type: forceps\n"
           "    grasp: {jaws: [[-3, -2], [0, 2]], depth_mm: 4, close_s: 0.1, open_s: 0.35}\n"
           "    trajectory:\n      keyframes:\n"
           "        - {t: 0, tip: [0, -5, " + std::to_string(z) + "], direction: [0, 0, -1], normal: [0, 1, 0]}\n"
           "        - {t: 0.1, tip: [0, -5, " + std::to_string(z) + "]}\n"
           "        - {t: 0.3, tip: [0, -5, " + std::to_string(z + 2) + "]}\n";
  };
  cut.moreInstruments = forceps(2.6);
  const auto report = runOk(dir, cut.write(dir / "s.yaml"), "out");
  EXPECT_TRUE((*stage(report, "grasp"))["ran"].get<bool>());
  EXPECT_FALSE((*stage(report, "collision"))["ran"].get<bool>()); // the forceps have no contact body
  ASSERT_TRUE(report.contains("instrument_forces"));
  ASSERT_EQ(report["instrument_forces"].size(), 1u);
  const auto& f = report["instrument_forces"][0];
  EXPECT_EQ(f["name"], "f");
  EXPECT_EQ(f["type"], "forceps");
  EXPECT_GT(f["grasped_particles"].get<int>(), 0);
  EXPECT_NEAR(f["closed_at_s"].get<double>(), 0.2, 1e-9);
  EXPECT_NEAR(f["opened_at_s"].get<double>(), 0.4, 1e-9);
  ASSERT_EQ(f["time_s"].size(), 4u);
  ASSERT_EQ(f["force_n"].size(), 4u);
  EXPECT_EQ(f["force_n"][0][2].get<double>(), 0.0); // not yet closed
  EXPECT_GT(f["force_n"][1][2].get<double>(), 0.0); // lifting
  EXPECT_EQ(f["force_n"][3][2].get<double>(), 0.0); // let go
  EXPECT_GT(f["peak_n"].get<double>(), 0.0);
  EXPECT_GT(report["cut"]["dissociated_faces"].get<int>(), 0); // the scalpel cut as before
  // Jaws that close in the air hold nothing, and the run says so.
  cut.moreInstruments = forceps(30);
  const auto air = runOk(dir, cut.write(dir / "a.yaml"), "air");
  EXPECT_EQ(air["instrument_forces"][0]["grasped_particles"], 0);
  EXPECT_NE(air.dump().find("f (forceps) closed at t = 0.2 s on no tissue"), std::string::npos);
  // Without forceps the stage is skipped, and says why.
  cut.moreInstruments.clear();
  const auto plain = runOk(dir, cut.write(dir / "p.yaml"), "plain");
  EXPECT_FALSE((*stage(plain, "grasp"))["ran"].get<bool>());
  EXPECT_NE((*stage(plain, "grasp"))["reason"].get<std::string>().find("forceps"), std::string::npos);
  EXPECT_FALSE(plain.contains("instrument_forces"));
}

TEST(RunWarnings, TrajectoryThatNeverTouchesTheTissueRunsAndSaysSo) {
  const fs::path dir = testDir();
  SlabCut cut;
  cut.cutDepth = -2; // the tip stays 2 mm over the top face
  const auto report = runOk(dir, cut.write(dir / "s.yaml"), "out");
  EXPECT_TRUE(hasWarning(report, "never touched the tissue")) << report["warnings"];
  EXPECT_EQ(report["cut"]["dissociated_faces"], 0);
  EXPECT_EQ(report["cut"]["achieved_area_mm2"].get<double>(), 0.0);
  EXPECT_EQ(report["topology"]["pieces"], 1);
  EXPECT_EQ(report["score"].get<double>(), 0.0); // an empty cut scores 0
}

// ---- determinism ---------------------------------------------------------------------------

TEST(RunDeterminism, ThreadCountDoesNotChangeTheReport) {
  const fs::path dir = testDir();
  SlabCut cut;
  cut.physics = true;
  cut.steps = 8;
  cut.dt = 0.025;
  cut.times = {0, 0.05, 0.15, 0.2};
  const fs::path sc = cut.write(dir / "s.yaml");
  const auto one = runOk(dir, sc, "t1", "--threads 1");
  const auto two = runOk(dir, sc, "t2", "--threads 2");
  ASSERT_TRUE(one.contains("cut") && two.contains("cut"));
  // The cut actually happened and the solver ran, or the comparison proves little.
  ASSERT_GT(one["cut"]["dissociated_faces"].get<int>(), 0);
  ASSERT_TRUE(one.contains("stability"));
  EXPECT_EQ(one["timing"]["threads"], 1);
  EXPECT_EQ(two["timing"]["threads"], 2);
  const auto a = withoutTimingAndPaths(one, (dir / "t1").string());
  const auto b = withoutTimingAndPaths(two, (dir / "t2").string());
  EXPECT_EQ(a["cut"], b["cut"]);
  EXPECT_EQ(a["topology"], b["topology"]);
  EXPECT_EQ(a["stability"], b["stability"]);
  EXPECT_EQ(a, b) << nlohmann::json::diff(a, b).dump(1);
}

// ---- plausibility ----------------------------------------------------------------------------

/// Runs the physics slab with @p extra and checks that exit code and report agree: exit 0 with
/// a complete, stable report whose every plausibility peak is within its limit, or exit 3 with
/// a published report marked unstable that names the step, the check, its value over its limit
/// and the setting to change. @return the exit code
int runAndCheckPlausibility(const fs::path& dir, const SlabCut& cut, const std::string& name,
                            const std::string& extra) {
  const fs::path out = dir / name;
  const auto r = runIncise("run " + shellQuote(cut.write(dir / (name + ".yaml")).string()) + " --out " +
                               shellQuote(out.string()) + " " + extra,
                           dir);
  EXPECT_TRUE(r.exitCode == 0 || r.exitCode == 3) << name << ": " << r.exitCode << " " << r.err;
  if (!fs::is_regular_file(out / "report.json")) {
    ADD_FAILURE() << name << ": no report";
    return r.exitCode;
  }
  const auto report = readJson(out / "report.json");
  const auto& st = report["stability"];
  std::cout << "[" << name << "] exit " << r.exitCode << ", steps " << report["steps_done"]
            << ", plausibility " << st["plausibility"].dump() << ", inverted " << st["inverted_clusters"]
            << " of " << st["cluster_fits"] << " fits, speed hits " << st["speed_limit_hits"] << "\n";
  EXPECT_EQ(st["plausibility"].size(), 4u) << name;
  if (r.exitCode == 0) {
    EXPECT_TRUE(report["complete"].get<bool>()) << name;
    EXPECT_TRUE(report["stable"].get<bool>()) << name;
    for (const auto& [check, v] : st["plausibility"].items())
      EXPECT_LE(v["value"].get<double>(), v["limit"].get<double>()) << name << ": " << check;
  } else {
    EXPECT_FALSE(report["complete"].get<bool>()) << name;
    EXPECT_FALSE(report["stable"].get<bool>()) << name;
    EXPECT_LT(report["steps_done"].get<int>(), report["steps_planned"].get<int>()) << name;
    const auto& stop = st["stopped"];
    EXPECT_TRUE(st["plausibility"].contains(stop["check"].get<std::string>())) << stop;
    EXPECT_GT(stop["value"].get<double>(), stop["limit"].get<double>()) << stop;
    EXPECT_EQ(stop["step"], report["steps_done"]) << stop;
    EXPECT_NE(stop["fix"].get<std::string>().find("simulation."), std::string::npos) << stop;
    EXPECT_NE(r.err.find(stop["check"].get<std::string>()), std::string::npos) << r.err;
    EXPECT_FALSE(hasWarning(report, "never touched")) << name << ": stopped before the blade got there";
  }
  return r.exitCode;
}

SlabCut physicsSlab() {
  SlabCut cut;
  cut.physics = true;
  cut.steps = 10;
  cut.dt = 0.05;
  cut.times = {0, 0.1, 0.4, 0.5};
  return cut;
}

TEST(RunPlausibility, HeldSlabRunsStableAndPlausible) {
  const fs::path dir = testDir();
  EXPECT_EQ(runAndCheckPlausibility(dir, physicsSlab(), "held", ""), 0);
}

TEST(RunPlausibility, OneSubstepOfALongStepStaysPlausible) {
  // The implicit step holds the slab at any step length: one substep of 0.1 s ends stable.
  const fs::path dir = testDir();
  SlabCut cut = physicsSlab();
  cut.dt = 0.1;
  cut.substepS = 0.1;
  EXPECT_EQ(runAndCheckPlausibility(dir, cut, "dt0.1", ""), 0);
}

TEST(RunPlausibility, HundredfoldGravityOnJellyEndsWithExit3) {
  // 10 Pa (a thousandth of fat) under a hundred times gravity sinks far beyond its size.
  const fs::path dir = testDir();
  SlabCut cut = physicsSlab();
  cut.dt = 0.1;
  EXPECT_EQ(runAndCheckPlausibility(dir, cut, "g100",
                                    "--set 'simulation.gravity=[0, 0, -981000]' "
                                    "--set 'tissues[0].material.youngs_modulus_kpa=0.01'"),
            3);
}

TEST(RunPlausibility, LargePlasticLimitEndsStableOrWithExit3) {
  const fs::path dir = testDir();
  runAndCheckPlausibility(dir, physicsSlab(), "plastic",
                          "--set 'tissues[0].material.plasticity={yield: 0, creep: 480, max: 1.5}'");
}

// ---- step size -----------------------------------------------------------------------------

class RunStepSize : public ::testing::TestWithParam<std::string> {};

// The same blade path cut in 100 steps and in one. In snap mode a face is cut when its dual
// segment crosses the union of the sweep, so the topology cannot depend on how the sweep was
// divided. In split mode every step cuts up to where the blade stopped, leaving that front's
// face inside the cells: more, smaller cells, but the same cut walls and pieces.
TEST_P(RunStepSize, HundredStepsAndOneStepGiveTheSameCut) {
  const fs::path dir = testDir();
  SlabCut cut;
  cut.phantom = "phantom:slab?x=30&y=20&z=10&spacing=1";
  cut.spacing = 1;
  cut.mode = GetParam();
  cut.times = {0, 0.02, 0.08, 0.1}; // the whole path within one step of 0.1 s
  const fs::path sc = cut.write(dir / "s.yaml");
  const auto many = runOk(dir, sc, "many", "--set simulation.dt=0.001 --set simulation.steps=100");
  const auto once = runOk(dir, sc, "once", "--set simulation.dt=0.1 --set simulation.steps=1");
  ASSERT_TRUE(many.contains("topology") && once.contains("topology"));
  EXPECT_EQ(many["timing"]["steps"], 100);
  EXPECT_EQ(once["timing"]["steps"], 1);
  ASSERT_GT(many["cut"]["dissociated_faces"].get<int>(), 0);
  EXPECT_EQ(many["topology"]["pieces"], once["topology"]["pieces"]);
  if (GetParam() == "snap") {
    for (const char* k : {"cells", "darts", "particles", "edges", "boundary_faces"})
      EXPECT_EQ(many["topology"][k], once["topology"][k]) << k;
    EXPECT_EQ(many["cut"]["split_cells"], once["cut"]["split_cells"]);
    EXPECT_EQ(many["cut"]["dissociated_faces"], once["cut"]["dissociated_faces"]);
  } else {
    EXPECT_GT(many["topology"]["cells"].get<int>(), once["topology"]["cells"].get<int>());
  }
  EXPECT_NEAR(many["cut"]["achieved_area_mm2"].get<double>(),
              once["cut"]["achieved_area_mm2"].get<double>(), 1e-6);
  const auto& a = many["cut"]["accuracy"];
  const auto& b = once["cut"]["accuracy"];
  EXPECT_NEAR(a["hausdorff_mm"].get<double>(), b["hausdorff_mm"].get<double>(), 1e-6);
  EXPECT_NEAR(a["depth_error_mm"]["max_abs"].get<double>(), b["depth_error_mm"]["max_abs"].get<double>(), 1e-6);
}

INSTANTIATE_TEST_SUITE_P(Modes, RunStepSize, ::testing::Values("split", "snap"));

// ---- metrics against the geometry ----------------------------------------------------------
//
// phantom:slab?x=60&y=40&z=20&spacing=1 is a box |x| <= 30, |y| <= 20, |z| <= 10 mm whose
// field is exactly 500 on its faces (a linear ramp 4 samples wide), so at iso 500 the top of
// the tissue is the plane z = 10. The crop box [-25, -6, 0, 25, 6, 14] starts on whole
// millimetres, so the 1 mm lattice has planes at every integer coordinate: the samples of the
// top face (value 500, not inside) put the marching-cubes surface at z = 10 - 1e-3 h (the
// mesher's minEdgeFraction), and the cut's planned bottom z = 6 and ends x = -20, 20 fall on
// lattice planes, so the cells the blade crosses are exactly those of x in [-20, 20],
// z in [6, 10] and none is left half-entered.
//
// The blade, upright in the plane y = y0, plunges at x = -20 to z = 6, travels to x = 20 and
// is withdrawn. Plunge and withdrawal move the edge along itself and sweep no area. So in
// split mode the achieved cut is the rectangle x in [-20, 20], z in [6, 10 - 1e-3] in the
// plane y = y0, and the plan is x in [-20, 20], z in [6, 10] in the same plane.

SlabCut exactSlabCut(double planeY) {
  SlabCut c;
  c.phantom = "phantom:slab?x=60&y=40&z=20&spacing=1";
  c.top = 10;
  c.crop = "[-25, -6, 0, 25, 6, 14]";
  c.spacing = 1;
  c.planeY = planeY;
  c.x0 = -20;
  c.x1 = 20;
  c.cutDepth = 4;
  c.plannedDepth = 4;
  c.above = 3;
  c.times = {0, 0.2, 0.8, 1.0};
  c.dt = 0.1;
  c.steps = 10;
  return c;
}

class RunMetrics : public ::testing::TestWithParam<double> {
protected:
  SlabCut exactCut() const { return exactSlabCut(GetParam()); }
};

TEST_P(RunMetrics, ExactStraightCutScoresPerfectly) {
  const fs::path dir = testDir();
  const auto report = runOk(dir, exactCut().write(dir / "s.yaml"), "out");
  ASSERT_TRUE(report.contains("cut"));
  const auto& cut = report["cut"];
  EXPECT_EQ(cut["unsupported_cells"], 0);

  // Achieved area: 40 mm x (4 - 1e-3) mm, up to the sampled field's float round-off.
  EXPECT_NEAR(cut["achieved_area_mm2"].get<double>(), 40.0 * (4.0 - 1e-3), 1e-3);

  // Fidelity compares the achieved cut with the swept surface clipped to the tissue, which
  // the runner resolves with sub-triangles of edge <= 0.5 h kept by their centroid: its top
  // edge lies within 0.5 h of z = 10, and elsewhere the two surfaces coincide. So the
  // Hausdorff distance is at most 0.5 h (+ the 1e-3 surface offset), and the mean at most the
  // area of a 0.5 h band times half its height over both areas: 0.5 * 0.25 * 40 / 320 < 0.016.
  const auto& fid = cut["fidelity"];
  EXPECT_LE(fid["hausdorff_mm"].get<double>(), 0.5 + 2e-3);
  EXPECT_LE(fid["hd95_mm"].get<double>(), 0.5 + 2e-3);
  EXPECT_LE(fid["mean_mm"].get<double>(), 0.016);
  EXPECT_GE(fid["completeness"].get<double>(), 0.999);
  EXPECT_GE(fid["precision"].get<double>(), 0.999);

  // Accuracy compares with the exact plan: the only difference is the 1e-3 mm strip at the
  // top, so distances are at most 1e-3 (Hausdorff probes every corner: exact here), and every
  // sample lies within the 1 mm tolerance: completeness and precision are exactly 1.
  const auto& acc = cut["accuracy"];
  EXPECT_LE(acc["hausdorff_mm"].get<double>(), 2e-3);
  EXPECT_LE(acc["mean_mm"].get<double>(), 1e-4);
  EXPECT_DOUBLE_EQ(acc["completeness"].get<double>(), 1.0);
  EXPECT_DOUBLE_EQ(acc["precision"].get<double>(), 1.0);
  // Depth: the deepest achieved point of every station is on the lattice plane z = 6, 4 mm
  // under the path: exact (the slab clipping is exact for straight paths).
  EXPECT_NEAR(acc["depth_error_mm"]["mean"].get<double>(), 0.0, 1e-6);
  EXPECT_NEAR(acc["depth_error_mm"]["max_abs"].get<double>(), 0.0, 1e-6);
  EXPECT_NEAR(acc["length_mm"]["planned"].get<double>(), 40.0, 1e-9);
  EXPECT_NEAR(acc["length_mm"]["achieved"].get<double>(), 40.0, 1e-6);
  EXPECT_NEAR(acc["damage_area_mm2"].get<double>(), 0.0, 1e-9);
  EXPECT_FALSE(acc["no_go"]["touched"].get<bool>());
  // Score: 100 - 20 * mean / tau - 20 * mean|depth error| / tau = 100 - O(1e-3).
  EXPECT_GT(report["score"].get<double>(), 99.99);
  EXPECT_LE(report["score"].get<double>(), 100.0);
}

TEST_P(RunMetrics, ShallowCutHasDepthErrorMinusTwoAndALowerScore) {
  // The same cut with the tip 2 mm short: achieved x in [-20, 20], z in [8, 10 - 1e-3].
  const fs::path dir = testDir();
  SlabCut c = exactCut();
  c.cutDepth = 2;
  const auto report = runOk(dir, c.write(dir / "s.yaml"), "out");
  ASSERT_TRUE(report.contains("cut"));
  const auto& acc = report["cut"]["accuracy"];
  // Every station's deepest cut is 2 mm, planned 4: error -2 everywhere.
  EXPECT_NEAR(acc["depth_error_mm"]["mean"].get<double>(), -2.0, 1e-6);
  EXPECT_NEAR(acc["depth_error_mm"]["min"].get<double>(), -2.0, 1e-6);
  EXPECT_NEAR(acc["depth_error_mm"]["max"].get<double>(), -2.0, 1e-6);
  EXPECT_NEAR(acc["length_mm"]["achieved"].get<double>(), 40.0, 1e-6);
  // The plan's bottom corners are 2 mm from the achieved bottom edge (corners are probed).
  EXPECT_NEAR(acc["hausdorff_mm"].get<double>(), 2.0, 1e-6);
  // Completeness: the plan within 1 mm of the achieved cut is z in [7, 10] of [6, 10]: 0.75.
  // The plan's two triangles (40 x 4 mm) are sampled in 161^2 sub-triangles each, rows
  // 4 / 161 = 0.025 mm apart, so the share is off by at most about one row: 0.025 / 4 < 0.01.
  EXPECT_NEAR(acc["completeness"].get<double>(), 0.75, 0.01);
  EXPECT_DOUBLE_EQ(acc["precision"].get<double>(), 1.0);
  // Mean: the plan's distance to the cut is 8 - z over z in [6, 8] and 0 above; the cut's
  // distance to the plan is 0. (40 * 2^2 / 2) / (|A| + |B|) = 80 / (40 * 1.999 + 160).
  // Centroid samples integrate a linear function exactly, so only the kink at z = 8 and the
  // 1e-3 strip add error, far below 1e-3.
  const double mean = 80.0 / (40.0 * 1.999 + 160.0);
  EXPECT_NEAR(acc["mean_mm"].get<double>(), mean, 1e-3);
  // Score = 100 * (0.3 C + 0.2 P + 0.2 (1 - mean) + 0.2 (1 - min(1, 2)) + 0.1 (1 - 0)), tau = 1.
  const double score = 100.0 * (0.3 * 0.75 + 0.2 * 1.0 + 0.2 * (1.0 - mean) + 0.0 + 0.1);
  EXPECT_NEAR(report["score"].get<double>(), score, 0.4); // 0.3 from completeness, 0.02 from mean
  EXPECT_LT(report["score"].get<double>(), 70.0);

  // The simulator itself was as faithful as in the full-depth cut.
  EXPECT_LE(report["cut"]["fidelity"]["hausdorff_mm"].get<double>(), 0.5 + 2e-3);
}

// The blade plane on a lattice plane (faces dissociated as they lie), in the middle of the
// cells, and at a generic offset (cells split at 30% of their edges).
INSTANTIATE_TEST_SUITE_P(BladePlanes, RunMetrics, ::testing::Values(0.0, 0.5, 0.3),
                         [](const auto& info) {
                           return "y" + std::to_string(int(std::lround(info.param * 10)));
                         });

TEST(RunMetricsSnap, StaircaseErrorIsTheOffsetToTheNearestLatticeFace) {
  // Snap mode dissociates the faces whose dual segment (cell centroid to cell centroid)
  // crosses the sweep. With the blade in the plane y = 0.3, those are the lattice faces in
  // y = 0 over x in [-20, 20], z in [6, 10 - 1e-3]: the plan moved 0.3 mm sideways. So every
  // point of either surface is 0.3 mm from the other (the 1e-3 strip at the top adds at most
  // sqrt(0.3^2 + 1e-6) - 0.3 < 2e-6 to the maxima and 1e-5 to the mean), the depth is exact
  // and the score is 100 * (0.3 + 0.2 + 0.2 * (1 - 0.3) + 0.2 + 0.1) = 94.
  const fs::path dir = testDir();
  SlabCut c = exactSlabCut(0.3);
  c.mode = "snap";
  const auto report = runOk(dir, c.write(dir / "s.yaml"), "out");
  ASSERT_TRUE(report.contains("cut"));
  EXPECT_EQ(report["cut"]["mode"], "snap");
  EXPECT_NEAR(report["cut"]["achieved_area_mm2"].get<double>(), 40.0 * (4.0 - 1e-3), 1e-3);
  const auto& acc = report["cut"]["accuracy"];
  EXPECT_NEAR(acc["hausdorff_mm"].get<double>(), 0.3, 1e-5);
  EXPECT_NEAR(acc["mean_mm"].get<double>(), 0.3, 1e-4);
  EXPECT_DOUBLE_EQ(acc["completeness"].get<double>(), 1.0);
  EXPECT_DOUBLE_EQ(acc["precision"].get<double>(), 1.0);
  EXPECT_NEAR(acc["depth_error_mm"]["max_abs"].get<double>(), 0.0, 1e-6);
  EXPECT_NEAR(acc["length_mm"]["achieved"].get<double>(), 40.0, 1e-6);
  EXPECT_NEAR(report["score"].get<double>(), 94.0, 0.01);
}
