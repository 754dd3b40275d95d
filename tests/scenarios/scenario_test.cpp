// Scenario parsing and validation: built-in scenarios, error positions and wording,
// suggestions, overrides, warnings and derived values.
#include "incise/scenarios/scenario.h"

#include <filesystem>
#include <fstream>
#include <sstream>

#include <gtest/gtest.h>

#include "incise/base/error.h"
#include "incise/volumes/field.h"

using namespace incise::scenarios;
namespace fs = std::filesystem;

namespace {

// A small valid scenario; line numbers matter to the tests that edit it (see kLines).
const char* kBase = R"(name: base
volume:
  source: phantom:sphere
tissues:
  - name: core
    range: [900, 1000]
    material: {youngs_modulus_kpa: 50}
  - name: ball
    iso: 500
simulation:
  dt: 0.01
  duration: 1
instruments:
  - name: s
    trajectory:
      keyframes:
        - {t: 0, tip: [0, 0, 30], direction: [0, 0, -1], normal: [0, 1, 0]}
        - {t: 1, tip: [0, 0, 10]}
target:
  path: [[0, 0, 20], [5, 0, 20]]
  depth_mm: 2
)";

Scenario parse(const std::string& yaml, const std::vector<std::string>& overrides = {}) {
  ParseOptions options;
  options.overrides = overrides;
  return parseScenarioString(yaml, "pad.yaml", "/tmp", options);
}

// The message lines of the InputError that parsing @p yaml throws (empty if it parses).
std::vector<std::string> errorsOf(const std::string& yaml, const std::vector<std::string>& overrides = {}) {
  try {
    parse(yaml, overrides);
  } catch (const incise::InputError& e) {
    std::vector<std::string> lines;
    std::istringstream in(e.what());
    for (std::string line; std::getline(in, line);)
      lines.push_back(line);
    return lines;
  }
  return {};
}

// The base document with line @p line (1-based) replaced by @p text (several lines allowed).
std::string withLine(int line, const std::string& text) {
  std::istringstream in(kBase);
  std::string out, l;
  for (int i = 1; std::getline(in, l); ++i)
    out += (i == line ? text : l) + "\n";
  return out;
}

std::string withExtra(const std::string& text) { return std::string(kBase) + text; }

} // namespace

TEST(Scenario, BaseParses) {
  const Scenario s = parse(kBase);
  EXPECT_EQ(s.name, "base");
  EXPECT_EQ(s.volume.source, "phantom:sphere");
  ASSERT_EQ(s.tissues.size(), 2u);
  EXPECT_EQ(s.outerTissue, 1u);
  EXPECT_FLOAT_EQ(s.surfaceIso(), 500.0f);
  EXPECT_TRUE(s.tissues[1].isIso);
  EXPECT_DOUBLE_EQ(s.tissues[0].material.youngsModulus, 50e3);
  EXPECT_DOUBLE_EQ(s.tissues[1].material.density, 1.05e-3);
  EXPECT_EQ(s.tissues[0].material.name, "core");
  EXPECT_EQ(s.simulation.steps, 100);
  EXPECT_FALSE(s.hasPhysics());
  EXPECT_FALSE(s.hasRender());
  EXPECT_FALSE(s.hasPlasticity());
  EXPECT_TRUE(s.warnings.empty()) << s.warnings.front();
  ASSERT_TRUE(s.target);
  EXPECT_EQ(s.target->depthMm, (std::vector<double>{2, 2}));
  EXPECT_EQ(s.target->pointWhere[1], "pad.yaml:20:22");
  EXPECT_NEAR((s.instruments[0].trajectory.poseAt(0.5).tip - Eigen::Vector3d(0, 0, 20)).norm(), 0, 1e-12);
}

TEST(Scenario, EveryBuiltinScenarioParses) {
  const fs::path dir = fs::path(INCISE_SOURCE_DIR) / "assets" / "scenarios";
  EXPECT_EQ(fs::path(builtinScenarioDir()).lexically_normal(), dir.lexically_normal());
  int count = 0;
  for (const auto& entry : fs::directory_iterator(dir)) {
    if (entry.path().extension() != ".yaml")
      continue;
    ++count;
    const std::string name = entry.path().filename().string();
    if (name == "scalp-mri.yaml" && !fs::exists("/usr/share/mricron/templates/ch2.nii.gz")) {
      std::cout << "skipping " << name << ": the mricron-data package is not installed\n";
      continue;
    }
    if (name == "abdomen-ct.yaml" &&
        !fs::exists(entry.path().parent_path() / "../../../shared/data/ct-abdomen-totalsegmentator/example_ct.nii.gz")) {
      std::cout << "skipping " << name << ": ../shared/data is not beside the repository\n";
      continue;
    }
    SCOPED_TRACE(name);
    Scenario s;
    try {
      s = parseScenarioFile(entry.path().string());
    } catch (const incise::InputError& e) {
      FAIL() << e.what();
    }
    EXPECT_FALSE(s.instruments.empty());
    EXPECT_TRUE(s.hasRender());
    EXPECT_TRUE(s.hasPhysics());
    // Every built-in keeps its blade inside the simulated time and is free of warnings (the
    // excision has no target on purpose and says so).
    for (const std::string& w : s.warnings)
      EXPECT_TRUE(name == "excision.yaml" && w.find("no target section") != std::string::npos) << w;
    for (const Instrument& inst : s.instruments)
      EXPECT_LE(inst.trajectory.endTime(), s.simulation.duration + 1e-9);
  }
  EXPECT_GE(count, 4);
}

