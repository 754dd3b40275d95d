// A program linked with incise_render that never creates a Renderer must not map libEGL:
// a run without a render section works on a machine without EGL.
#include <gtest/gtest.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>

#include "incise/render/camera_check.h"
#include "incise/render/png_queue.h"
#include "incise/render/renderer.h"

namespace incise::render {
namespace {

bool mapped(const std::string& name) {
  std::ifstream maps("/proc/self/maps");
  std::string line;
  while (std::getline(maps, line))
    if (line.find(name) != std::string::npos)
      return true;
  return false;
}

TEST(NoEgl, NonRenderingFunctionsDoNotLoadEgl) {
  validateSettings(RenderSettings{});
  validateCamera(Camera{});
  const std::array<float, 3> lo{-1, -1, -1}, hi{1, 1, 1};
  (void)cameraWarnings(Camera{}, lo, hi, 1.f);
  std::filesystem::create_directories(INCISE_TEST_TMP);
  const std::string path = std::string(INCISE_TEST_TMP) + "/no_egl.png";
  Image im{4, 4, std::vector<std::uint8_t>(48, 9)};
  writePng(im, path);
  EXPECT_EQ(readPng(path).rgb, im.rgb);
  {
    PngWriterQueue queue(2);
    queue.push(im, path);
    queue.flush();
  }
  EXPECT_FALSE(mapped("libEGL"));
  EXPECT_FALSE(mapped("libGL"));
  EXPECT_FALSE(mapped("libOpenGL"));
}

// A machine without libEGL: the error names the library and the packages to install. Runs in
// a fresh process ("threadsafe" death test), since libEGL is loaded at most once per process.
TEST(NoEglDeathTest, MissingLibraryNamesItAndThePackages) {
  GTEST_FLAG_SET(death_test_style, "threadsafe");
  EXPECT_EXIT(
      {
        setenv("INCISE_EGL_LIBRARY", "libEGL-missing-for-test.so.1", 1);
        std::string why;
        const bool available = eglAvailable(&why);
        try {
          Renderer renderer{RenderSettings{}};
        } catch (const std::runtime_error& e) {
          const std::string m = e.what();
          const bool good = !available && m.find("libEGL-missing-for-test.so.1") != m.npos &&
                            m.find("libegl1") != m.npos && m.find("libegl-mesa0") != m.npos &&
                            m.find("libgl1-mesa-dri") != m.npos && why == m.substr(5);
          std::fprintf(stderr, "%s\n", m.c_str());
          std::exit(good ? 0 : 1);
        }
        std::exit(2);
      },
      ::testing::ExitedWithCode(0), "cannot load libEGL-missing-for-test.so.1");
}

TEST(NoEgl, EglAvailableLoadsOnlyWhenAsked) {
  // Runs after the test above in this executable: asking is what maps the library.
  std::string why;
  if (!eglAvailable(&why)) {
    EXPECT_NE(why.find("libegl1"), std::string::npos) << why;
    GTEST_SKIP() << why;
  }
  EXPECT_TRUE(mapped("libEGL"));
}

} // namespace
} // namespace incise::render
