// The cut must show in the frames: the default scenario, shortened and coarsened, rendered.
#include "incise/scenarios/runner.h"

#include <filesystem>
#include <fstream>

#include <gtest/gtest.h>

#include "incise/render/renderer.h"

using namespace incise::scenarios;
namespace fs = std::filesystem;

namespace {

/// The default scenario at 2 mm cells without physics, cut 2 s (20 mm of the 40), a frame at
/// the start and one at the end.
Scenario shortDefault() {
  ParseOptions po;
  po.overrides = {"simulation.spacing_mm=2", "simulation.physics=~", "simulation.steps=180",
                  "render.width=320",        "render.height=240",    "render.every_steps=180",
                  "render.samples=1"};
  return parseScenarioFile(builtinScenarioDir() + "/default.yaml", po);
}

/// Pixels close to the wound colour (dark red), whatever the shading.
std::size_t woundPixels(const incise::render::Image& im) {
  std::size_t n = 0;
  for (std::size_t i = 0; i + 2 < im.rgb.size(); i += 3) {
    const int r = im.rgb[i], g = im.rgb[i + 1], b = im.rgb[i + 2];
    if (r > 60 && r > 3 * g && r > 3 * b)
      ++n;
  }
  return n;
}

} // namespace

TEST(RunnerRender, TheCutIsVisibleInTheFrames) {
  std::string why;
  if (!incise::render::eglAvailable(&why))
    GTEST_SKIP() << "no EGL here: " << why;
  const fs::path out = fs::path(INCISE_TEST_TMP) / "runner_render";
  fs::remove_all(out);
  RunOptions o;
  o.outDir = out.string();
  o.progress = false;
  const RunResult r = runScenario(shortDefault(), o);
  ASSERT_EQ(r.exitCode, 0);
  ASSERT_TRUE(r.report.render.has_value());
  ASSERT_GE(r.report.render->frames, 2);
  const auto first = incise::render::readPng((out / "frames" / "frame_00000.png").string());
  const int last = r.report.render->frames - 1;
  char name[32];
  std::snprintf(name, sizeof name, "frame_%05d.png", last);
  const auto final = incise::render::readPng((out / "frames" / name).string());
  ASSERT_EQ(first.width, final.width);
  // The wound colour is absent before the cut and present after it.
  EXPECT_EQ(woundPixels(first), 0u);
  EXPECT_GT(woundPixels(final), 20u);
  // And the picture changed (the blade moved and the wound opened).
  const incise::render::ImageDiff d = incise::render::compareImages(first, final);
  EXPECT_GT(d.differing, 100u);
  // The set-up installs ffmpeg, so every rendered run has its video: an MP4 file (its first box
  // is 'ftyp') beside the frames, named in the report.
  EXPECT_EQ(r.report.render->video.value_or("none"), "frames/video.mp4") << r.report.render->videoNote;
  std::ifstream mp4(out / "frames" / "video.mp4", std::ios::binary);
  char head[8] = {};
  mp4.read(head, sizeof head);
  EXPECT_EQ(std::string(head + 4, 4), "ftyp");
}

TEST(RunnerRender, NoRenderSectionMeansNoFramesAndAStageMarkedSkipped) {
  ParseOptions po;
  po.overrides = {"simulation.spacing_mm=2", "simulation.physics=~", "simulation.steps=2", "render=~"};
  const Scenario sc = parseScenarioFile(builtinScenarioDir() + "/default.yaml", po);
  const fs::path out = fs::path(INCISE_TEST_TMP) / "runner_norender";
  fs::remove_all(out);
  RunOptions o;
  o.outDir = out.string();
  o.progress = false;
  const RunResult r = runScenario(sc, o);
  EXPECT_FALSE(fs::exists(out / "frames"));
  bool found = false;
  for (const auto& s : r.report.stages)
    if (s.name == "render") {
      found = true;
      EXPECT_FALSE(s.ran);
      EXPECT_FALSE(s.reason.empty());
    }
  EXPECT_TRUE(found);
}