TEST(Scenario, DefaultScenarioMatchesItsPlan) {
  const Scenario s = parseScenarioFile(builtinScenarioDir() + "/default.yaml");
  EXPECT_EQ(s.volume.source.rfind("phantom:skin-pad", 0), 0u);
  ASSERT_TRUE(s.target);
  EXPECT_EQ(s.target->path.size(), 2u);
  EXPECT_NEAR((s.target->path[1] - s.target->path[0]).norm(), 40.0, 1e-12);
  EXPECT_DOUBLE_EQ(s.target->depthMm[0], 4.0);
  EXPECT_DOUBLE_EQ(s.target->toleranceMm, 1.0);
  EXPECT_EQ(s.tissues[s.outerTissue].name, "skin");
  EXPECT_FLOAT_EQ(s.surfaceIso(), -500.0f);
  bool vesselNoGo = false;
  for (const Tissue& t : s.tissues)
    if (t.name == "vessel")
      vesselNoGo = t.noGo && t.minValue <= 300 && t.maxValue >= 300;
  EXPECT_TRUE(vesselNoGo);
  EXPECT_GT(s.tissues[s.outerTissue].material.prestrain.maxCoeff(), 0.0);
  EXPECT_EQ(s.simulation.physics->pins.size(), 5u);
  // Halfway through the cut the blade tip is at the centre, 4 mm deep; it moves at 10 mm/s.
  const Trajectory& tr = s.instruments[0].trajectory;
  EXPECT_NEAR((tr.poseAt(3).tip - Eigen::Vector3d(0, 0, -4)).norm(), 0, 1e-9);
  EXPECT_NEAR((tr.poseAt(3.5).tip - tr.poseAt(2.5).tip).norm(), 10.0, 1e-9);
  EXPECT_GT(tr.poseAt(3).heel.z(), 0.0); // the heel stays above the skin
}

TEST(Scenario, ScalpScenarioCropsAroundTheCut) {
  if (!fs::exists("/usr/share/mricron/templates/ch2.nii.gz"))
    GTEST_SKIP() << "mricron-data is not installed";
  const Scenario s = parseScenarioFile(builtinScenarioDir() + "/scalp-mri.yaml");
  EXPECT_EQ(s.volume.source, "/usr/share/mricron/templates/ch2.nii.gz");
  const auto crop = cropRegion(s);
  ASSERT_TRUE(crop);
  EXPECT_NEAR(crop->min.z(), 93.4 - 0.25 - 10, 1e-6); // deepest blade tip, sweep step, margin
  EXPECT_NEAR(crop->min.x(), -15 - 0.25 - 10, 1e-6);
  EXPECT_EQ(s.render->camera.kind, CameraDef::Kind::Auto); // along the skin normal at the target
  EXPECT_TRUE(s.simulation.physics->pins.empty());          // the crop faces hold the scalp
  EXPECT_TRUE(s.simulation.physics->anatomicalBoundary);
  // ch2's world bounds: x -90..90, y -126..90, z -72..108.
  incise::volumes::WorldBox bounds{{-90, -126, -72}, {90, 90, 108}};
  EXPECT_NO_THROW(checkTargetInside(s, bounds));
}

TEST(Scenario, AScenarioWithoutInstrumentsOnlyMeshesAndSaysSo) {
  for (const char* edit : {"instruments=null", "instruments=[]"}) {
    const Scenario s = parse(kBase, {edit, "target=null"});
    EXPECT_TRUE(s.instruments.empty()) << edit;
    bool warned = false;
    for (const auto& w : s.warnings) warned = warned || w.find("no instruments") != std::string::npos;
    EXPECT_TRUE(warned) << edit;
  }
}

TEST(Scenario, UnknownKeySuggestsNearest) {
  const auto errors = errorsOf(withLine(11, "  spcing_mm: 1"));
  ASSERT_EQ(errors.size(), 1u);
  EXPECT_EQ(errors[0], "pad.yaml:11:3: simulation.spcing_mm is not a known key; did you mean spacing_mm?");
}

TEST(Scenario, UnknownKeyWithoutNearMatchListsKnownKeys) {
  const auto errors = errorsOf(withLine(3, "  source: phantom:sphere\n  zzzzzz: 3"));
  ASSERT_EQ(errors.size(), 1u);
  EXPECT_EQ(errors[0], "pad.yaml:4:3: volume.zzzzzz is not a known key; known keys are source, crop, margin_mm, "
                       "max_voxels");
}

TEST(Scenario, OutOfRangeNamesPathExpectationAndValue) {
  const auto errors = errorsOf(withLine(7, "    material: {poisson_ratio: 0.7}"));
  ASSERT_EQ(errors.size(), 1u);
  EXPECT_EQ(errors[0], "pad.yaml:7:31: tissues[0].material.poisson_ratio must be in [0, 0.49], got 0.7");
  EXPECT_EQ(errorsOf(withLine(11, "  dt: 0.5"))[0], "pad.yaml:11:7: simulation.dt must be in [1e-06, 0.1], got 0.5");
  EXPECT_EQ(errorsOf(withLine(21, "  depth_mm: 0"))[0], "pad.yaml:21:13: target.depth_mm must be > 0, got 0");
}

