// The incise command line end to end: bad input is refused with exit code 2, a message that
// names the file or field, and nothing left behind; output directories are never half
// written; the built-in default scenario validates and runs.
#include <algorithm>
#include <cmath>
#include <signal.h>
#include <unistd.h>

#include <gtest/gtest.h>

#include <cstdint>
#include <vector>

#include "../volumes/volume_test_files.h"
#include "app_test_util.h"

using namespace incise::apptest;

namespace {

#define EXPECT_CONTAINS(haystack, needle) \
  EXPECT_NE(std::string(haystack).find(needle), std::string::npos) << "in: " << (haystack)

/// Checks the shape every refused command shares: exit code 2 and an "error: " line.
void expectRefused(const CommandResult& r) {
  EXPECT_EQ(r.exitCode, 2) << "stdout: " << r.out << "\nstderr: " << r.err;
  EXPECT_EQ(r.err.rfind("error: ", 0), 0u) << r.err;
}

/// Checks that a failed command left nothing in @p dir but the files in @p keep.
void expectOnly(const fs::path& dir, const std::vector<std::string>& keep) {
  std::vector<std::string> found;
  for (const auto& e : fs::directory_iterator(dir))
    found.push_back(e.path().filename().string());
  std::sort(found.begin(), found.end());
  std::vector<std::string> want = keep;
  std::sort(want.begin(), want.end());
  EXPECT_EQ(found, want);
  EXPECT_TRUE(leftovers(dir).empty());
}

} // namespace

// ---- incise mesh ---------------------------------------------------------------------------

TEST(MeshCommand, MissingFileIsRefusedAndNamed) {
  const fs::path dir = testDir();
  const fs::path missing = dir / "missing.nii";
  const auto r = runIncise("mesh " + shellQuote(missing.string()) + " --iso 0 --out " +
                               shellQuote((dir / "m.vtp").string()),
                           dir);
  expectRefused(r);
  EXPECT_CONTAINS(r.err, missing.string());
  expectOnly(dir, {});
}

TEST(MeshCommand, UnknownVolumeExtensionIsRefused) {
  const fs::path dir = testDir();
  writeText(dir / "volume.xyz", "not a volume");
  const auto r = runIncise("mesh " + shellQuote((dir / "volume.xyz").string()) +
                               " --iso 0 --out " + shellQuote((dir / "m.vtp").string()),
                           dir);
  expectRefused(r);
  EXPECT_CONTAINS(r.err, "volume.xyz");
  EXPECT_CONTAINS(r.err, ".nii"); // the known formats are listed
  expectOnly(dir, {"volume.xyz"});
}

TEST(MeshCommand, UnknownMeshExtensionIsRefused) {
  const fs::path dir = testDir();
  const auto r = runIncise("mesh 'phantom:sphere?radius=4&spacing=2' --iso 500 --out " +
                               shellQuote((dir / "m.stl").string()),
                           dir);
  expectRefused(r);
  EXPECT_CONTAINS(r.err, "m.stl");
  EXPECT_CONTAINS(r.err, ".vtp");
  expectOnly(dir, {});
}

TEST(MeshCommand, IsoOutsideTheDataRangeGivesTheRange) {
  const fs::path dir = testDir();
  // The sphere phantom holds exactly 0 (outside) to 1000 (inside).
  const auto r = runIncise("mesh 'phantom:sphere?radius=4&spacing=2' --iso 5000 --out " +
                               shellQuote((dir / "m.vtp").string()) + " --stats " +
                               shellQuote((dir / "s.json").string()),
                           dir);
  expectRefused(r);
  EXPECT_CONTAINS(r.err, "phantom:sphere?radius=4&spacing=2");
  EXPECT_CONTAINS(r.err, "iso value 5000");
  EXPECT_CONTAINS(r.err, "0 to 1000");
  expectOnly(dir, {});
}

