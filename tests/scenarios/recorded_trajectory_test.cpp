// Recorded trajectories: CSV and JSON readers, the row checks, registration, the play
// operator against jitter, kinematics and criteria.
#include "incise/scenarios/recorded_trajectory.h"

#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <random>

#include <gtest/gtest.h>

#include "incise/base/error.h"
#include "incise/scenarios/criteria.h"
#include "incise/scenarios/kinematics.h"
#include "incise/scenarios/scenario.h"

namespace fs = std::filesystem;
using namespace incise::scenarios;
using Eigen::Vector3d;

namespace {

fs::path testDir() {
  const fs::path d = fs::temp_directory_path() / ("incise_recorded_" + std::to_string(::getpid()) + "_" +
                                                  ::testing::UnitTest::GetInstance()->current_test_info()->name());
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

std::string write(const fs::path& p, const std::string& text) {
  std::ofstream(p) << text;
  return p.string();
}

RecordedSpec spec(const std::string& file) {
  RecordedSpec s;
  s.file = file;
  s.fileAsWritten = fs::path(file).filename().string();
  return s;
}

/// The InputError message of reading @p text as a CSV, "" if none.
std::string csvError(const std::string& text, RecordedSpec s = {}) {
  const fs::path d = testDir();
  const RecordedSpec base = spec(write(d / "rec.csv", text));
  s.file = base.file;
  s.fileAsWritten = base.fileAsWritten;
  try {
    readRecordedTrajectory(s, BladeEdge::fromLength(20));
  } catch (const incise::InputError& e) {
    return e.what();
  }
  return "";
}

/// A straight cut along +x at 10 mm/s sampled at 100 Hz: "t,x,y,z,qw,qx,qy,qz" rows.
std::string straightCsv(double seconds, double lateralNoise = 0, unsigned seed = 1) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-lateralNoise, lateralNoise);
  std::string s = "t,x,y,z,qw,qx,qy,qz\n";
  for (int i = 0; i <= int(seconds * 100); ++i) {
    const double t = i / 100.0;
    char row[160];
    std::snprintf(row, sizeof row, "%.3f,%.5f,%.5f,%.5f,1,0,0,0\n", t, -20 + 10 * t, u(rng), -4 + u(rng));
    s += row;
  }
  return s;
}

} // namespace

TEST(RecordedTrajectory, CsvRowsBecomeKeyframesInTimeOrder) {
  const fs::path d = testDir();
  const RecordedTrajectory r = readRecordedTrajectory(spec(write(d / "a.csv", straightCsv(1.0))), BladeEdge::fromLength(20));
  EXPECT_EQ(r.samples, 101u);
  ASSERT_EQ(r.keyframes.size(), 101u); // 0.1 mm a sample: every sample moves the blade
  EXPECT_NEAR(r.keyframes.back().tip.x(), -10.0, 0.051);   // lag of the play operator at most half the band
  EXPECT_NEAR(r.keyframes[50].t, 0.5, 1e-12);
  EXPECT_EQ(r.keyRows.front(), 2u); // file line 2 (after the header)
  // The identity quaternion is the rest blade: straight down, normal +y.
  EXPECT_NEAR((r.keyframes[0].direction - Vector3d(0, 0, -1)).norm(), 0.0, 1e-12);
  EXPECT_NEAR((r.keyframes[0].normal - Vector3d(0, 1, 0)).norm(), 0.0, 1e-12);
}