TEST(Scenario, WrongTypeSaysWhatWasExpected) {
  EXPECT_EQ(errorsOf(withLine(11, "  dt: [1, 2]"))[0], "pad.yaml:11:7: simulation.dt: expected a number, got a list");
  EXPECT_EQ(errorsOf(withLine(11, "  dt: fast"))[0], "pad.yaml:11:7: simulation.dt: expected a number, got 'fast'");
  EXPECT_EQ(errorsOf(withLine(12, "  steps: 2.5"))[0],
            "pad.yaml:12:10: simulation.steps: expected a whole number, got '2.5'");
  EXPECT_EQ(errorsOf(withLine(7, "    material: 0.9"))[0],
            "pad.yaml:7:15: tissues[0].material must be one of soft, skin, fat, muscle, vessel, got '0.9'");
  EXPECT_EQ(errorsOf(withLine(7, "    material: [1, 2]"))[0],
            "pad.yaml:7:15: tissues[0].material: expected a map, got a list");
  EXPECT_EQ(errorsOf(withLine(9, "    iso: {a: 1}"))[0], "pad.yaml:9:10: tissues[1].iso: expected a number, got a map");
  EXPECT_EQ(errorsOf(withLine(9, "    iso:"))[0], "pad.yaml:9:5: tissues[1].iso: expected a number, got nothing");
  EXPECT_EQ(errorsOf(withLine(20, "  path: [[0, 0, 20], [5, 0]]"))[0],
            "pad.yaml:20:22: target.path[1]: expected a list of 3 numbers, got 2 items");
}

TEST(Scenario, MalformedYamlGivesItsPosition) {
  const auto errors = errorsOf("name: x\nvolume: {source: a\n");
  ASSERT_EQ(errors.size(), 1u);
  EXPECT_EQ(errors[0].rfind("pad.yaml:", 0), 0u);
  EXPECT_NE(errors[0].find(": invalid YAML: "), std::string::npos) << errors[0];
  const auto bad = errorsOf("a:\n  b: 1\n c: 2\n");
  ASSERT_EQ(bad.size(), 1u);
  EXPECT_EQ(bad[0], "pad.yaml:3:2: invalid YAML: end of map not found");
}

TEST(Scenario, AllErrorsAreReportedTogether) {
  std::string yaml = withLine(11, "  dt: 0.5");
  yaml = std::string(yaml).replace(yaml.find("youngs_modulus_kpa: 50"), 22, "youngs_modulus_kpa: 0");
  yaml += "cut: {mode: splt}\n";
  const auto errors = errorsOf(yaml);
  ASSERT_EQ(errors.size(), 3u);
  EXPECT_EQ(errors[0], "pad.yaml:7:36: tissues[0].material.youngs_modulus_kpa must be in (0, 100000], got 0");
  EXPECT_EQ(errors[1], "pad.yaml:11:7: simulation.dt must be in [1e-06, 0.1], got 0.5");
  EXPECT_EQ(errors[2], "pad.yaml:22:13: cut.mode must be one of split, snap, got 'splt'; did you mean split?");
}

TEST(Scenario, BladeAndKeyframeErrors) {
  const std::string blade = "    blade: {length_mm: 0}\n    trajectory:";
  EXPECT_EQ(errorsOf(withLine(15, blade))[0], "pad.yaml:15:24: instruments[0].blade.length_mm must be > 0, got 0");
  EXPECT_EQ(errorsOf(withLine(18, "        - {t: 0, tip: [0, 0, 10]}"))[0],
            "pad.yaml:18:15: instruments[0].trajectory.keyframes[1].t must be greater than the previous "
            "keyframe's t (0), got 0");
  EXPECT_EQ(errorsOf(withLine(17, "        - {t: 0, tip: [0, 0, 30]}"))[0],
            "pad.yaml:17:11: instruments[0].trajectory.keyframes[0] needs the blade orientation: direction and "
            "normal, or rotation: [rx, ry, rz]");
  EXPECT_EQ(errorsOf(withLine(17, "        - {t: 0, tip: [0, 0, 30], direction: [0, 0, -1], normal: [0, 0, 2]}"))[0],
            "pad.yaml:17:66: instruments[0].trajectory.keyframes[0].normal must not be parallel to "
            "instruments[0].trajectory.keyframes[0].direction; the normal is perpendicular to the blade plane");
  EXPECT_EQ(errorsOf(withLine(17, "        - {t: 0, tip: [0, 0, 30], rotation: [0, 0], normal: [0, 1, 0]}"))[0],
            "pad.yaml:17:45: instruments[0].trajectory.keyframes[0].rotation cannot be given together with "
            "direction/normal; keep one form");
}

TEST(Scenario, ExclusiveAndMissingKeys) {
  EXPECT_EQ(errorsOf(withLine(12, "  duration: 1\n  steps: 10"))[0],
            "pad.yaml:12:13: simulation.duration cannot be given together with simulation.steps; keep one");
  EXPECT_EQ(errorsOf(withLine(3, "  crop: auto"))[0],
            "pad.yaml:3:3: volume.source is missing; give a volume file or a phantom:NAME spec");
  EXPECT_EQ(errorsOf(withLine(9, "    iso: 500\n    range: [0, 1]"))[0],
            "pad.yaml:9:10: tissues[1].iso cannot be given together with tissues[1].range; a tissue is a range "
            "[min, max] or everything >= iso");
  EXPECT_EQ(errorsOf(withLine(3, "  source: phantom:sphere\n  source: phantom:torus"))[0],
            "pad.yaml:4:3: duplicate key source; remove one of the two");
  EXPECT_EQ(errorsOf(withLine(3, "  source: does/not/exist.nii"))[0],
            "pad.yaml:3:11: volume.source 'does/not/exist.nii' does not exist (looked for /tmp/does/not/exist.nii); "
            "give a path relative to the scenario file, an absolute path or phantom:NAME");
  EXPECT_EQ(errorsOf("")[0], "pad.yaml:1:1: the scenario is empty; expected a map with volume, tissues and "
                             "instruments");
}