TEST(MeshCommand, AMirroredVolumeMeshesOutward) {
  // The same ball written twice as NRRD, once with a mirroring x direction (det < 0): both
  // must enclose the same positive volume and pass the orientation check.
  const fs::path dir = testDir();
  const int n = 16;
  std::string voxels;
  for (int z = 0; z < n; ++z)
    for (int y = 0; y < n; ++y)
      for (int x = 0; x < n; ++x) {
        const double r = std::sqrt((x - 7.5) * (x - 7.5) + (y - 7.5) * (y - 7.5) + (z - 7.5) * (z - 7.5));
        const float v = float(std::clamp((5.0 - r) * 500.0 + 500.0, 0.0, 1000.0));
        voxels.append(reinterpret_cast<const char*>(&v), sizeof v);
      }
  std::vector<double> volumes;
  for (const std::string dirs : {"(1,0,0) (0,1,0) (0,0,1)", "(-1,0,0) (0,1,0) (0,0,1)"}) {
    const fs::path nrrd = dir / (dirs[1] == '-' ? "mirrored.nrrd" : "plain.nrrd");
    writeText(nrrd, "NRRD0004\ntype: float\ndimension: 3\nspace: left-posterior-superior\nsizes: 16 16 16\n"
                    "space directions: " + dirs + "\nendian: little\nencoding: raw\nspace origin: (0,0,0)\n\n" + voxels);
    const fs::path stats = dir / (nrrd.stem().string() + ".json");
    const auto r = runIncise("mesh " + shellQuote(nrrd.string()) + " --iso 500 --out " +
                                 shellQuote((dir / (nrrd.stem().string() + ".vtp")).string()) + " --stats " + shellQuote(stats.string()),
                             dir);
    ASSERT_EQ(r.exitCode, 0) << r.err;
    const nlohmann::json j = readJson(stats);
    EXPECT_TRUE(j["valid"].get<bool>()) << nrrd;
    volumes.push_back(j["volume_mm3"].get<double>());
  }
  EXPECT_GT(volumes[0], 400.0);
  EXPECT_NEAR(volumes[1], volumes[0], 1e-6 * volumes[0]);
}

TEST(MeshCommand, MalformedRoiIsRefused) {
  const fs::path dir = testDir();
  for (const std::string roi : {"1,2,3", "0,0,0,1,1,x", "0,0,0,0,5,5"}) {
    const auto r = runIncise("mesh 'phantom:sphere?radius=4&spacing=2' --iso 500 --roi " +
                                 shellQuote(roi) + " --out " + shellQuote((dir / "m.vtp").string()),
                             dir);
    expectRefused(r);
    EXPECT_CONTAINS(r.err, "--roi");
  }
  expectOnly(dir, {});
}

TEST(MeshCommand, ZeroSpacingIsRefused) {
  const fs::path dir = testDir();
  const auto r = runIncise("mesh 'phantom:sphere?radius=4&spacing=2' --iso 500 --spacing 0 --out " +
                               shellQuote((dir / "m.vtp").string()),
                           dir);
  expectRefused(r);
  EXPECT_CONTAINS(r.err, "--spacing");
  expectOnly(dir, {});
}

TEST(MeshCommand, SmallPhantomMeshesAndWritesItsFiles) {
  // The positive case the refusals above are measured against.
  const fs::path dir = testDir();
  const auto r = runIncise("mesh 'phantom:sphere?radius=4&spacing=2' --iso 500 --out " +
                               shellQuote((dir / "m.vtp").string()) + " --stats " +
                               shellQuote((dir / "s.json").string()),
                           dir);
  ASSERT_EQ(r.exitCode, 0) << r.err;
  EXPECT_TRUE(fs::is_regular_file(dir / "m.vtp"));
  const auto stats = readJson(dir / "s.json");
  EXPECT_GT(stats["cells"].get<int>(), 0);
  EXPECT_TRUE(stats["valid"].get<bool>());
  EXPECT_TRUE(stats["closed"].get<bool>());
  expectOnly(dir, {"m.vtp", "s.json"});
}

TEST(MeshCommand, UnwritableStatsLeavesNoMeshBehind) {
  // The mesh and the statistics are one result: when the statistics cannot be written the
  // command fails, and the mesh it wrote first must not stay behind as if it had succeeded.
  const fs::path dir = testDir();
  const auto r = runIncise("mesh 'phantom:sphere?radius=4&spacing=2' --iso 500 --out " +
                               shellQuote((dir / "m.vtp").string()) + " --stats " +
                               shellQuote((dir / "no-such-dir" / "s.json").string()),
                           dir);
  expectRefused(r);
  EXPECT_CONTAINS(r.err, "s.json");
  expectOnly(dir, {});
}

