// Renderer tests on a real EGL context (Mesa llvmpipe without a GPU). They skip where libEGL
// cannot be loaded. Set INCISE_UPDATE_GOLDEN=1 to rewrite the reference image.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <memory>

#include "incise/render/camera_check.h"
#include "incise/render/instrument.h"
#include "incise/render/png_queue.h"
#include "incise/render/renderer.h"
#include "test_meshes.h"

namespace incise::render {
namespace {

const std::string kGolden =
    std::string(INCISE_SOURCE_DIR) + "/tests/render/golden/cube_320x240.png";
const std::vector<std::array<float, 3>> kPalette = {{0.85f, 0.62f, 0.50f}, {0.20f, 0.45f, 0.85f}};

// The golden-image rule: a pixel differs when a channel is off by more than 24; the images
// match when at most 1% of the pixels differ.
bool matchesGolden(const Image& image, const Image& golden) {
  const ImageDiff d = compareImages(image, golden, 24);
  return d.sameSize && d.fraction <= 0.01;
}

RenderSettings goldenSettings() {
  RenderSettings s;
  s.width = 320;
  s.height = 240;
  s.samples = 0; // no multisampling: edge pixels stay stable across rasterisers
  return s;
}

Camera goldenCamera() {
  Camera c;
  c.eye = {70, -100, 60};
  c.target = {0, 0, 0};
  c.up = {0, 0, 1};
  c.fovYDeg = 35;
  return c;
}

class RendererTest : public ::testing::Test {
protected:
  void SetUp() override {
    std::string why;
    if (!eglAvailable(&why))
      GTEST_SKIP() << "EGL not available: " << why;
  }