TEST(Scenario, OuterSurfaceRule) {
  // Without iso the smallest range minimum is the outer surface.
  const Scenario s = parse(withLine(9, "    range: [400, 899]"));
  EXPECT_EQ(s.outerTissue, 1u);
  EXPECT_FLOAT_EQ(s.surfaceIso(), 400.0f);
  EXPECT_TRUE(s.warnings.empty());
  const Scenario t = parse(withLine(9, "    range: [950, 1200]"));
  EXPECT_EQ(t.outerTissue, 0u);
  ASSERT_EQ(t.warnings.size(), 1u); // 950..1000 overlaps core
  EXPECT_EQ(t.warnings[0], "pad.yaml:9:12: tissues[1] (ball) overlaps tissues[0] (core); values in both are "
                           "classified as core, the first listed");
  EXPECT_EQ(errorsOf(withLine(9, "    range: [900, 950]"))[0],
            "pad.yaml:9:12: tissues[1] shares the smallest range minimum 900 with tissues[0], so the outer surface "
            "is ambiguous; lower one minimum or give one tissue iso");
  EXPECT_EQ(errorsOf(withLine(6, "    iso: 900"))[0],
            "pad.yaml:9:10: tissues[1].iso: only one tissue may use iso (tissues[0] does); give this one a range");
  // An iso tissue listed first swallows the ranges after it (first listed wins): a warning.
  const std::string block = "  - name: core\n    range: [900, 1000]\n    material: {youngs_modulus_kpa: 50}\n"
                            "  - name: ball\n    iso: 500\n";
  std::string swapped = kBase;
  swapped.replace(swapped.find(block), block.size(),
                  "  - name: ball\n    iso: 500\n  - name: core\n    range: [900, 1000]\n    material: {}\n");
  const Scenario u = parse(swapped);
  ASSERT_EQ(u.warnings.size(), 1u);
  EXPECT_EQ(u.warnings[0], "pad.yaml:8:12: tissues[1] (core) overlaps tissues[0] (ball); values in both are "
                           "classified as ball, the first listed");
}

TEST(Scenario, PinsAndPhysics) {
  const std::string physics = "  physics:\n"
                              "    clusters: 50\n"
                              "    pins:\n"
                              "      - {plane: {point: [0, 0, -5], normal: [0, 0, 2]}, side: positive}\n"
                              "      - {box: [-1, -1, -1, 1, 1, 1], motion: {keyframes: [{t: 0, offset: [0, 0, 0]}, "
                              "{t: 1, offset: [2, 0, 0]}]}}\n"
                              "      - {tissue: core}\n";
  const Scenario s = parse(withLine(12, "  duration: 1\n" + physics));
  ASSERT_TRUE(s.hasPhysics());
  const PhysicsDef& p = *s.simulation.physics;
  EXPECT_EQ(p.clusters, 50);
  ASSERT_EQ(p.pins.size(), 3u);
  EXPECT_EQ(p.pins[0].kind, PinRegion::Kind::Plane);
  EXPECT_TRUE(p.pins[0].positiveSide);
  EXPECT_NEAR((p.pins[0].normal - Eigen::Vector3d(0, 0, 1)).norm(), 0, 1e-12);
  EXPECT_NEAR((p.pins[1].offsetAt(0.25) - Eigen::Vector3d(0.5, 0, 0)).norm(), 0, 1e-12);
  EXPECT_NEAR((p.pins[1].offsetAt(9) - Eigen::Vector3d(2, 0, 0)).norm(), 0, 1e-12);
  EXPECT_EQ(p.pins[2].tissueIndex, 0u);
  EXPECT_NEAR((p.pins[0].offsetAt(3)).norm(), 0, 0);

  std::string bad = withLine(12, "  duration: 1\n" + physics);
  bad.replace(bad.find("tissue: core"), 12, "tissue: coer");
  EXPECT_EQ(errorsOf(bad)[0], "pad.yaml:18:18: simulation.physics.pins[2].tissue 'coer' is not a tissue of this "
                              "scenario; did you mean core?");
  const Scenario d = parse(withLine(12, "  duration: 1\n  physics:\n"));
  ASSERT_TRUE(d.hasPhysics());
  EXPECT_DOUBLE_EQ(d.simulation.physics->clusterRadiusMm, 3.0);
}

TEST(Scenario, PlasticityQuery) {
  const Scenario s = parse(withLine(7, "    material: {plasticity: {yield: 0.01, creep: 0.3, hardening: 1, max: 0.2}}"));
  EXPECT_TRUE(s.hasPlasticity());
  EXPECT_DOUBLE_EQ(s.tissues[0].material.creep, 0.3);
  EXPECT_DOUBLE_EQ(s.tissues[0].material.maxPlastic, 0.2);
  EXPECT_DOUBLE_EQ(s.tissues[0].material.hardening, 1.0);
  EXPECT_FALSE(parse(withLine(7, "    material: {plasticity: {yield: 0.01}}")).hasPlasticity());
  EXPECT_DOUBLE_EQ(s.tissues[0].material.reclusterCondition, 2.0);
  // creep is a rate (1/s), so values above 1 are fine; the reclustering trigger is a key.
  const Scenario fast = parse(withLine(7, "    material: {plasticity: {creep: 240, recluster_condition: 1.5}}"));
  EXPECT_DOUBLE_EQ(fast.tissues[0].material.creep, 240.0);
  EXPECT_DOUBLE_EQ(fast.tissues[0].material.reclusterCondition, 1.5);
  const auto trigger = errorsOf(withLine(7, "    material: {plasticity: {creep: 1, recluster_condition: 1}}"));
  ASSERT_EQ(trigger.size(), 1u);
  EXPECT_NE(trigger[0].find("recluster_condition"), std::string::npos) << trigger[0];
}