TEST(RecordedTrajectory, BadFilesNameTheRow) {
  EXPECT_NE(csvError("t,x,y,z,qw,qx,qy\n0,0,0,0,1,0,0\n").find("rec.csv:1: the header lacks the columns orientation"),
            std::string::npos);
  EXPECT_NE(csvError("time,px,py,pz,qw,qx,qy,qz\n").find("tip (x, y, z)"), std::string::npos);
  EXPECT_NE(csvError("t,x,y,z,qw,qx,qy,qz\n0,0,0,0,1,0,0,0\n1,5,0,0,0.9,0,0,0\n").find("rec.csv:3: the quaternion has length 0.9"),
            std::string::npos);
  EXPECT_NE(csvError("t,x,y,z,qw,qx,qy,qz\n0,0,0,0,1,0,0,0\n1,5,0,0,1,0,0,0\n0.5,6,0,0,1,0,0,0\n").find("rec.csv:4: time goes backwards"),
            std::string::npos);
  EXPECT_NE(csvError("t,x,y,z,qw,qx,qy,qz\n0,0,0,0,1,0,0,0\n1,abc,0,0,1,0,0,0\n").find("rec.csv:3: column 2 is 'abc'"),
            std::string::npos);
  EXPECT_NE(csvError("t,x,y,z,qw,qx,qy,qz\n0,0,0,0,1,0,0,0\n1,5,0\n").find("rec.csv:3: 3 fields"), std::string::npos);
  EXPECT_NE(csvError("t,x,y,z,dx,dy,dz,nx,ny,nz\n0,0,0,0,0,0,-1,0,0,-2\n1,5,0,0,0,0,-1,0,1,0\n").find("rec.csv:2: the normal"),
            std::string::npos);
  // Metres: a 40 mm cut written in metres spans 0.04.
  const std::string metres = "t,x,y,z,qw,qx,qy,qz\n0,-0.02,0,-0.004,1,0,0,0\n4,0.02,0,-0.004,1,0,0,0\n";
  EXPECT_NE(csvError(metres).find("they look like metres. Set trajectory.units: m"), std::string::npos);
  RecordedSpec m;
  m.mmPerUnit = 1000;
  m.unitsGiven = true;
  EXPECT_EQ(csvError(metres, m), "");
  EXPECT_NE(csvError("t,x,y,z,qw,qx,qy,qz\n0,nan,0,0,1,0,0,0\n1,nan,0,0,1,0,0,0\n2,5,0,0,1,0,0,0\n").find("only 1 of 3 samples"),
            std::string::npos);
}

TEST(RecordedTrajectory, UsableProblemsAreWarningsWithRows) {
  const fs::path d = testDir();
  const std::string text = "# tracker export\nt,x,y,z,qw,qx,qy,qz,quality\n0,0,0,0,1,0,0,0,1\n0.01,0.2,0,0,1,0,0,0,1\n"
                           "0.02,nan,0,0,1,0,0,0,0\n0.03,0.6,0,0,1,0,0,0,1\n1.5,8,0,0,1,0,0,0,1\n";
  const RecordedTrajectory r = readRecordedTrajectory(spec(write(d / "w.csv", text)), BladeEdge::fromLength(20));
  ASSERT_EQ(r.warnings.size(), 3u);
  EXPECT_NE(r.warnings[0].find("columns ignored: quality"), std::string::npos);
  EXPECT_NE(r.warnings[1].find("row 5 hold"), std::string::npos) << r.warnings[1];
  EXPECT_NE(r.warnings[2].find("gaps in the recording (longest 1.47 s) before w.csv:7"), std::string::npos) << r.warnings[2];
  EXPECT_EQ(r.skippedRows, 1u);
  EXPECT_EQ(r.keyframes.size(), 4u);
}

TEST(RecordedTrajectory, JsonSamplesAndDirectionNormal) {
  const fs::path d = testDir();
  const std::string text = R"({"samples": [{"t": 0, "tip": [0, 0, 5], "direction": [1, 0, 0], "normal": [0, 0, 1]},
                                           {"t": 1, "tip": [10, 0, 5], "direction": [1, 0, 0], "normal": [0, 0, 1]}]})";
  const RecordedTrajectory r = readRecordedTrajectory(spec(write(d / "a.json", text)), BladeEdge::fromLength(20));
  ASSERT_EQ(r.keyframes.size(), 2u);
  EXPECT_NEAR((r.keyframes[1].direction - Vector3d(1, 0, 0)).norm(), 0.0, 1e-12);
  EXPECT_NEAR(r.keyframes[1].tip.x(), 9.95, 1e-12); // half the 0.1 mm band behind
  try {
    readRecordedTrajectory(spec(write(d / "b.json", R"({"samples": [{"t": 0, "tip": [0, 0]}]})")), BladeEdge::fromLength(20));
    FAIL() << "a two-number tip was accepted";
  } catch (const incise::InputError& e) {
    EXPECT_NE(std::string(e.what()).find("b.json: samples[0]: tip must be a list of 3 numbers"), std::string::npos) << e.what();
  }
}