// ---- incise inspect ------------------------------------------------------------------------

TEST(InspectCommand, TruncatedNiftiIsRefused) {
  const fs::path dir = testDir();
  using namespace incise::volumes::testing;
  NiftiHeader h;
  h.dim = {3, 10, 10, 10, 1, 1, 1, 1}; // 1000 int16 voxels: 2000 bytes promised
  Bytes b = niftiHeaderBytes(h);
  b.resize(b.size() + 100, 0); // only 100 present
  const fs::path file = dir / "short.nii";
  writeFile(file.string(), b);
  const auto r = runIncise("inspect " + shellQuote(file.string()), dir);
  expectRefused(r);
  EXPECT_CONTAINS(r.err, "short.nii");
  EXPECT_CONTAINS(r.err, "truncated");
  EXPECT_TRUE(r.out.empty()) << r.out;
}

TEST(InspectCommand, CompleteNiftiIsDescribed) {
  const fs::path dir = testDir();
  using namespace incise::volumes::testing;
  NiftiHeader h;
  h.dim = {3, 4, 3, 2, 1, 1, 1, 1};
  Bytes b = niftiHeaderBytes(h);
  for (int i = 0; i < 24; ++i)
    put<std::int16_t>(b, std::int16_t(i * 10), false);
  writeFile((dir / "ok.nii").string(), b);
  const auto r = runIncise("inspect --json " + shellQuote((dir / "ok.nii").string()), dir);
  ASSERT_EQ(r.exitCode, 0) << r.err;
  const auto j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j["format"], "nifti");
  EXPECT_EQ(j["dims"], nlohmann::json({4, 3, 2}));
  EXPECT_EQ(j["stats"]["max"].get<double>(), 230.0); // voxel 23 holds 230
}

// ---- incise validate -----------------------------------------------------------------------

namespace {

const char* kSmallScenario = R"(name: small
volume:
  source: "phantom:slab?x=20&y=20&z=10&spacing=2"
tissues:
  - name: tissue
    iso: 500
    material: {youngs_modulus_kpa: 30}
simulation:
  spacing_mm: 2
  dt: 0.1
  steps: 2
instruments:
  - trajectory:
      keyframes:
        - {t: 0, tip: [0, 0, 8], direction: [0, 0, -1], normal: [0, 1, 0]}
        - {t: 0.2, tip: [0, 0, 3]}
)";

/// kSmallScenario with 1-based line @p line replaced by @p text.
std::string smallWithLine(int line, const std::string& text) {
  std::istringstream in(kSmallScenario);
  std::string out, l;
  for (int i = 1; std::getline(in, l); ++i)
    out += (i == line ? text : l) + "\n";
  return out;
}

} // namespace

TEST(ValidateCommand, SmallScenarioIsValid) {
  const fs::path dir = testDir();
  writeText(dir / "small.yaml", kSmallScenario);
  const auto r = runIncise("validate " + shellQuote((dir / "small.yaml").string()), dir);
  EXPECT_EQ(r.exitCode, 0) << r.err;
  EXPECT_CONTAINS(r.out, "small.yaml: valid");
}

TEST(ValidateCommand, MalformedYamlGivesFileAndPosition) {
  const fs::path dir = testDir();
  writeText(dir / "bad.yaml", "name: x\nvolume:\n  source: a\n bad: 1\n");
  const auto r = runIncise("validate " + shellQuote((dir / "bad.yaml").string()), dir);
  expectRefused(r);
  EXPECT_CONTAINS(r.err, "bad.yaml:4:2: invalid YAML");
}

TEST(ValidateCommand, UnknownKeySuggestsTheNearest) {
  const fs::path dir = testDir();
  writeText(dir / "typo.yaml", smallWithLine(9, "  spcing_mm: 2"));
  const auto r = runIncise("validate " + shellQuote((dir / "typo.yaml").string()), dir);
  expectRefused(r);
  EXPECT_CONTAINS(r.err, "typo.yaml:9:3: simulation.spcing_mm is not a known key; did you mean spacing_mm?");
}

