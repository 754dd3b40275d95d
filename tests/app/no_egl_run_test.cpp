// A scenario without a render section runs on a machine without EGL: the whole run, from
// parsing to the report, never maps libEGL (or any GL library). Its own executable, so that
// no other test in the process has loaded EGL first.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <string>

#include "incise/scenarios/runner.h"
#include "incise/scenarios/scenario.h"

namespace fs = std::filesystem;

namespace {

bool mapped(const std::string& name) {
  std::ifstream maps("/proc/self/maps");
  std::string line;
  while (std::getline(maps, line))
    if (line.find(name) != std::string::npos)
      return true;
  return false;
}

const char* kScene = R"(name: no-render
volume:
  source: "phantom:slab?x=30&y=20&z=10&spacing=2"
  crop: none
tissues:
  - {name: tissue, iso: 500}
simulation:
  spacing_mm: 2
  dt: 0.05
  steps: 4
  substeps: 24
  iterations: 1
  physics:
    pins:
      - {plane: {point: [0, 0, -3], normal: [0, 0, 1]}, side: negative}
instruments:
  - name: scalpel
    trajectory:
      keyframes:
        - {t: 0, tip: [-8, 0.3, 8], direction: [0, 0, -1], normal: [0, 1, 0]}
        - {t: 0.05, tip: [-8, 0.3, 2]}
        - {t: 0.2, tip: [8, 0.3, 2]}
target:
  path: [[-8, 0.3, 5], [8, 0.3, 5]]
  depth_mm: 3
)";

} // namespace

TEST(NoEglRun, SceneWithoutRenderNeverLoadsEgl) {
  ASSERT_FALSE(mapped("libEGL")) << "libEGL was mapped before the run; the test proves nothing";
  const fs::path out = fs::path(INCISE_TEST_TMP) / "app" / "no_egl_run" / "out";
  fs::remove_all(out.parent_path());
  const auto sc = incise::scenarios::parseScenarioString(kScene, "no-render.yaml", INCISE_TEST_TMP);
  ASSERT_FALSE(sc.hasRender());
  incise::scenarios::RunOptions options;
  options.outDir = out.string();
  options.progress = false;
  const auto result = incise::scenarios::runScenario(sc, options);
  EXPECT_EQ(result.exitCode, 0);
  // The run did the work a rendering run would surround: it cut and stepped the solver.
  EXPECT_GT(result.report.cut.dissociatedFaces, 0u);
  EXPECT_TRUE(result.report.stability.has_value());
  EXPECT_TRUE(fs::is_regular_file(out / "report.json"));
  EXPECT_TRUE(fs::is_regular_file(out / "report.html"));
  EXPECT_FALSE(fs::exists(out / "frames"));
  EXPECT_FALSE(mapped("libEGL"));
  EXPECT_FALSE(mapped("libGL"));
  EXPECT_FALSE(mapped("libOpenGL"));
  EXPECT_FALSE(mapped("libgbm"));
}
