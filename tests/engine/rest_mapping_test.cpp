// RestMapper: from where the tissue is back to where it was.
#include "incise/engine/rest_mapping.h"

#include <cmath>
#include <vector>

#include <gtest/gtest.h>

#include <Eigen/Geometry>

#include "incise/engine/lattice_body.h"

namespace incise::engine {
namespace {

struct Moved {
  BodyDef body;
  std::vector<Eigen::Vector3d> current;
};

/// A 10 x 8 x 6 mm lattice block (1 mm cells) moved by x -> A x + b.
Moved affinelyMoved(const Eigen::Matrix3d& a, const Eigen::Vector3d& b) {
  Moved m;
  m.body = makeLatticeBody({10, 8, 6}, 1.0);
  for (const Eigen::Vector3d& r : m.body.restPositions) m.current.push_back(a * r + b);
  return m;
}

Eigen::Matrix3d rotationAndStretch() {
  const Eigen::Matrix3d rot = Eigen::AngleAxisd(5.0 * M_PI / 180.0, Eigen::Vector3d(1, 2, 3).normalized()).matrix();
  return rot * Eigen::Vector3d(1.02, 0.99, 1.01).asDiagonal();
}

TEST(RestMapper, TissueAtRestMapsEveryPointToItself) {
  const Moved m = affinelyMoved(Eigen::Matrix3d::Identity(), Eigen::Vector3d::Zero());
  RestMapper mapper(1.0);
  mapper.update(m.body.restPositions, m.current, m.body.masses);
  for (const Eigen::Vector3d& x : {Eigen::Vector3d(4.3, 3.7, 2.2), Eigen::Vector3d(0, 0, 6), Eigen::Vector3d(5, 4, 9.5),
                                   Eigen::Vector3d(-30, 0, 0)})
    EXPECT_EQ(mapper.toRest(x, m.current, m.body.masses), x);
}

TEST(RestMapper, AnAffineMotionIsUndoneExactlyInsideAndOnTheSurface) {
  // The linear fit reproduces an affine displacement wherever it has a full neighbourhood:
  // inside, on a face, at an edge and a corner, and off the lattice's points.
  const Eigen::Matrix3d a = rotationAndStretch();
  const Eigen::Vector3d b(1.5, -2.0, -5.0);
  const Moved m = affinelyMoved(a, b);
  RestMapper mapper(1.0);
  mapper.update(m.body.restPositions, m.current, m.body.masses);
  for (const Eigen::Vector3d& rest : {Eigen::Vector3d(4.3, 3.7, 2.2), Eigen::Vector3d(6.1, 2.35, 6.0),
                                      Eigen::Vector3d(0.0, 5.5, 3.3), Eigen::Vector3d(10, 8, 6),
                                      Eigen::Vector3d(0.37, 0.0, 0.81)}) {
    const Eigen::Vector3d back = mapper.toRest(a * rest + b, m.current, m.body.masses);
    EXPECT_LT((back - rest).norm(), 1e-6) << rest.transpose() << " came back as " << back.transpose();
  }
  EXPECT_EQ(mapper.unsettled(), 0u);
}

TEST(RestMapper, TheMapStaysContinuousIntoTheAir) {
  // From inside the block to 10 mm above it: rest points move by little more than the world
  // point does in each small step (no jump where the fit gives way to the mean), and a point
  // just above the surface maps to just above the rest surface.
  const Eigen::Matrix3d a = rotationAndStretch();
  const Eigen::Vector3d b(0.0, 0.0, -5.0);
  const Moved m = affinelyMoved(a, b);
  RestMapper mapper(1.0);
  mapper.update(m.body.restPositions, m.current, m.body.masses);
  Eigen::Vector3d previous = mapper.toRest(a * Eigen::Vector3d(5.2, 4.1, 3.0) + b, m.current, m.body.masses);
  const double stepMm = 0.05;
  for (int k = 1; k <= 260; ++k) {
    const Eigen::Vector3d rest(5.2, 4.1, 3.0 + stepMm * k);
    const Eigen::Vector3d back = mapper.toRest(a * rest + b, m.current, m.body.masses);
    ASSERT_TRUE(back.allFinite());
    EXPECT_LT((back - previous).norm(), 3.0 * stepMm) << "at " << rest.transpose();
    previous = back;
  }
  EXPECT_EQ(mapper.unsettled(), 0u);
  const Eigen::Vector3d justAbove(5.2, 4.1, 6.3);
  EXPECT_LT((mapper.toRest(a * justAbove + b, m.current, m.body.masses) - justAbove).norm(), 0.05);
}

TEST(RestMapper, APointInAnOpenWoundMapsBetweenItsWalls) {
  // A cut at y = 4 whose walls opened 3 mm each way: the two sides' particles share the rest
  // plane and differ by 6 mm in displacement there. Walking across the gap, the rest point
  // moves monotonically from one side to the other, settles everywhere, lands on the cut
  // plane in the gap's middle, and is exact two cells or more from the plane.
  Moved m;
  for (double side : {0.0, 4.0}) {
    const BodyDef half = makeLatticeBody({10, 4, 6}, 1.0, Material{}, Eigen::Vector3d(0, side, 0));
    for (std::size_t p = 0; p < half.particleCount(); ++p) {
      m.body.restPositions.push_back(half.restPositions[p]);
      m.body.masses.push_back(half.masses[p]);
      m.current.push_back(half.restPositions[p] + Eigen::Vector3d(0, side > 0.0 ? 3.0 : -3.0, 0));
    }
  }
  RestMapper mapper(1.0);
  mapper.update(m.body.restPositions, m.current, m.body.masses);
  double previous = -1e9;
  for (int k = 0; k <= 100; ++k) {
    const double y = -1.0 + 10.0 * k / 100.0; // world: from 2 mm inside one side to 2 mm into the other
    const Eigen::Vector3d back = mapper.toRest(Eigen::Vector3d(5.3, y, 3.1), m.current, m.body.masses);
    ASSERT_TRUE(back.allFinite());
    EXPECT_GT(back.y(), previous) << "at world y " << y;
    previous = back.y();
  }
  EXPECT_EQ(mapper.unsettled(), 0u);
  EXPECT_NEAR(mapper.toRest(Eigen::Vector3d(5.3, 4.0, 3.1), m.current, m.body.masses).y(), 4.0, 1e-9);
  EXPECT_NEAR(mapper.toRest(Eigen::Vector3d(5.3, 6.5 + 3.0, 3.1), m.current, m.body.masses).y(), 6.5, 1e-9);
  EXPECT_NEAR(mapper.toRest(Eigen::Vector3d(5.3, 1.5 - 3.0, 3.1), m.current, m.body.masses).y(), 1.5, 1e-9);
}

TEST(RestMapper, RemovedParticlesTakeNoPart) {
  // Particles of zero mass (an excision's) may be anywhere: they must not pull the map.
  Moved m = affinelyMoved(Eigen::Matrix3d::Identity(), Eigen::Vector3d(0, 0, -2));
  for (std::size_t p = 0; p < m.body.particleCount(); ++p)
    if (m.body.restPositions[p].x() < 3.5) {
      m.body.masses[p] = 0.0;
      m.current[p] = Eigen::Vector3d(100, 100, 100);
    }
  RestMapper mapper(1.0);
  mapper.update(m.body.restPositions, m.current, m.body.masses);
  const Eigen::Vector3d rest(4.5, 4.0, 3.0);
  EXPECT_LT((mapper.toRest(rest + Eigen::Vector3d(0, 0, -2), m.current, m.body.masses) - rest).norm(), 1e-9);
}

} // namespace
} // namespace incise::engine