TEST(ValidateCommand, OutOfRangeValueGivesFileLineAndColumn) {
  const fs::path dir = testDir();
  writeText(dir / "range.yaml", smallWithLine(7, "    material: {poisson_ratio: 0.7}"));
  const auto r = runIncise("validate " + shellQuote((dir / "range.yaml").string()), dir);
  expectRefused(r);
  EXPECT_CONTAINS(r.err, "range.yaml:7:31: tissues[0].material.poisson_ratio must be in [0, 0.49], got 0.7");
}

TEST(ValidateCommand, BadOverrideIsNamed) {
  const fs::path dir = testDir();
  writeText(dir / "small.yaml", kSmallScenario);
  const auto r = runIncise("validate " + shellQuote((dir / "small.yaml").string()) +
                               " --set simulation.dt=5",
                           dir);
  expectRefused(r);
  EXPECT_CONTAINS(r.err, "simulation.dt");
  EXPECT_CONTAINS(r.err, "got 5");
}

// ---- incise run: refusals --------------------------------------------------------------------

namespace {

/// Runs @p scenario into dir/out and checks the refusal: exit 2, @p expected in the message,
/// no output directory and nothing unfinished in dir.
void expectRunRefused(const fs::path& dir, const std::string& scenario, const std::string& expected,
                      const std::string& extra = "") {
  writeText(dir / "s.yaml", scenario);
  const auto r = runIncise("run " + shellQuote((dir / "s.yaml").string()) + " --out " +
                               shellQuote((dir / "out").string()) + " " + extra,
                           dir);
  expectRefused(r);
  EXPECT_CONTAINS(r.err, expected);
  EXPECT_FALSE(fs::exists(dir / "out"));
  expectOnly(dir, {"s.yaml"});
}

} // namespace

TEST(RunCommand, KeyframesOutOfOrderAreRefused) {
  const fs::path dir = testDir();
  expectRunRefused(dir, smallWithLine(16, "        - {t: 0, tip: [0, 0, 3]}"),
                   "s.yaml:16:15: instruments[0].trajectory.keyframes[1].t must be greater than the "
                   "previous keyframe's t (0), got 0");
}

TEST(RunCommand, ZeroBladeLengthIsRefused) {
  const fs::path dir = testDir();
  expectRunRefused(dir, smallWithLine(13, "  - blade: {length_mm: 0}\n    trajectory:"),
                   "s.yaml:13:24: instruments[0].blade.length_mm must be > 0, got 0");
}

TEST(RunCommand, TargetOutsideTheVolumeIsRefused) {
  // The slab's volume spans x -18..18 mm (10 mm plus a 4-sample ramp margin): x = 60 is outside.
  const fs::path dir = testDir();
  expectRunRefused(dir, std::string(kSmallScenario) + "target: {path: [[0, 0, 5], [60, 0, 5]], depth_mm: 2}\n",
                   "target.path[1]");
}

TEST(RunCommand, ExistingOutputIsRefusedWithoutForceAndAnEarlierRunReplacedWithIt) {
  const fs::path dir = testDir();
  writeText(dir / "s.yaml", kSmallScenario);
  const std::string cmd = "run " + shellQuote((dir / "s.yaml").string()) + " --out " +
                          shellQuote((dir / "out").string());
  const auto first = runIncise(cmd, dir);
  ASSERT_EQ(first.exitCode, 0) << first.err;
  EXPECT_TRUE(fs::is_regular_file(dir / "out" / ".incise-output"));
  const auto refused = runIncise(cmd, dir);
  expectRefused(refused);
  EXPECT_CONTAINS(refused.err, "already exists");
  EXPECT_CONTAINS(refused.err, "--force");

  fs::remove(dir / "out" / "report.html"); // a folder incise wrote, less a file, is still its own
  const auto forced = runIncise(cmd + " --force", dir);
  ASSERT_EQ(forced.exitCode, 0) << forced.err;
  EXPECT_TRUE(fs::is_regular_file(dir / "out" / "report.json"));
  EXPECT_TRUE(fs::is_regular_file(dir / "out" / "report.html"));
  expectOnly(dir, {"s.yaml", "out"});
}