TEST(Scenario, OldMaterialKeysAreRefusedNamingThePhysicalOnes) {
  const std::pair<const char*, const char*> cases[] = {{"edge_stiffness: 2", "youngs_modulus_kpa"},
                                                        {"stiffness: 0.5", "youngs_modulus_kpa"},
                                                        {"damping: 0.1", "viscosity_pa_s"},
                                                        {"density: 1.1e-3", "density_kg_m3"}};
  for (const auto& [line, instead] : cases) {
    const auto errors = errorsOf(withLine(7, std::string("    material: {") + line + "}"));
    ASSERT_EQ(errors.size(), 1u) << line;
    EXPECT_NE(errors[0].find("is no longer a material key"), std::string::npos) << errors[0];
    EXPECT_NE(errors[0].find(instead), std::string::npos) << errors[0];
  }
}

TEST(Scenario, MaterialsInPhysicalUnitsAndPresets) {
  const Scenario s = parse(withLine(7, "    material: {preset: fat, density_kg_m3: 950, viscosity_pa_s: 3, "
                                       "prestrain: [0.1, 0.2, 0]}"));
  const incise::engine::Material& m = s.tissues[0].material;
  EXPECT_DOUBLE_EQ(m.youngsModulus, 3e3); // the fat preset's 3 kPa, in Pa
  EXPECT_DOUBLE_EQ(m.density, 950e-6);    // kg/m^3 to g/mm^3
  EXPECT_DOUBLE_EQ(m.viscosity, 3.0);
  EXPECT_EQ(m.prestrain, Eigen::Vector3d(0.1, 0.2, 0.0));
  EXPECT_EQ(m.name, "core");
  const Scenario named = parse(withLine(7, "    material: skin"));
  EXPECT_DOUBLE_EQ(named.tissues[0].material.youngsModulus, 100e3);
  EXPECT_NE(errorsOf(withLine(7, "    material: {preset: bone}"))[0].find("must be one of soft, skin"),
            std::string::npos);
}

TEST(Scenario, RenderAndReport) {
  const Scenario s = parse(withExtra("render:\n  fps: 25\n  camera: {orbit: {center: [0, 0, 0], radius: 80}}\n"
                                     "report: {html: false}\n"));
  ASSERT_TRUE(s.hasRender());
  EXPECT_EQ(s.render->everySteps, 4); // dt 0.01: a frame every 4 steps is 25 fps
  EXPECT_EQ(s.render->camera.kind, CameraDef::Kind::Orbit);
  EXPECT_DOUBLE_EQ(s.render->camera.radiusMm, 80.0);
  EXPECT_EQ(s.render->lights.size(), 1u);
  EXPECT_FALSE(s.report.html);
  EXPECT_EQ(errorsOf(withExtra("render: {width: 0}\n"))[0], "pad.yaml:22:17: render.width must be in [1, 16384], got 0");
  const Scenario w = parse(withExtra("report: {key_frames: true}\n"));
  ASSERT_EQ(w.warnings.size(), 1u);
  EXPECT_EQ(w.warnings[0], "pad.yaml:22:22: report.key_frames needs a render section; the report will have no key "
                           "frames");
}

TEST(Scenario, Warnings) {
  const Scenario s = parse(withLine(17, "        - {t: 0, tip: [0, 0, 30], direction: [0, 0, -1], normal: [0, 1, 0.5]}"));
  ASSERT_EQ(s.warnings.size(), 1u);
  EXPECT_EQ(s.warnings[0].rfind("pad.yaml:17:66: instruments[0].trajectory.keyframes[0].normal is 63.4349 degrees "
                                "from direction, not 90",
                                0),
            0u)
      << s.warnings[0];
  const Scenario late = parse(withLine(18, "        - {t: 3, tip: [0, 0, 10]}"));
  ASSERT_EQ(late.warnings.size(), 1u);
  EXPECT_EQ(late.warnings[0], "pad.yaml:18:11: instruments[0].trajectory ends at 3 s, after the simulation's 1 s; "
                              "the rest is not run (raise simulation.duration)");
  const Scenario odd = parse(withLine(12, "  duration: 1.004"));
  EXPECT_EQ(odd.simulation.steps, 100);
  ASSERT_EQ(odd.warnings.size(), 1u);
  EXPECT_EQ(odd.warnings[0], "pad.yaml:12:13: simulation.duration 1.004 s is not a whole number of steps of dt; "
                             "running 100 steps (1 s)");
}

