#include "cube_polygons.h"

#include <set>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <gtest/gtest.h>

using namespace incise::engine::mc;

namespace {

const CubeTemplate* current = nullptr;

Eigen::Vector3d refPosition(int ref) {
  if (ref >= kCapCentreRef) {
    Eigen::Vector3d c = Eigen::Vector3d::Zero();
    for (auto r : current->capCentres[ref - kCapCentreRef])
      c += refPosition(r);
    return c / double(current->capCentres[ref - kCapCentreRef].size());
  }
  if (ref < 8)
    return Eigen::Vector3d(ref & 1, ref >> 1 & 1, ref >> 2 & 1);
  const auto c = edgeCorners(ref - 8);
  return 0.5 * (refPosition(c[0]) + refPosition(c[1]));
}

// Calls f(mask, joined) for every configuration and every decision of its ambiguous faces.
template <class F>
void forEachConfiguration(F&& f) {
  for (int m = 0; m < 256; ++m) {
    const std::uint8_t amb = ambiguousFaces(std::uint8_t(m));
    for (int s = amb;; s = (s - 1) & amb) {
      f(std::uint8_t(m), std::uint8_t(s));
      if (s == 0)
        break;
    }
  }
}

} // namespace

TEST(CubePolygons, FaceCornersAreCounterClockwiseFromOutside) {
  for (int f = 0; f < 6; ++f) {
    const auto q = faceCorners(f);
    const Eigen::Vector3d n =
        (refPosition(q[1]) - refPosition(q[0])).cross(refPosition(q[2]) - refPosition(q[1]));
    Eigen::Vector3d outward = Eigen::Vector3d::Zero();
    outward[f / 2] = (f & 1) ? 1 : -1;
    EXPECT_GT(n.dot(outward), 0.5) << "face " << f;
    for (int k = 0; k < 4; ++k)
      EXPECT_GE(edgeBetween(q[k], q[(k + 1) % 4]), 0);
  }
}

TEST(CubePolygons, EdgesJoinTheirCorners) {
  std::set<std::pair<int, int>> seen;
  for (int e = 0; e < 12; ++e) {
    const auto c = edgeCorners(e);
    EXPECT_EQ(edgeBetween(c[0], c[1]), e);
    EXPECT_EQ(edgeBetween(c[1], c[0]), e);
    seen.insert({c[0], c[1]});
  }
  EXPECT_EQ(seen.size(), 12u);
  EXPECT_EQ(edgeBetween(0, 3), -1);
}

TEST(CubePolygons, EveryConfigurationGivesClosedOrientedCells) {
  int configurations = 0;
  forEachConfiguration([&](std::uint8_t mask, std::uint8_t joined) {
    ++configurations;
    const CubeTemplate& t = cubeTemplate(mask, joined);
    current = &t;
    SCOPED_TRACE("mask " + std::to_string(mask) + " joined " + std::to_string(joined));
    if (mask == 0) {
      EXPECT_TRUE(t.cells.empty());
      return;
    }
    ASSERT_FALSE(t.cells.empty());
    // alpha2 is a fixed-point-free involution within each cell.
    for (int i = 0; i < t.dartCount; ++i) {
      ASSERT_NE(t.alpha2[i], i);
      ASSERT_EQ(t.alpha2[t.alpha2[i]], i);
      ASSERT_EQ(t.dartRef[t.alpha2[i]], t.dartRef[i]) << "alpha2 must keep the vertex";
    }
    std::uint8_t corners = 0;
    double totalVolume = 0;
    for (const Cell& c : t.cells) {
      for (int i = c.firstDart; i < c.firstDart + c.dartCount; ++i)
        ASSERT_TRUE(t.alpha2[i] >= c.firstDart && t.alpha2[i] < c.firstDart + c.dartCount);
      // Euler characteristic of a ball's boundary: V - E + F = 2.
      std::set<int> vertices;
      for (int i = c.firstDart; i < c.firstDart + c.dartCount; ++i)
        vertices.insert(t.dartRef[i]);
      const int edges = c.dartCount / 4, faces = c.polygonCount;
      EXPECT_EQ(int(vertices.size()) - edges + faces, 2);
      // Positive volume with midpoint crossings (outward orientation).
      double volume = 0;
      for (int p = c.firstPolygon; p < c.firstPolygon + c.polygonCount; ++p) {
        const Polygon& poly = t.polygons[p];
        ASSERT_GE(poly.count, 3);
        for (int k = 1; k + 1 < poly.count; ++k)
          volume += refPosition(poly.refs[0])
                        .dot(refPosition(poly.refs[k]).cross(refPosition(poly.refs[k + 1])));
      }
      volume /= 6.0;
      EXPECT_GT(volume, 0.0);
      totalVolume += volume;
      EXPECT_EQ(corners & c.cornerMask, 0) << "a corner in two cells";
      corners |= c.cornerMask;
    }
    EXPECT_EQ(corners, mask) << "every inside corner belongs to one cell";
    EXPECT_LE(totalVolume, 1.0 + 1e-12);
    if (mask == 0xff) {
      EXPECT_EQ(t.dartCount, 48);
      EXPECT_NEAR(totalVolume, 1.0, 1e-12);
    }
  });
  EXPECT_GT(configurations, 256);
}

TEST(CubePolygons, AmbiguousFaceDecisionChangesTopology) {
  // Corners 0 and 3 (diagonal on face z = 0) inside: separated gives two cells, joined one.
  const std::uint8_t mask = (1u << 0) | (1u << 3);
  ASSERT_EQ(ambiguousFaces(mask), 1u << 4);
  EXPECT_EQ(cubeTemplate(mask, 0).cells.size(), 2u);
  EXPECT_EQ(cubeTemplate(mask, 1u << 4).cells.size(), 1u);
}
