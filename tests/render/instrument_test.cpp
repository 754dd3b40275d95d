#include <gtest/gtest.h>

#include <cmath>
#include <fstream>

#include "incise/base/error.h"
#include "incise/render/camera_check.h"
#include "incise/render/instrument.h"

#include "test_meshes.h"

namespace incise::render {
namespace {

const std::string kAssets = std::string(INCISE_SOURCE_DIR) + "/assets";

TEST(Scalpel, ModelFollowsTheBladeFrame) {
  const OwnedMesh m = readObj(scalpelModelPath(kAssets));
  ASSERT_GT(m.triangles.size(), 0u);
  std::array<float, 3> lo, hi;
  boundingBox(m.positions.data(), m.positions.size() / 3, lo, hi);
  EXPECT_NEAR(hi[0], 1, 1e-6);   // tip at x = 1
  EXPECT_LT(lo[0], -1);          // handle along -x
  EXPECT_GE(lo[2], -1e-6);       // nothing below the cutting edge
  EXPECT_LT(hi[1] - lo[1], 0.2); // thin along y
  // Blade vertices (steel, x >= 0) on z = 0 lie on y = 0: the edge is sharp.
  int edgeVertices = 0;
  for (std::size_t i = 0; i < m.positions.size(); i += 3)
    if (m.positions[i] >= 0 && std::abs(m.positions[i + 2]) < 1e-6) {
      EXPECT_NEAR(m.positions[i + 1], 0, 1e-6);
      ++edgeVertices;
    }
  EXPECT_GE(edgeVertices, 10);
  // Two materials: steel (2) and handle (3).
  bool steel = false, handle = false;
  for (std::uint8_t id : m.triangleColorId)
    steel |= id == 2, handle |= id == 3;
  EXPECT_TRUE(steel && handle);
}

TEST(Scalpel, PlaceBladeScalesByLength) {
  const OwnedMesh m = readObj(scalpelModelPath(kAssets));
  const OwnedMesh w = placeBlade(m, {10, 0, 5}, {10, 25, 5}, {0, 0, 1});
  // The model's tip vertex (1, 0, 0) lands on the world tip.
  bool foundTip = false;
  for (std::size_t i = 0; i < m.positions.size(); i += 3)
    if (m.positions[i] == 1.f && m.positions[i + 1] == 0.f && m.positions[i + 2] == 0.f) {
      EXPECT_NEAR(w.positions[i], 10, 1e-4);
      EXPECT_NEAR(w.positions[i + 1], 25, 1e-4);
      EXPECT_NEAR(w.positions[i + 2], 5, 1e-4);
      foundTip = true;
    }
  EXPECT_TRUE(foundTip);
  std::array<float, 3> lo, hi;
  boundingBox(w.positions.data(), w.positions.size() / 3, lo, hi);
  EXPECT_GE(lo[2], 5 - 1e-4); // spine goes towards +z
  EXPECT_THROW(placeBlade(m, {0, 0, 0}, {0, 0, 0}, {0, 0, 1}), InputError);
  EXPECT_THROW(placeBlade(m, {0, 0, 0}, {0, 0, 1}, {0, 0, 1}), InputError);
}

TEST(ReadObj, ReportsFileAndLine) {
  const std::string path = test::tmpPath("bad.obj");
  {
    std::ofstream out(path);
    out << "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n";
  }
  try {
    readObj(path);
    FAIL() << "expected InputError";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("bad.obj:4"), std::string::npos) << e.what();
  }
}

TEST(ReadObj, QuadsAndSlashIndices) {
  const std::string path = test::tmpPath("quad.obj");
  {
    std::ofstream out(path);
    out << "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nusemtl skin_5\nf 1/1/1 2/2/2 3 -1\n";
  }
  const OwnedMesh m = readObj(path);
  ASSERT_EQ(m.triangles.size(), 6u);
  EXPECT_EQ(m.triangles[5], 3u);
  EXPECT_EQ(m.triangleColorId[1], 5);
}

} // namespace
} // namespace incise::render