TEST(RunCommand, ForceNeverDeletesAFileTheUserAddedToARun) {
  const fs::path dir = testDir();
  writeText(dir / "s.yaml", kSmallScenario);
  const std::string cmd = "run " + shellQuote((dir / "s.yaml").string()) + " --out " +
                          shellQuote((dir / "out").string());
  ASSERT_EQ(runIncise(cmd, dir).exitCode, 0);
  writeText(dir / "out" / "notes.txt", "the user's notes on this run");
  const auto r = runIncise(cmd + " --force", dir);
  expectRefused(r);
  EXPECT_CONTAINS(r.err, "notes.txt, which incise did not write");
  EXPECT_TRUE(fs::is_regular_file(dir / "out" / "notes.txt"));
  EXPECT_TRUE(fs::is_regular_file(dir / "out" / "report.json"));
  // A folder that only looks like a run (a report.json but no list of what incise wrote).
  writeText(dir / "fake" / "report.json", "{}");
  const auto fake = runIncise("run " + shellQuote((dir / "s.yaml").string()) + " --force --out " +
                                  shellQuote((dir / "fake").string()),
                              dir);
  expectRefused(fake);
  EXPECT_TRUE(fs::is_regular_file(dir / "fake" / "report.json"));
}

TEST(RunCommand, ForceNeverReplacesAFolderThatIsNotARun) {
  // --out . --force in a folder of the user's files must delete nothing.
  const fs::path dir = testDir();
  writeText(dir / "s.yaml", kSmallScenario);
  writeText(dir / "notes.txt", "the user's own file");
  const auto r = runIncise("run " + shellQuote((dir / "s.yaml").string()) + " --out . --force", dir, true);
  expectRefused(r);
  EXPECT_CONTAINS(r.err, "--force replaces only");
  EXPECT_TRUE(fs::is_regular_file(dir / "notes.txt"));
  expectOnly(dir, {"s.yaml", "notes.txt"});
}

TEST(RunCommand, TrailingSlashAndRelativeOutputWork) {
  const fs::path dir = testDir();
  writeText(dir / "s.yaml", kSmallScenario);
  const auto r = runIncise("run s.yaml --out runs/first/", dir, true);
  ASSERT_EQ(r.exitCode, 0) << r.err;
  EXPECT_TRUE(fs::is_regular_file(dir / "runs" / "first" / "report.json"));
  expectOnly(dir, {"s.yaml", "runs"});
}

TEST(RunCommand, FailedForcedRunKeepsTheOldOutput) {
  // --force replaces the old directory only with a finished run.
  const fs::path dir = testDir();
  writeText(dir / "s.yaml", kSmallScenario);
  ASSERT_EQ(runIncise("run " + shellQuote((dir / "s.yaml").string()) + " --out " + shellQuote((dir / "out").string()), dir)
                .exitCode,
            0);
  const std::string before = readText(dir / "out" / "report.json");
  writeText(dir / "bad.yaml", std::string(kSmallScenario) + "target: {path: [[0, 0, 5], [60, 0, 5]], depth_mm: 2}\n");
  const auto r = runIncise("run " + shellQuote((dir / "bad.yaml").string()) + " --force --out " +
                               shellQuote((dir / "out").string()),
                           dir);
  expectRefused(r);
  EXPECT_EQ(readText(dir / "out" / "report.json"), before);
  expectOnly(dir, {"s.yaml", "bad.yaml", "out"});
}

TEST(RunCommand, UnwritableOutputLocationIsRefused) {
  const fs::path dir = testDir();
  writeText(dir / "s.yaml", kSmallScenario);
  writeText(dir / "file", "a regular file, not a directory");
  const fs::path out = dir / "file" / "out";
  const auto r = runIncise("run " + shellQuote((dir / "s.yaml").string()) + " --out " +
                               shellQuote(out.string()),
                           dir);
  expectRefused(r);
  EXPECT_CONTAINS(r.err, out.string());
  EXPECT_TRUE(fs::is_regular_file(dir / "file"));
  expectOnly(dir, {"s.yaml", "file"});
}