TEST(RecordedTrajectory, JitterBelowTheBandLeavesTheBladeStill) {
  // A still blade with +-0.045 mm of noise: once the noise has reached both ends of its range
  // the filtered blade no longer moves, so it sweeps nothing new.
  const fs::path d = testDir();
  std::string text = "t,x,y,z,qw,qx,qy,qz\n";
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-0.045, 0.045);
  for (int i = 0; i < 300; ++i)
    text += std::to_string(i / 100.0) + "," + std::to_string(u(rng)) + "," + std::to_string(u(rng)) + "," +
            std::to_string(-2 + u(rng)) + ",1,0,0,0\n";
  const RecordedTrajectory r = readRecordedTrajectory(spec(write(d / "still.csv", text)), BladeEdge::fromLength(20));
  const Trajectory tr(r.keyframes, Interpolation::Linear, BladeEdge::fromLength(20));
  auto swept = [&](double a, double b) {
    double area = 0, travel = 0;
    for (const EdgeQuad& q : tr.sweep(a, b, 0.5)) {
      area += ((q.corners[2] - q.corners[0]).cross(q.corners[3] - q.corners[1])).norm() / 2;
      travel += (q.corners[2] - q.corners[1]).norm();
    }
    return std::make_pair(area, travel);
  };
  EXPECT_LT(swept(1.0, 3.0).second, 0.005); // settled: a few micrometres as the noise finds its extremes
  EXPECT_LT(swept(0.0, 3.0).second, 0.2); // the settling: within the noise's range
  EXPECT_LT(r.keyframes.size(), 40u);
  // Without the band every sample moves the blade.
  RecordedSpec raw = spec(d / "still.csv");
  raw.jitterMm = 0;
  const RecordedTrajectory r0 = readRecordedTrajectory(raw, BladeEdge::fromLength(20));
  EXPECT_EQ(r0.keyframes.size(), 300u);
  const Trajectory tr0(r0.keyframes, Interpolation::Linear, BladeEdge::fromLength(20));
  double travel0 = 0;
  for (const EdgeQuad& q : tr0.sweep(1.0, 3.0, 0.5)) travel0 += (q.corners[2] - q.corners[1]).norm();
  EXPECT_GT(travel0, 5.0);
}

