// `incise score-class` end to end on the built-in class (assets/class): the scripted errors of
// make_trainees.py appear in the named metrics within 0.2 mm and the verdicts are the expected
// ones; bad trajectory files stop the class before anything runs.
#include <algorithm>
#include <cmath>
#include <vector>
#include <string>

#include <gtest/gtest.h>

#include "app_test_util.h"

using namespace incise::apptest;

namespace {

const fs::path kClass = fs::path(INCISE_ASSETS) / "class";

const nlohmann::json& row(const nlohmann::json& cls, const std::string& name) {
  for (const nlohmann::json& r : cls["trainees"])
    if (r["name"] == name)
      return r;
  throw std::runtime_error("no trainee " + name);
}

bool failed(const nlohmann::json& r, const std::string& criterion) {
  for (const nlohmann::json& f : r["failed_criteria"])
    if (f.get<std::string>().rfind(criterion, 0) == 0)
      return true;
  return false;
}

/// Median depth error over the stations whose arc lies in [a, b] mm (the median, because a
/// single station can carry the cutter's own error, cut.fidelity.hausdorff_mm, up to 0.8 mm).
[[maybe_unused]] double medianDepthError(const nlohmann::json& r, double a, double b) {
  std::vector<double> v;
  const nlohmann::json& p = r["profile"];
  for (std::size_t k = 0; k < p["arc_mm"].size(); ++k) {
    const double s = p["arc_mm"][k].get<double>();
    if (s >= a && s <= b && p["depth_error_mm"][k].is_number())
      v.push_back(p["depth_error_mm"][k].get<double>());
  }
  if (v.empty())
    return NAN;
  std::sort(v.begin(), v.end());
  return v.size() % 2 ? v[v.size() / 2] : 0.5 * (v[v.size() / 2 - 1] + v[v.size() / 2]);
}

} // namespace

/// Runs score-class on @p files (of assets/class) into dir/c with @p sets (no frames unless
/// @p sets gives a render section back); returns class.json.
nlohmann::json scoreClass(const fs::path& dir, const std::vector<std::string>& files, const std::string& sets,
                          const std::string& out = "c") {
  std::string args = "score-class " + shellQuote((kClass / "class.yaml").string());
  for (const std::string& f : files)
    args += " " + shellQuote((kClass / f).string());
  const auto r = runIncise(args + " --jobs 2 " + (sets.empty() ? "--set 'render=~'" : sets) + " --out " + shellQuote((dir / out).string()), dir);
  EXPECT_EQ(r.exitCode, 0) << r.err;
  const nlohmann::json cls = readJson(dir / out / "class.json");
  EXPECT_EQ(cls["trainees"].size(), files.size());
  for (const nlohmann::json& t : cls["trainees"])
    EXPECT_EQ(t["status"], "ok") << t["name"] << ": " << t.value("reason", "");
  EXPECT_TRUE(cls["timing"]["mesh_shared"].get<bool>());
  EXPECT_TRUE(leftovers(dir).empty());
  return cls;
}

TEST(ScoreClass, ScriptedErrorsShowInTheirMetricsAndVerdicts) {
  const fs::path dir = testDir();
  const nlohmann::json cls = scoreClass(dir, {"expert.csv", "novice_deep.csv", "novice_offline.csv"}, "");
  const nlohmann::json& expert = row(cls, "expert");
  const nlohmann::json& deep = row(cls, "novice_deep");
  const nlohmann::json& offline = row(cls, "novice_offline");
  // The verdicts, and each failure for the criterion its error breaks.
  EXPECT_TRUE(expert["pass"].get<bool>()) << expert["failed_criteria"];
  EXPECT_FALSE(deep["pass"].get<bool>());
  EXPECT_TRUE(failed(deep, "depth within 1 mm"));
  EXPECT_FALSE(failed(deep, "on line"));
  EXPECT_FALSE(offline["pass"].get<bool>());
  EXPECT_TRUE(failed(offline, "on line"));

  // The scripted errors, within 0.2 mm: 1.5 mm too deep over the middle third (arc 13.3 to
  // 26.7 mm of 40), 3 mm off the line; none for the expert.
  EXPECT_NEAR(medianDepthError(deep, 15, 25), 1.5, 0.2);
  EXPECT_NEAR(medianDepthError(deep, 0, 11), 0.0, 0.2);
  EXPECT_NEAR(medianDepthError(deep, 29, 40), 0.0, 0.2);
  EXPECT_GT(deep["depth_error_max_mm"].get<double>(), 1.3);
  EXPECT_NEAR(deep["lateral_deviation_mean_abs_mm"].get<double>(), 0.0, 0.2);
  EXPECT_NEAR(offline["lateral_deviation_mean_abs_mm"].get<double>(), 3.0, 0.2);
  EXPECT_NEAR(expert["lateral_deviation_mean_abs_mm"].get<double>(), 0.0, 0.2);
  EXPECT_NEAR(medianDepthError(expert, 0, 40), 0.0, 0.2);
  EXPECT_LT(expert["depth_error_mean_abs_mm"].get<double>(), 0.2);
  EXPECT_GT(expert["score"].get<double>(), deep["score"].get<double>());
  EXPECT_EQ(expert["strokes"], 1);
  EXPECT_NEAR(expert["time_s"].get<double>(), 5.8, 0.02);
  // The cut path (41 mm) plus plunge and withdrawal (2 x 10 mm).
  EXPECT_NEAR(expert["path_length_mm"].get<double>(), 61.0, 3.0);

  EXPECT_EQ(cls["distribution"]["trainees_scored"], 3);
  EXPECT_EQ(cls["distribution"]["passed"], 1);
  const std::string csv = readText(dir / "c" / "class.csv");
  EXPECT_EQ(std::count(csv.begin(), csv.end(), '\n'), 4);
  const std::string html = readText(dir / "c" / "class.html");
  for (const char* name : {"expert", "novice_deep", "novice_offline"})
    EXPECT_NE(html.find(name), std::string::npos) << name;
  EXPECT_TRUE(fs::exists(dir / "c" / "trainees" / "expert" / "report.json"));
}