TEST(RunCommand, FailedRunCreatesNoParentDirectories) {
  // A refused run leaves the file system as it found it, parents of --out included.
  const fs::path dir = testDir();
  writeText(dir / "s.yaml", std::string(kSmallScenario) + "target: {path: [[0, 0, 5], [60, 0, 5]], depth_mm: 2}\n");
  const auto r = runIncise("run " + shellQuote((dir / "s.yaml").string()) + " --out " +
                               shellQuote((dir / "a" / "b" / "out").string()),
                           dir);
  expectRefused(r);
  EXPECT_FALSE(fs::exists(dir / "a" / "b" / "out"));
  expectOnly(dir, {"s.yaml"});
}

TEST(RunCommand, MissingOutIsAUsageError) {
  const fs::path dir = testDir();
  writeText(dir / "s.yaml", kSmallScenario);
  const auto r = runIncise("run " + shellQuote((dir / "s.yaml").string()), dir);
  EXPECT_EQ(r.exitCode, 2);
  EXPECT_CONTAINS(r.err, "--out");
}

TEST(RunCommand, ThreadsOutOfRangeAreRefused) {
  const fs::path dir = testDir();
  writeText(dir / "s.yaml", kSmallScenario);
  for (const char* t : {"-1", "5000"}) {
    const auto r = runIncise("run " + shellQuote((dir / "s.yaml").string()) + " --threads " + t + " --out " +
                                 shellQuote((dir / "out").string()),
                             dir);
    EXPECT_EQ(r.exitCode, 2) << t;
    EXPECT_CONTAINS(r.err, "--threads");
    EXPECT_FALSE(fs::exists(dir / "out"));
  }
}

TEST(RunCommand, ASceneThatWillNotFitInMemoryIsRefusedBeforeMeshing) {
  const fs::path dir = testDir();
  // The default pad at 0.2 mm: about 1.5e7 cells, some 90 GiB.
  const auto r = runIncise("run --set simulation.spacing_mm=0.2 --set render=null --out " + shellQuote((dir / "out").string()), dir);
  EXPECT_EQ(r.exitCode, 2) << r.err;
  EXPECT_CONTAINS(r.err, "simulation.spacing_mm");
  EXPECT_CONTAINS(r.err, "GiB");
  EXPECT_FALSE(fs::exists(dir / "out"));
}

// ---- the built-in default scenario -----------------------------------------------------------

TEST(DefaultScenario, ValidatesWithoutArguments) {
  const fs::path dir = testDir();
  const auto r = runIncise("validate", dir);
  EXPECT_EQ(r.exitCode, 0) << r.err;
  EXPECT_CONTAINS(r.out, "default.yaml: valid");
  EXPECT_CONTAINS(r.out, "360 steps");
}

TEST(DefaultScenario, RunsWithoutAScenarioArgument) {
  const fs::path dir = testDir();
  const auto r = runIncise("run --out " + shellQuote((dir / "out").string()) +
                               " --set simulation.steps=3 --set simulation.spacing_mm=2 --set 'render=~'",
                           dir);
  ASSERT_EQ(r.exitCode, 0) << r.err;
  EXPECT_CONTAINS(r.out, "scenario default");
  const auto report = readJson(dir / "out" / "report.json");
  EXPECT_EQ(report["scenario"]["name"], "default");
  const std::string file = report["scenario"]["file"].get<std::string>();
  EXPECT_EQ(fs::path(file).filename(), "default.yaml") << file;
  EXPECT_EQ(report["timing"]["steps"], 3);
  EXPECT_NEAR(report["volume"]["cell_size_mm"].get<double>(), 2.0, 1e-9);
  EXPECT_TRUE(report["stability"].is_object()); // the default scenario has physics
  EXPECT_TRUE(fs::is_regular_file(dir / "out" / "report.html"));
  EXPECT_FALSE(fs::exists(dir / "out" / "frames"));
  expectOnly(dir, {"out"});
}