TEST(Scenario, Overrides) {
  const Scenario s = parse(kBase, {"simulation.dt=0.02", "cut.mode=snap", "tissues[0].material.youngs_modulus_kpa=80",
                                   "simulation.gravity=[0, 0, 0]", "render.width=320"});
  EXPECT_DOUBLE_EQ(s.simulation.dt, 0.02);
  EXPECT_EQ(s.simulation.steps, 50);
  EXPECT_EQ(s.cut.mode, CutDef::Mode::Snap);
  EXPECT_FALSE(s.cut.followTissue);
  EXPECT_TRUE(parse(kBase, {"cut.follow_tissue=true"}).cut.followTissue);
  EXPECT_DOUBLE_EQ(s.tissues[0].material.youngsModulus, 80e3);
  EXPECT_EQ(s.simulation.gravity, Eigen::Vector3d::Zero());
  ASSERT_TRUE(s.hasRender());
  EXPECT_EQ(s.render->width, 320);
  // A null value removes the key.
  const Scenario t = parse(withExtra("render: {width: 100}\n"), {"render=~", "target=null"});
  EXPECT_FALSE(t.hasRender());
  EXPECT_FALSE(t.target);
  // Appending to a list.
  const Scenario u = parse(kBase, {"tissues[2].name=extra", "tissues[2].range=[1200, 1300]"});
  ASSERT_EQ(u.tissues.size(), 3u);
  EXPECT_EQ(u.tissues[2].name, "extra");
}

TEST(Scenario, OverrideErrorsNameTheOverride) {
  EXPECT_EQ(errorsOf(kBase, {"tissues[0].material.poisson_ratio=0.7"})[0],
            "--set tissues[0].material.poisson_ratio=0.7: tissues[0].material.poisson_ratio must be in [0, 0.49], "
            "got 0.7");
  EXPECT_EQ(errorsOf(kBase, {"simulation.spcing_mm=2"})[0],
            "--set simulation.spcing_mm=2: simulation.spcing_mm is not a known key; did you mean spacing_mm?");
  EXPECT_EQ(errorsOf(kBase, {"tissues[5].iso=3"})[0],
            "--set tissues[5].iso=3: index 5 is out of range; the list has 2 items");
  EXPECT_EQ(errorsOf(kBase, {"tissues[99999999999999999999999].name=x"})[0],
            "--set tissues[99999999999999999999999].name=x: index 99999999999999999999999 is out of range; the "
            "list has 2 items");
  EXPECT_EQ(errorsOf(kBase, {"simulation.dt"})[0],
            "--set simulation.dt: expected KEY=VALUE with KEY a dotted path such as simulation.dt or "
            "tissues[0].material.youngs_modulus_kpa");
  EXPECT_EQ(errorsOf(kBase, {"name.x=1"})[0], "--set name.x=1: name is not a map (it is 'base')");
  EXPECT_EQ(errorsOf(kBase, {"simulation.dt=[1"})[0].rfind("--set simulation.dt=[1: the value is not valid YAML", 0),
            0u);
  EXPECT_EQ(errorsOf(kBase, {"cut.follow_tissue=maybe"})[0].rfind("--set cut.follow_tissue=maybe: cut.follow_tissue", 0),
            0u);
  // File errors and override errors come together.
  const auto both = errorsOf(withLine(11, "  dt: 0.5"), {"cut.mode=x"});
  ASSERT_EQ(both.size(), 2u);
  EXPECT_EQ(both[1], "--set cut.mode=x: cut.mode must be one of split, snap, got 'x'");
}

TEST(Scenario, TargetInsideVolume) {
  const Scenario s = parse(kBase);
  incise::volumes::WorldBox box{{-24, -24, -24}, {24, 24, 24}};
  EXPECT_NO_THROW(checkTargetInside(s, box));
  incise::volumes::WorldBox small{{-24, -24, -24}, {4, 24, 24}};
  try {
    checkTargetInside(s, small);
    FAIL() << "expected an InputError";
  } catch (const incise::InputError& e) {
    EXPECT_EQ(std::string(e.what()), "pad.yaml:20:22: target.path[1] (5, 0, 20) mm lies outside the volume's bounds "
                                     "(-24, -24, -24) - (4, 24, 24) mm; move the point or use a larger volume");
  }
  incise::volumes::WorldBox shallow{{-24, -24, 19}, {24, 24, 24}};
  EXPECT_THROW(checkTargetInside(s, shallow), incise::InputError); // bottoms at z = 18
}

TEST(Scenario, PrestrainAlongTheSurfaceIsReadAndBounded) {
  const Scenario s = parse(withLine(7, "    material: {youngs_modulus_kpa: 50, prestrain_along_surface: 0.1}"));
  EXPECT_DOUBLE_EQ(s.tissues[0].material.prestrainAlongSurface, 0.1);
  const auto errors = errorsOf(withLine(7, "    material: {prestrain: 0.3, prestrain_along_surface: 0.25}"));
  ASSERT_EQ(errors.size(), 1u);
  EXPECT_NE(errors[0].find("tissues[0].material.prestrain_along_surface plus the largest prestrain must stay below "
                           "0.5, got 0.25 + 0.3; lower one of them"),
            std::string::npos)
      << errors[0];
}

TEST(Scenario, APathAlongTheDepthDirectionIsRefused) {
  // Depth is measured along depth_direction: a segment that runs down it has no depth.
  EXPECT_EQ(errorsOf(withLine(20, "  path: [[0, 0, 20], [0.1, 0, 15]]"))[0],
            "pad.yaml:20:22: target.path[1]: the segment from the previous point runs within 10 degrees of "
            "target.depth_direction; depth along it is not defined there, so give a depth_direction across the "
            "path");
  EXPECT_TRUE(errorsOf(withLine(20, "  path: [[0, 0, 20], [5, 0, 17]]")).empty()); // 31 degrees down
}