TEST(RecordedTrajectory, RegistrationMapsTrackerToWorld) {
  // Fiducials: a rotation of 90 degrees about z and a shift, recovered exactly.
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::AngleAxisd(M_PI / 2, Vector3d::UnitZ()).toRotationMatrix();
  T.translation() = Vector3d(100, 50, -200);
  const std::vector<Vector3d> tracker{{0, 0, 0}, {10, 0, 0}, {0, 20, 0}, {0, 0, 5}};
  std::vector<Vector3d> world;
  for (const Vector3d& p : tracker) world.push_back(T * p);
  double rms = 1;
  const Eigen::Isometry3d fit = rigidFit(tracker, world, rms);
  EXPECT_LT(rms, 1e-12);
  EXPECT_LT((fit.matrix() - T.matrix()).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_THROW(rigidFit({{0, 0, 0}, {1, 0, 0}, {2, 0, 0}}, {{0, 0, 0}, {1, 0, 0}, {2, 0, 0}}, rms), std::invalid_argument);
  Eigen::Matrix4d scaled = T.matrix();
  scaled.topLeftCorner<3, 3>() *= 1000;
  EXPECT_NE(rigidMatrixProblem(scaled).find("not rigid"), std::string::npos);
  EXPECT_EQ(rigidMatrixProblem(T.matrix()), "");

  // In a scenario: the matrix maps the recorded tip into the world.
  const fs::path d = testDir();
  write(d / "rec.csv", "t,x,y,z,qw,qx,qy,qz\n0,0,0,10,1,0,0,0\n1,5,0,10,1,0,0,0\n");
  const std::string yaml = "volume: {source: 'phantom:slab'}\ntissues: [{name: t, iso: 500}]\n"
                           "instruments:\n  - trajectory:\n      file: rec.csv\n      registration:\n"
                           "        matrix: [[0, -1, 0, 100], [1, 0, 0, 50], [0, 0, 1, -200], [0, 0, 0, 1]]\n";
  const Scenario s = parseScenarioString(yaml, "pad.yaml", d.string());
  ASSERT_EQ(s.instruments.size(), 1u);
  EXPECT_EQ(s.instruments[0].recordedFile, "rec.csv");
  EXPECT_NEAR((s.instruments[0].trajectory.keyframes()[0].tip - Vector3d(100, 50, -190)).norm(), 0.0, 1e-9);
  // The rest blade's normal +y turns to -x.
  EXPECT_NEAR((s.instruments[0].trajectory.keyframes()[0].normal - Vector3d(-1, 0, 0)).norm(), 0.0, 1e-9);
  const std::string bad = "volume: {source: 'phantom:slab'}\ntissues: [{name: t, iso: 500}]\n"
                          "instruments:\n  - trajectory:\n      file: rec.csv\n      registration:\n"
                          "        fiducials: [{tracker: [0, 0, 0], world: [1, 1, 1]}]\n";
  try {
    parseScenarioString(bad, "pad.yaml", d.string());
    FAIL() << "one fiducial was accepted";
  } catch (const incise::InputError& e) {
    EXPECT_NE(std::string(e.what()).find("pad.yaml:7:20: instruments[0].trajectory.registration.fiducials: a rigid fit needs at least 3"),
              std::string::npos)
        << e.what();
  }
}

TEST(Kinematics, PathStrokesSpeedAndIdle) {
  // Enter at t = 1, cut 20 mm in 2 s, lift out, wait 1 s, re-enter, cut 10 mm in 1 s, lift.
  std::vector<Keyframe> keys;
  auto key = [&](double t, double x, double z) {
    Keyframe k;
    k.t = t;
    k.tip = Vector3d(x, 0, z);
    keys.push_back(k);
  };
  key(0, 0, 2), key(1, 0, -3), key(3, 20, -3), key(3.5, 20, 2), key(4.5, 20, 2), key(5, 20, -3), key(6, 30, -3),
      key(6.5, 30, 2);
  const Trajectory tr(keys, Interpolation::Linear, BladeEdge::fromLength(5));
  const SkinDepth depth = [](const Vector3d& p) { return -p.z(); }; // skin at z = 0
  const KinematicsSection k = measureKinematics("s", tr, 100, depth);
  EXPECT_EQ(k.strokes, 2);
  EXPECT_NEAR(k.pathLengthMm, 5 + 20 + 5 + 5 + 10 + 5, 1e-6);
  EXPECT_NEAR(k.timeS, 6.5, 1e-12);
  EXPECT_NEAR(k.meanSpeedMmS, 50 / 6.5, 1e-6);
  EXPECT_NEAR(k.peakSpeedMmS, 10, 1e-6);
  EXPECT_NEAR(k.idleS, 1.0, 0.051);
  // Jitter at the skin counts no stroke: +-0.05 mm around z = 0 never goes 0.1 mm deep.
  std::vector<Keyframe> jitter;
  for (int i = 0; i < 100; ++i) {
    Keyframe j;
    j.t = i * 0.01;
    j.tip = Vector3d(0, 0, (i % 2 ? 0.05 : -0.05));
    jitter.push_back(j);
  }
  EXPECT_EQ(measureKinematics("s", Trajectory(jitter, Interpolation::Linear, BladeEdge::fromLength(5)), 100, depth).strokes, 0);
}

TEST(Criteria, ListsTestEveryEntryAndNameTheWorst) {
  const nlohmann::json report = {{"score", 91.0},
                                 {"cut", {{"accuracy", {{"no_go", {{"touched", false}}},
                                                        {"profile", {{"lateral_deviation_mm", {0.1, nullptr, -2.5, 1.0}}}}}}}}};
  Criterion lateral;
  lateral.metric = "cut.accuracy.profile.lateral_deviation_mm";
  lateral.maxAbs = 2;
  Criterion score;
  score.metric = "score";
  score.min = 90;
  Criterion noGo;
  noGo.metric = "cut.accuracy.no_go.touched";
  noGo.equals = false;
  Criterion missing;
  missing.metric = "kinematics.time_s";
  missing.max = 10;
  const Verdict v = evaluateCriteria({lateral, score, noGo, missing}, report);
  ASSERT_EQ(v.results.size(), 4u);
  EXPECT_FALSE(v.pass);
  EXPECT_FALSE(v.results[0].pass);
  EXPECT_EQ(v.results[0].reason, "1 of 3 entries fail; worst |-2.5| > max_abs 2 at entry 2");
  EXPECT_TRUE(v.results[1].pass);
  EXPECT_TRUE(v.results[2].pass);
  EXPECT_FALSE(v.results[3].pass);
  EXPECT_NE(v.results[3].reason.find("not in this report"), std::string::npos);
  std::string hint;
  EXPECT_TRUE(knownMetric("cut.accuracy.depth_error_mm.max_abs", hint));
  EXPECT_TRUE(knownMetric("kinematics.strokes", hint));
  EXPECT_FALSE(knownMetric("cut.acuracy.hd95_mm", hint));
  EXPECT_EQ(hint, "cut.acuracy is not a report key; did you mean cut.accuracy?");
}