TEST(ScoreClass, StrokesPausesAndTimeLimit) {
  // The resident lifts the blade once and pauses, the slow trainee takes 9 s: their kinematics
  // and time verdicts.
  const fs::path dir = testDir();
  const nlohmann::json cls = scoreClass(dir, {"resident.json", "novice_slow.csv"}, "");
  const nlohmann::json& resident = row(cls, "resident");
  const nlohmann::json& slow = row(cls, "novice_slow");
  EXPECT_EQ(resident["strokes"], 2);
  EXPECT_GT(resident["idle_s"].get<double>(), 0.4);
  EXPECT_NEAR(resident["time_s"].get<double>(), 7.2, 0.02);
  // (Only the criteria these two test are checked here; the depth verdicts are checked above.)
  EXPECT_FALSE(failed(resident, "done within 8 s"));
  EXPECT_FALSE(failed(resident, "on line")) << resident["failed_criteria"];
  EXPECT_EQ(slow["strokes"], 1);
  EXPECT_GT(slow["time_s"].get<double>(), 8.0);
  EXPECT_FALSE(slow["pass"].get<bool>());
  EXPECT_TRUE(failed(slow, "done within 8 s"));
  EXPECT_FALSE(failed(slow, "on line")) << slow["failed_criteria"];
}

TEST(ScoreClass, EveryTraineeHasAKeyFrameAndAVideo) {
  // The class's render section (320 x 240): each trainee's frames, their video (the set-up
  // installs ffmpeg) and, on the class page, the last key frame and a link to the video.
  // The output folder's name holds shell syntax: ffmpeg is started with an argument vector,
  // so nothing runs it.
  const fs::path dir = testDir();
  const std::string out = "c'$(touch PWNED)'x";
  scoreClass(dir, {"expert.csv"}, "--set render.fps=2", out);
  EXPECT_TRUE(fs::exists(dir / out / "trainees" / "expert" / "frames" / "frame_00000.png"));
  EXPECT_TRUE(fs::exists(dir / out / "trainees" / "expert" / "frames" / "video.mp4"));
  for (const auto& e : fs::recursive_directory_iterator(dir))
    EXPECT_NE(e.path().filename(), "PWNED") << e.path();
  const std::string html = readText(dir / out / "class.html");
  EXPECT_NE(html.find("src='data:image/png;base64,"), std::string::npos);
  EXPECT_NE(html.find("href='trainees/expert/frames/video.mp4'"), std::string::npos);
}

TEST(ScoreClass, ABadTrajectoryStopsTheClassNamingFileAndRow) {
  const fs::path dir = testDir();
  fs::create_directories(dir / "in");
  fs::copy_file(kClass / "expert.csv", dir / "in" / "good.csv");
  writeText(dir / "in" / "bad.csv", "t,x,y,z,qw,qx,qy,qz\n0,0,0,0,1,0,0,0\n1,5,0,0,1,0,0,0\n0.5,6,0,0,1,0,0,0\n");
  const auto r = runIncise("score-class " + shellQuote((kClass / "class.yaml").string()) + " " +
                               shellQuote((dir / "in").string()) + " --out " + shellQuote((dir / "c").string()),
                           dir);
  EXPECT_EQ(r.exitCode, 2);
  EXPECT_NE(r.err.find("bad.csv:4: time goes backwards"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(dir / "c"));
  const auto none = runIncise("score-class " + shellQuote((kClass / "class.yaml").string()) + " " +
                                  shellQuote((dir / "nothing").string()) + " --out " + shellQuote((dir / "c").string()),
                              dir);
  EXPECT_EQ(none.exitCode, 2);
  EXPECT_NE(none.err.find("no such trajectory file or folder"), std::string::npos) << none.err;
}