TEST(Scenario, CropBoxMustHoldTarget) {
  EXPECT_EQ(errorsOf(withLine(3, "  source: phantom:sphere\n  crop: [-10, -10, -10, 3, 10, 30]"))[0],
            "pad.yaml:21:22: target.path[1] lies outside volume.crop (pad.yaml:4:9); enlarge the crop box or move "
            "the point");
  EXPECT_EQ(errorsOf(withLine(3, "  source: phantom:sphere\n  crop: [0, 0, 0, 0, 1, 1]"))[0],
            "pad.yaml:4:9: volume.crop must be [x0, y0, z0, x1, y1, z1] with x0 < x1, y0 < y1, z0 < z1, got [0, 0, "
            "0, 0, 1, 1]");
}

TEST(Scenario, AutoCropCoversReachAndTarget) {
  const Scenario s = parse(kBase);
  const auto crop = cropRegion(s);
  ASSERT_TRUE(crop);
  // Blade x = 0 (+-0.25 sweep step), target x up to 5; z from the target bottom 18 and the tip
  // at 10 to the heel at 50; 10 mm margin.
  EXPECT_NEAR(crop->min.x(), -10.25, 1e-9);
  EXPECT_NEAR(crop->max.x(), 15.0, 1e-9);
  EXPECT_NEAR(crop->min.z(), 10 - 0.25 - 10, 1e-9);
  EXPECT_NEAR(crop->max.z(), 50 + 0.25 + 10, 1e-9);
  EXPECT_FALSE(cropRegion(parse(kBase, {"volume.crop=none"})));
}

TEST(Scenario, TissueRangesKeepOrder) {
  const Scenario s = parse(kBase);
  const auto ranges = tissueRanges(s);
  ASSERT_EQ(ranges.size(), 2u);
  EXPECT_EQ(ranges[1].name, "ball");
  EXPECT_FLOAT_EQ(ranges[1].minValue, 500.0f);
  EXPECT_GT(ranges[1].maxValue, 1e30f);
  EXPECT_FLOAT_EQ(ranges[0].maxValue, 1000.0f);
}

TEST(Scenario, ParseFileResolvesRelativeSource) {
  const fs::path dir = fs::path(INCISE_TEST_TMP) / "scenario_test";
  fs::create_directories(dir / "data");
  { std::ofstream(dir / "data" / "vol.nii") << "x"; }
  std::string yaml = withLine(3, "  source: data/vol.nii");
  { std::ofstream(dir / "s.yaml") << yaml; }
  const Scenario s = parseScenarioFile((dir / "s.yaml").string());
  EXPECT_EQ(fs::path(s.volume.source), fs::absolute(dir / "data" / "vol.nii").lexically_normal());
  EXPECT_EQ(s.volume.sourceAsWritten, "data/vol.nii");
  EXPECT_THROW(parseScenarioFile((dir / "missing.yaml").string()), incise::InputError);
}

TEST(Scenario, CurvedBladeFollowsItsArc) {
  const Scenario s = parseScenarioFile(builtinScenarioDir() + "/curved.yaml");
  const Trajectory& tr = s.instruments[0].trajectory;
  double worst = 0.0, lowest = 1e9, worstNormal = 0.0;
  for (double t = 1.0; t <= 5.4; t += 0.01) {
    const BladePose p = tr.poseAt(t);
    const Eigen::Vector2d radial(p.tip.x(), p.tip.y() + 20.0);
    worst = std::max(worst, std::abs(radial.norm() - 28.0));
    lowest = std::min(lowest, p.tip.z());
    // The blade plane holds the arc's tangent: its normal is close to radial.
    worstNormal = std::max(worstNormal, 1.0 - std::abs(p.normal.head<2>().dot(radial.normalized())));
  }
  EXPECT_LT(worst, 0.25);         // mm, well inside the 1 mm tolerance
  EXPECT_GE(lowest, -4.0 - 1e-9); // never deeper than planned
  EXPECT_LT(worstNormal, 1e-2);
}

TEST(Scenario, AnAliasBombIsRefusedBeforeItExpands) {
  // Ten levels of nine aliases: a few hundred bytes that stand for 9^10 values.
  std::string yaml = "a0: &a0 [x, x, x, x, x, x, x, x, x]\n";
  for (int i = 1; i <= 10; ++i) {
    yaml += "a" + std::to_string(i) + ": &a" + std::to_string(i) + " [";
    for (int k = 0; k < 9; ++k) yaml += std::string(k ? ", " : "") + "*a" + std::to_string(i - 1);
    yaml += "]\n";
  }
  const auto errors = errorsOf(yaml + "name: *a10\n");
  ASSERT_EQ(errors.size(), 1u);
  EXPECT_NE(errors[0].find("holds more than 500000 values once its aliases (*name) are expanded"), std::string::npos)
      << errors[0];
  std::string deep = "name: ";
  for (int i = 0; i < 100; ++i) deep += "[";
  deep += std::string(100, ']') + "\n";
  EXPECT_NE(errorsOf(deep)[0].find("nests deeper than 64 levels"), std::string::npos);
}

TEST(Scenario, ManyUnknownKeysAreReportedQuicklyAndBriefly) {
  // 100 000 unknown keys: each is looked up once (not against every other), and the message
  // gives the first 20 and a count.
  std::string yaml = kBase;
  for (int i = 0; i < 100000; ++i) yaml += "unknown_key_" + std::to_string(i) + ": 1\n";
  const auto errors = errorsOf(yaml);
  ASSERT_EQ(errors.size(), 21u);
  EXPECT_EQ(errors[0].rfind("pad.yaml:", 0), 0u);
  EXPECT_NE(errors[0].find("unknown_key_0 is not a known key"), std::string::npos);
  EXPECT_EQ(errors[20], "... and 99980 more problems like these");
}

