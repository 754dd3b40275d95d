#include <gtest/gtest.h>

#include <cmath>

#include "incise/render/normals.h"
#include "test_meshes.h"

namespace incise::render {
namespace {

TEST(CreaseNormals, CubeCornersGetFaceNormals) {
  const test::TestMesh m = test::cube(2);
  const CreaseSplit s =
      computeCreaseSplit(m.positions.data(), 8, m.triangles.data(), 12, nullptr, 40);
  // Every cube vertex splits into one copy per face: 8 * 3.
  EXPECT_EQ(s.renderToSource.size(), 24u);
  std::vector<float> n;
  computeSplitNormals(m.positions.data(), s, n);
  const float expected[6][3] = {{-1, 0, 0}, {1, 0, 0},  {0, -1, 0},
                                {0, 1, 0},  {0, 0, -1}, {0, 0, 1}};
  for (std::size_t t = 0; t < 12; ++t)
    for (int k = 0; k < 3; ++k) {
      const std::uint32_t r = s.renderTriangles[3 * t + k];
      EXPECT_EQ(s.renderToSource[r], m.triangles[3 * t + k]);
      for (int c = 0; c < 3; ++c)
        EXPECT_NEAR(n[3 * r + c], expected[t / 2][c], 1e-6) << "triangle " << t;
    }
}

TEST(CreaseNormals, CubeWithLargeCreaseAngleIsSmooth) {
  const test::TestMesh m = test::cube(2);
  const CreaseSplit s =
      computeCreaseSplit(m.positions.data(), 8, m.triangles.data(), 12, nullptr, 100);
  EXPECT_EQ(s.renderToSource.size(), 8u);
}

TEST(CreaseNormals, ColourChangeSplitsEvenWhenFlat) {
  // Two coplanar triangles of different colour must not share vertices.
  const float p[] = {0, 0, 0, 1, 0, 0, 1, 1, 0, 0, 1, 0};
  const std::uint32_t t[] = {0, 1, 2, 0, 2, 3};
  const std::uint8_t same[] = {0, 0}, differ[] = {0, 1};
  EXPECT_EQ(computeCreaseSplit(p, 4, t, 2, same, 40).renderToSource.size(), 4u);
  EXPECT_EQ(computeCreaseSplit(p, 4, t, 2, differ, 40).renderToSource.size(), 6u);
}

TEST(CreaseNormals, SphereNormalsAreRadial) {
  const test::TestMesh m = test::icosphere(10, 3);
  const std::size_t nt = m.triangles.size() / 3;
  const CreaseSplit s = computeCreaseSplit(m.positions.data(), m.positions.size() / 3,
                                           m.triangles.data(), nt, nullptr, 40);
  EXPECT_EQ(s.renderToSource.size(), m.positions.size() / 3); // nothing split
  std::vector<float> n;
  computeSplitNormals(m.positions.data(), s, n);
  double worst = 1;
  for (std::size_t r = 0; r < s.renderToSource.size(); ++r) {
    const float* p = &m.positions[3 * s.renderToSource[r]];
    const double len = std::sqrt(p[0] * p[0] + p[1] * p[1] + p[2] * p[2]);
    const double dot = (n[3 * r] * p[0] + n[3 * r + 1] * p[1] + n[3 * r + 2] * p[2]) / len;
    worst = std::min(worst, dot);
  }
  EXPECT_GT(worst, 0.995);
}

TEST(CreaseNormals, UpdatedPositionsMoveNormals) {
  test::TestMesh m = test::cube(2);
  const CreaseSplit s =
      computeCreaseSplit(m.positions.data(), 8, m.triangles.data(), 12, nullptr, 40);
  for (std::size_t i = 0; i < 8; ++i) { // rotate 90 degrees about z: x -> y
    const float x = m.positions[3 * i], y = m.positions[3 * i + 1];
    m.positions[3 * i] = -y;
    m.positions[3 * i + 1] = x;
  }
  std::vector<float> n;
  computeSplitNormals(m.positions.data(), s, n);
  const std::uint32_t r = s.renderTriangles[3 * 2]; // first corner of the old +x face
  EXPECT_NEAR(n[3 * r + 1], 1, 1e-6);
}

} // namespace
} // namespace incise::render