namespace {

/// A slab scene with physics that runs for many seconds unless stopped.
std::string longScenario() {
  std::string s = kSmallScenario;
  const std::string steps = "  steps: 2\n";
  // No gravity: nothing holds the slab, and a fall would reach the solver's speed limit
  // (implausible physics, exit 3) long before the signal.
  s.replace(s.find(steps), steps.size(),
            "  steps: 5000000\n  gravity: [0, 0, 0]\n  physics: {cluster_radius_mm: 4}\n");
  return s;
}

/// Starts incise with @p args in the background (CI set, output to files in @p dir).
pid_t startIncise(const std::vector<std::string>& args, const fs::path& dir) {
  const pid_t pid = ::fork();
  if (pid == 0) {
    ::setenv("CI", "1", 1);
    const std::string out = (dir / "bg.stdout").string(), err = (dir / "bg.stderr").string();
    std::freopen(out.c_str(), "w", stdout);
    std::freopen(err.c_str(), "w", stderr);
    std::vector<char*> argv{const_cast<char*>(INCISE_BIN)};
    for (const std::string& a : args)
      argv.push_back(const_cast<char*>(a.c_str()));
    argv.push_back(nullptr);
    ::execv(INCISE_BIN, argv.data());
    ::_exit(127);
  }
  return pid;
}

/// Waits until @p path exists (at most 60 s).
bool waitFor(const fs::path& path) {
  for (int i = 0; i < 6000; ++i) {
    if (fs::exists(path))
      return true;
    ::usleep(10000);
  }
  return false;
}

/// The staging folder of run @p pid for destination @p out.
fs::path stagingOf(const fs::path& out, pid_t pid) {
  return fs::path(out.string() + ".partial-" + std::to_string(pid));
}

int waitExit(pid_t pid) {
  int status = 0;
  ::waitpid(pid, &status, 0);
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

} // namespace

TEST(RunCommand, SigintFinishesTheStepAndPublishesAnIncompleteReport) {
  for (const int sig : {SIGINT, SIGTERM}) {
    const fs::path dir = testDir();
    writeText(dir / "s.yaml", longScenario());
    const fs::path out = dir / "out";
    const pid_t pid = startIncise({"run", (dir / "s.yaml").string(), "--out", out.string()}, dir);
    ASSERT_TRUE(waitFor(stagingOf(out, pid))) << "the run did not start";
    ::usleep(300000); // some steps
    ::kill(pid, sig);
    EXPECT_EQ(waitExit(pid), 128 + sig) << readText(dir / "bg.stderr");
    ASSERT_TRUE(fs::is_regular_file(out / "report.json")) << readText(dir / "bg.stderr");
    const nlohmann::json r = readJson(out / "report.json");
    EXPECT_FALSE(r["complete"].get<bool>());
    EXPECT_EQ(r["stopped_by"], sig == SIGINT ? "SIGINT" : "SIGTERM");
    EXPECT_LT(r["steps_done"].get<int>(), 5000000);
    EXPECT_EQ(r["steps_done"].get<std::size_t>(), r["timing"]["step_ms"].size());
    EXPECT_TRUE(fs::is_regular_file(out / "meshes" / "surface_final.vtp"));
    EXPECT_FALSE(fs::exists(stagingOf(out, pid)));
    EXPECT_FALSE(fs::exists(out.string() + ".lock"));
  }
}

TEST(RunCommand, ASecondRunIntoTheSameOutputIsRefusedWhileTheFirstRuns) {
  const fs::path dir = testDir();
  writeText(dir / "s.yaml", longScenario());
  writeText(dir / "short.yaml", kSmallScenario);
  const fs::path out = dir / "out";
  const pid_t pid = startIncise({"run", (dir / "s.yaml").string(), "--out", out.string()}, dir);
  ASSERT_TRUE(waitFor(stagingOf(out, pid)));
  const auto second = runIncise("run " + shellQuote((dir / "short.yaml").string()) + " --force --out " +
                                    shellQuote(out.string()),
                                dir);
  expectRefused(second);
  EXPECT_CONTAINS(second.err, "another incise run");
  ::kill(pid, SIGTERM);
  EXPECT_EQ(waitExit(pid), 143);
  EXPECT_TRUE(fs::is_regular_file(out / "report.json"));
}

TEST(RunCommand, AStagingFolderLeftByAKilledRunIsRemovedByTheNextRun) {
  const fs::path dir = testDir();
  writeText(dir / "s.yaml", longScenario());
  writeText(dir / "short.yaml", kSmallScenario);
  const fs::path out = dir / "out";
  const pid_t pid = startIncise({"run", (dir / "s.yaml").string(), "--out", out.string()}, dir);
  ASSERT_TRUE(waitFor(stagingOf(out, pid)));
  ::kill(pid, SIGKILL);
  waitExit(pid);
  ASSERT_TRUE(fs::exists(stagingOf(out, pid))); // what a crash leaves
  writeText(dir / "out.partial-notanumber" / "keep.txt", "not incise's");
  const auto next = runIncise("run " + shellQuote((dir / "short.yaml").string()) + " --out " +
                                  shellQuote(out.string()),
                              dir);
  ASSERT_EQ(next.exitCode, 0) << next.err;
  EXPECT_FALSE(fs::exists(stagingOf(out, pid)));
  EXPECT_TRUE(fs::exists(dir / "out.partial-notanumber" / "keep.txt"));
}

TEST(ValidateCommand, IsoOutsideTheDataIsRefusedWithTheDataRange) {
  const fs::path dir = testDir();
  for (const char* iso : {"iso: 5000", "iso: -50"}) {
    writeText(dir / "s.yaml", smallWithLine(6, std::string("    ") + iso));
    const auto r = runIncise("validate " + shellQuote((dir / "s.yaml").string()), dir);
    EXPECT_EQ(r.exitCode, 2) << iso;
    EXPECT_CONTAINS(r.err, "s.yaml");
    EXPECT_CONTAINS(r.err, "tissues[0] (tissue) iso");
    EXPECT_CONTAINS(r.err, "the data in the cropped volume spans");
  }
}

TEST(ValidateCommand, ATargetOutsideTheVolumeIsRefusedWithTheBounds) {
  // The slab's volume spans x -18..18 mm: validate reads it and refuses x = 60, as run does.
  const fs::path dir = testDir();
  writeText(dir / "s.yaml", std::string(kSmallScenario) + "target: {path: [[0, 0, 5], [60, 0, 5]], depth_mm: 2}\n");
  const auto r = runIncise("validate " + shellQuote((dir / "s.yaml").string()), dir);
  EXPECT_EQ(r.exitCode, 2) << r.out;
  EXPECT_CONTAINS(r.err, "s.yaml");
  EXPECT_CONTAINS(r.err, "target.path[1] (60, 0, 5) mm lies outside the volume's bounds");
}

TEST(RunCommand, ATargetOffTheSkinIsWarnedWithItsDistance) {
  const fs::path dir = testDir();
  writeText(dir / "s.yaml", std::string(kSmallScenario) + "target: {path: [[-5, 0, 8], [5, 0, 8]], depth_mm: 2}\n");
  const auto r = runIncise("run " + shellQuote((dir / "s.yaml").string()) + " --out " +
                               shellQuote((dir / "out").string()),
                           dir);
  ASSERT_EQ(r.exitCode, 0) << r.err;
  EXPECT_CONTAINS(r.err, "target.path[0] lies 3 mm from the tissue surface");
}

TEST(RunCommand, ACutThroughPinnedTissueRuns) {
  // The blade cuts through the pinned band at x = 0: the particles split off pinned ones stay
  // pinned, and the run ends normally (it once failed with a pin-target count mismatch).
  const fs::path dir = testDir();
  std::string s = kSmallScenario;
  const std::string steps = "  steps: 2\n";
  s.replace(s.find(steps), steps.size(),
            "  steps: 5\n  substeps: 48\n  iterations: 1\n  physics:\n    cluster_radius_mm: 4\n    pins:\n"
            "      - {box: [-3, -20, -20, 3, 20, 20]}\n");
  s += "        - {t: 0.4, tip: [0, 12, 3]}\n"; // then along +y through the pinned band
  writeText(dir / "s.yaml", s);
  const auto r = runIncise("run " + shellQuote((dir / "s.yaml").string()) + " --out " +
                               shellQuote((dir / "out").string()),
                           dir);
  ASSERT_EQ(r.exitCode, 0) << r.err;
  const nlohmann::json report = readJson(dir / "out" / "report.json");
  EXPECT_GT(report["cut"]["dissociated_faces"].get<int>(), 0);
  EXPECT_EQ(report["stability"]["nan_count"], 0);
}