TEST(Scenario, ContactBodiesAndRetractors) {
  // A scalpel whose blade also pushes, and a retractor, which only pushes.
  const std::string extra = R"(  - name: r
    type: retractor
    contact: {body: [[-10, -5], [0, 5]], thickness_mm: 1, friction: 0.2}
    trajectory:
      keyframes:
        - {t: 0, tip: [0, 5, 30], direction: [0, 0, -1], normal: [0, 1, 0]}
)";
  const Scenario s = parse(withLine(19, extra + "target:"), {"instruments[0].contact.body=[[-20, 0], [0, 6]]"});
  ASSERT_EQ(s.instruments.size(), 2u);
  ASSERT_TRUE(s.instruments[0].contact.has_value());
  EXPECT_EQ(s.instruments[0].type, "scalpel");
  EXPECT_EQ(s.instruments[0].contact->hi, Eigen::Vector2d(0, 6));
  EXPECT_DOUBLE_EQ(s.instruments[0].contact->thicknessMm, 0.5); // the default
  EXPECT_EQ(s.instruments[1].type, "retractor");
  EXPECT_DOUBLE_EQ(s.instruments[1].contact->friction, 0.2);
  EXPECT_EQ(s.instruments[1].contact->lo, Eigen::Vector2d(-10, -5));
  EXPECT_FALSE(parse(kBase).instruments[0].contact.has_value());
  // Errors name the field and the fix.
  EXPECT_EQ(errorsOf(withLine(14, "  - name: s\n    type: retractor"))[0],
            "pad.yaml:14:5: instruments[0] is a retractor, which only pushes: give contact: {body: [[a_low, b_low], "
            "[a_high, b_high]], thickness_mm: 1}");
  EXPECT_EQ(errorsOf(withLine(14, "  - name: s\n    contact: {body: [[0, 0], [-1, 2]]}"))[0],
            "pad.yaml:15:21: instruments[0].contact.body: the high corner must be above the low one on both axes, "
            "got [0, 0] and [-1, 2]");
  EXPECT_EQ(errorsOf(withLine(14, "  - name: s\n    contact: {body: [[0, 0], [1, 2]], thickness_mm: 0}"))[0],
            "pad.yaml:15:53: instruments[0].contact.thickness_mm must be > 0, got 0");
  EXPECT_EQ(errorsOf(withLine(14, "  - name: s\n    contact: {body: [[0, 0]]}"))[0],
            "pad.yaml:15:21: instruments[0].contact.body: expected [[a_low, b_low], [a_high, b_high]], got 1 items");
  const auto misspelt = errorsOf(withLine(14, "  - name: s\n    contact: {body: [[0, 0], [1, 2]], friciton: 0.1}"));
  ASSERT_FALSE(misspelt.empty());
  EXPECT_NE(misspelt[0].find("did you mean friction?"), std::string::npos) << misspelt[0];
}

TEST(Scenario, ForcepsGraspAndTheirErrors) {
  const std::string extra = R"(  - name: f
    type: forceps
    grasp: {jaws: [[-3, -2], [0, 2]], depth_mm: 3, close_s: 0.5, open_s: 1.5}
    trajectory:
      keyframes:
        - {t: 0, tip: [0, 5, 30], direction: [0, 0, -1], normal: [0, 1, 0]}
)";
  const Scenario s = parse(withLine(19, extra + "target:"));
  ASSERT_EQ(s.instruments.size(), 2u);
  const Instrument& f = s.instruments[1];
  EXPECT_EQ(f.type, "forceps");
  EXPECT_FALSE(f.cuts());
  EXPECT_FALSE(f.contact.has_value());
  ASSERT_TRUE(f.grasp.has_value());
  EXPECT_EQ(f.grasp->lo, Eigen::Vector2d(-3, -2));
  EXPECT_EQ(f.grasp->hi, Eigen::Vector2d(0, 2));
  EXPECT_DOUBLE_EQ(f.grasp->depthMm, 3);
  EXPECT_DOUBLE_EQ(f.grasp->closeS, 0.5);
  EXPECT_DOUBLE_EQ(*f.grasp->openS, 1.5);
  EXPECT_TRUE(s.instruments[0].cuts());
  // Errors name the field and the fix.
  EXPECT_EQ(errorsOf(withLine(14, "  - name: s\n    type: forceps"))[0],
            "pad.yaml:14:5: instruments[0] is forceps, which grasp: give grasp: {jaws: [[a_low, b_low], [a_high, "
            "b_high]], depth_mm: 2, close_s: 1}");
  EXPECT_EQ(errorsOf(withLine(14, "  - name: s\n    grasp: {close_s: 1}"))[0],
            "pad.yaml:15:12: instruments[0].grasp is for forceps; set instruments[0].type: forceps or remove it");
  EXPECT_EQ(errorsOf(withLine(14, "  - name: s\n    type: forceps\n    grasp: {close_s: 1, open_s: 1}"))[0],
            "pad.yaml:16:33: instruments[0].grasp.open_s (1) must be after close_s (1)");
  EXPECT_EQ(errorsOf(withLine(14, "  - name: s\n    type: forceps\n    grasp: {depth_mm: 2}"))[0],
            "pad.yaml:16:12: instruments[0].grasp.close_s is missing; give close_s: the time in s at which the jaws "
            "close");
  EXPECT_EQ(errorsOf(withLine(14, "  - name: s\n    type: forceps\n    grasp: {close_s: 1, jaws: [[0, 0], [0, 1]]}"))[0],
            "pad.yaml:16:31: instruments[0].grasp.jaws: the high corner must be above the low one on both axes, "
            "got [0, 0] and [0, 1]");
}