  Image renderCube(const test::TestMesh& mesh, const Camera& camera) {
    Renderer r(goldenSettings());
    r.setPalette(kPalette);
    r.setMesh(mesh.view());
    return r.draw(camera);
  }
};

TEST_F(RendererTest, GoldenCube) {
  const test::TestMesh cube = test::cube(40);
  const Image image = renderCube(cube, goldenCamera());
  ASSERT_EQ(image.width, 320);
  ASSERT_EQ(image.height, 240);
  if (std::getenv("INCISE_UPDATE_GOLDEN")) {
    writePng(image, kGolden);
    GTEST_SKIP() << "reference rewritten: " << kGolden;
  }
  ASSERT_TRUE(std::filesystem::exists(kGolden)) << kGolden;
  const Image golden = readPng(kGolden);
  const ImageDiff d = compareImages(image, golden, 24);
  EXPECT_TRUE(matchesGolden(image, golden))
      << d.differing << " pixels (" << 100 * d.fraction << "%) differ, max " << d.maxDifference;
  writePng(image, test::tmpPath("cube_320x240_actual.png"));

  // The comparison must catch a missing face and a moved camera.
  test::TestMesh holed = cube;
  test::removeTriangle(holed, 3); // the +x face's second triangle
  test::removeTriangle(holed, 2); // and its first
  EXPECT_FALSE(matchesGolden(renderCube(holed, goldenCamera()), golden));
  Camera moved = goldenCamera();
  moved.eye = {100, -70, 60}; // same distance, rotated about z
  EXPECT_FALSE(matchesGolden(renderCube(cube, moved), golden));
  test::TestMesh recoloured = cube;
  for (auto& id : recoloured.colorIds)
    id = 0;
  EXPECT_FALSE(matchesGolden(renderCube(recoloured, goldenCamera()), golden));
}

// The same scene through an OpenGL ES 3 context and through the EGL device platform (Mesa
// offers a software device): both paths must reproduce the reference.
TEST_F(RendererTest, GlesAndDevicePlatformMatchGolden) {
  ASSERT_TRUE(std::filesystem::exists(kGolden)) << kGolden;
  const Image golden = readPng(kGolden);
  const test::TestMesh cube = test::cube(40);
  struct Variant {
    const char* name;
    EglPlatform platform;
    bool gles;
  };
  for (const Variant& v : {Variant{"GLES 3 surfaceless", EglPlatform::Surfaceless, true},
                           Variant{"GL device", EglPlatform::Device, false}}) {
    RenderSettings s = goldenSettings();
    s.platform = v.platform;
    s.preferGles = v.gles;
    std::unique_ptr<Renderer> r;
    try {
      r = std::make_unique<Renderer>(s);
    } catch (const std::runtime_error& e) {
      std::cout << v.name << " not available here: " << e.what() << "\n";
      continue;
    }
    std::cout << v.name << ": " << r->glInfo() << "\n";
    if (v.gles) {
      EXPECT_NE(r->glInfo().find("(ES)"), std::string::npos);
    }
    r->setPalette(kPalette);
    r->setMesh(cube.view());
    const Image image = r->draw(goldenCamera());
    const ImageDiff d = compareImages(image, golden, 24);
    EXPECT_TRUE(matchesGolden(image, golden)) << v.name << ": " << d.differing << " pixels differ";
  }
}

TEST_F(RendererTest, ImageIsTopToBottom) {
  // Aim the camera below the cube (camera up = +z): the cube must appear in the upper half
  // of the image, which fails if the rows were left in GL's bottom-to-top order.
  Renderer r(goldenSettings());
  r.setPalette(kPalette);
  const test::TestMesh cube = test::cube(40);
  r.setMesh(cube.view());
  Camera c = goldenCamera();
  c.target = {0, 0, -40}; // the cube sits in the upper half of the image
  const Image im = r.draw(c);
  auto isBackground = [&](int x, int y) {
    const std::uint8_t* p = &im.rgb[3 * (std::size_t(y) * im.width + x)];
    return std::abs(p[0] - 20) < 6 && std::abs(p[1] - 23) < 6 && std::abs(p[2] - 28) < 6;
  };
  int upper = 0, lower = 0;
  for (int y = 0; y < im.height; ++y)
    for (int x = 0; x < im.width; ++x)
      (y < im.height / 2 ? upper : lower) += !isBackground(x, y);
  EXPECT_GT(upper, 4 * lower);
}

TEST_F(RendererTest, UpdatePositionsMovesTheMesh) {
  Renderer r(goldenSettings());
  r.setPalette(kPalette);
  test::TestMesh cube = test::cube(40);
  r.setMesh(cube.view());
  const Image before = r.draw(goldenCamera());
  for (std::size_t i = 0; i < cube.positions.size(); i += 3)
    cube.positions[i] += 15; // move along +x
  r.updatePositions(cube.positions.data());
  const Image after = r.draw(goldenCamera());
  EXPECT_GT(compareImages(before, after).fraction, 0.05);
  // Moving back restores the first image exactly (deterministic rasterisation).
  for (std::size_t i = 0; i < cube.positions.size(); i += 3)
    cube.positions[i] -= 15;
  r.updatePositions(cube.positions.data());
  EXPECT_EQ(compareImages(before, r.draw(goldenCamera()), 0).differing, 0u);
}

TEST_F(RendererTest, MultisamplingMatchesSingleSample) {
  RenderSettings s = goldenSettings();
  s.samples = 4;
  Renderer r(s);
  r.setPalette(kPalette);
  const test::TestMesh cube = test::cube(40);
  r.setMesh(cube.view());
  const Image ms = r.draw(goldenCamera());
  const Image golden = renderCube(cube, goldenCamera());
  // Only edge pixels may differ.
  EXPECT_LT(compareImages(ms, golden, 24).fraction, 0.02);
}

TEST_F(RendererTest, HeatMapAndColourBar) {
  RenderSettings s = goldenSettings();
  s.heatMap = true;
  s.heatMin = -1;
  s.heatMax = 1;
  Renderer r(s);
  const test::TestMesh sphere = test::icosphere(30, 3);
  r.setMesh(sphere.view());
  const Image im = r.draw(goldenCamera());
  writePng(im, test::tmpPath("sphere_heat_map.png"));
  // The colour bar sits in the bottom-right corner: its top is red, its bottom blue.
  const int barX = im.width - 6 - 3;
  const int topY = im.height - 1 - int(6 + 0.4 * im.height - 3);
  const int bottomY = im.height - 1 - (6 + 3);
  const std::uint8_t* top = &im.rgb[3 * (std::size_t(topY) * im.width + barX)];
  const std::uint8_t* bottom = &im.rgb[3 * (std::size_t(bottomY) * im.width + barX)];
  EXPECT_GT(top[0], 180);
  EXPECT_LT(top[2], 80);
  EXPECT_GT(bottom[2], 150);
  EXPECT_LT(bottom[0], 60);
  // Without the heat map the same pixels show the background.
  RenderSettings plain = goldenSettings();
  Renderer r2(plain);
  r2.setMesh(sphere.view());
  const Image im2 = r2.draw(goldenCamera());
  EXPECT_LT(im2.rgb[3 * (std::size_t(topY) * im.width + barX)], 40);
}

TEST_F(RendererTest, PolylineAndInstrumentAreDrawn) {
  Renderer r(goldenSettings());
  r.setPalette(
      {{0.85f, 0.62f, 0.50f}, {0.2f, 0.45f, 0.85f}, {0.78f, 0.8f, 0.84f}, {0.14f, 0.15f, 0.18f}});
  const test::TestMesh cube = test::cube(40);
  r.setMesh(cube.view());
  const Image plain = r.draw(goldenCamera());

  Polyline line;
  line.points = {-20, -20, 20.5f, 20, 20, 20.5f}; // diagonal across the top face
  line.color = {0, 1, 0};
  line.widthPx = 4;
  const Image withLine = r.draw(goldenCamera(), {}, {line});
  writePng(withLine, test::tmpPath("cube_with_line.png"));
  std::size_t green = 0;
  for (std::size_t i = 0; i < withLine.rgb.size(); i += 3)
    green += withLine.rgb[i + 1] > 200 && withLine.rgb[i] < 60 && withLine.rgb[i + 2] < 60;
  EXPECT_GT(green, 100u);

  const OwnedMesh scalpel =
      placeBlade(readObj(scalpelModelPath(std::string(INCISE_SOURCE_DIR) + "/assets")),
                 {-10, -35, 10}, {15, -35, 10}, {0, 0, 1});
  const Image withScalpel = r.draw(goldenCamera(), {scalpel.view()});
  EXPECT_GT(compareImages(plain, withScalpel).differing, 200u);
  writePng(withScalpel, test::tmpPath("cube_with_scalpel.png"));
}

TEST_F(RendererTest, GlInfoNamesTheRenderer) {
  Renderer r(goldenSettings());
  const std::string info = r.glInfo();
  EXPECT_NE(info.find("GL_RENDERER"), std::string::npos);
  EXPECT_NE(info.find("EGL platform"), std::string::npos);
  std::cout << info << "\n";
}

TEST_F(RendererTest, TwoRenderersCoexist) {
  auto a = std::make_unique<Renderer>(goldenSettings());
  Renderer b(goldenSettings());
  const test::TestMesh cube = test::cube(40);
  a->setMesh(cube.view());
  b.setMesh(cube.view());
  const Image ia = a->draw(goldenCamera());
  a.reset(); // closing one must leave the other's display working
  EXPECT_EQ(compareImages(ia, b.draw(goldenCamera()), 0).differing, 0u);
}

} // namespace
} // namespace incise::render
