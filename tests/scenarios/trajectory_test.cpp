// Trajectory interpolation, clamping, orientation, sweep subdivision and reach.
#include "incise/scenarios/trajectory.h"

#include <cmath>
#include <stdexcept>

#include <gtest/gtest.h>

namespace {
constexpr double kPi = 3.14159265358979323846;
}

using namespace incise::scenarios;
using Eigen::Vector3d;

namespace {

Keyframe key(double t, Vector3d tip, Vector3d direction = {0, 0, -1}, Vector3d normal = {0, 1, 0}) {
  Keyframe k;
  k.t = t;
  k.tip = tip;
  k.direction = direction;
  k.normal = normal;
  return k;
}

void expectNear(const Vector3d& a, const Vector3d& b, double eps = 1e-9) {
  EXPECT_NEAR((a - b).norm(), 0.0, eps) << "got (" << a.transpose() << "), expected (" << b.transpose() << ")";
}

} // namespace

TEST(Trajectory, LinearInterpolatesAndClamps) {
  const Trajectory tr({key(1, {0, 0, 0}), key(3, {10, 0, -4})}, Interpolation::Linear, BladeEdge::fromLength(20));
  expectNear(tr.poseAt(2).tip, {5, 0, -2});
  expectNear(tr.poseAt(2).heel, {5, 0, 18}); // heel = tip - 20 * direction
  expectNear(tr.poseAt(1.5).tip, {2.5, 0, -1});
  // Clamped outside [1, 3].
  expectNear(tr.poseAt(-5).tip, {0, 0, 0});
  expectNear(tr.poseAt(0.999).tip, {0, 0, 0});
  expectNear(tr.poseAt(100).tip, {10, 0, -4});
  EXPECT_DOUBLE_EQ(tr.startTime(), 1.0);
  EXPECT_DOUBLE_EQ(tr.endTime(), 3.0);
}

TEST(Trajectory, SingleKeyframeIsConstant) {
  const Trajectory tr({key(0, {1, 2, 3})}, Interpolation::Smooth, BladeEdge::fromLength(5));
  expectNear(tr.poseAt(-1).tip, {1, 2, 3});
  expectNear(tr.poseAt(7).heel, {1, 2, 8});
}

TEST(Trajectory, SmoothPassesThroughKeyframesWithLimitedTangents) {
  const std::vector<double> times{0, 1, 2};
  const std::vector<Vector3d> pts{{0, 0, 0}, {1, 1, 0}, {2, 0, 0}};
  for (std::size_t k = 0; k < 3; ++k)
    expectNear(interpolateTrack(times, pts, Interpolation::Smooth, times[k]), pts[k]);
  // x: tangents 1 (one-sided) and 1 (Catmull-Rom) -> linear, 0.5.
  // y: tangent 1 at t = 0, 0 at the turning point t = 1 ->
  //    h10(0.5) * 1 + h01(0.5) * 1 = 0.125 + 0.5.
  expectNear(interpolateTrack(times, pts, Interpolation::Smooth, 0.5), {0.5, 0.625, 0});
  // Linear for comparison.
  expectNear(interpolateTrack(times, pts, Interpolation::Linear, 0.5), {0.5, 0.5, 0});
}

TEST(Trajectory, SmoothTwoPointTrackIsLinear) {
  const std::vector<double> times{0, 2};
  const std::vector<Vector3d> pts{{0, 0, 0}, {4, -2, 8}};
  for (double t : {0.1, 0.7, 1.3, 1.9})
    expectNear(interpolateTrack(times, pts, Interpolation::Smooth, t), pts[1] * (t / 2), 1e-12);
}

TEST(Trajectory, SmoothNeverGoesBelowItsDeepestKeyframe) {
  // Plunge to -4, travel at -4, withdraw: plain Catmull-Rom would dip below -4 after the plunge.
  const Trajectory tr({key(0, {0, 0, 8}), key(1, {0, 0, -4}), key(1.1, {1, 0, -4}), key(5, {40, 0, -4}),
                       key(6, {40, 0, 8})},
                      Interpolation::Smooth, BladeEdge::fromLength(20));
  double lowest = 1e9;
  for (int i = 0; i <= 6000; ++i)
    lowest = std::min(lowest, tr.poseAt(i * 0.001).tip.z());
  EXPECT_GE(lowest, -4.0 - 1e-12);
  EXPECT_NEAR(lowest, -4.0, 1e-12);
}

TEST(Trajectory, OrientationIsNormalisedAndOrthogonalised) {
  // Direction not unit, normal 30 degrees off perpendicular.
  const Trajectory tr({key(0, {0, 0, 0}, {0, 0, -3}, {0, 1, -std::tan(kPi / 6)})}, Interpolation::Linear,
                      BladeEdge::fromLength(10));
  const BladePose p = tr.poseAt(0);
  EXPECT_NEAR(p.normal.norm(), 1.0, 1e-12);
  EXPECT_NEAR(p.normal.dot(p.tip - p.heel), 0.0, 1e-12);
  expectNear(p.normal, {0, 1, 0});
  EXPECT_NEAR((p.tip - p.heel).norm(), 10.0, 1e-12);
  expectNear(tr.keyframes()[0].direction, {0, 0, -1});
}

TEST(Trajectory, OrientationSlerps) {
  const Trajectory tr({key(0, {0, 0, 0}, {0, 0, -1}, {0, 1, 0}), key(1, {0, 0, 0}, {0, 0, -1}, {1, 0, 0})},
                      Interpolation::Linear, BladeEdge::fromLength(10));
  const double s = std::sqrt(0.5);
  expectNear(tr.poseAt(0.5).normal, {s, s, 0});
  expectNear(tr.poseAt(0.5).heel, {0, 0, 10});
  // A quarter of the way: 22.5 degrees.
  expectNear(tr.poseAt(0.25).normal, {std::sin(kPi / 8), std::cos(kPi / 8), 0});
}

TEST(Trajectory, CustomEdgeInBladePlane) {
  BladeEdge edge;
  edge.heel = {-10, 2};
  edge.tip = {0, 1};
  // e1 = direction (0, 0, -1), e3 = normal (0, 1, 0), e2 = e3 x e1 = (-1, 0, 0).
  const Trajectory tr({key(0, {5, 5, 5})}, Interpolation::Linear, edge);
  expectNear(tr.poseAt(0).tip, {4, 5, 5});
  expectNear(tr.poseAt(0).heel, {3, 5, 15});
}

TEST(Trajectory, RotationAngles) {
  Vector3d d, n;
  rotationToBlade({0, 0, 0}, d, n);
  expectNear(d, {0, 0, -1});
  expectNear(n, {0, 1, 0});
  rotationToBlade({0, 0, 90}, d, n);
  expectNear(d, {0, 0, -1});
  expectNear(n, {-1, 0, 0});
  rotationToBlade({90, 0, 0}, d, n); // about x: -z -> +y, +y -> +z
  expectNear(d, {0, 1, 0});
  expectNear(n, {0, 0, 1});
}

TEST(Trajectory, RejectsBadInput) {
  EXPECT_THROW(Trajectory({}, Interpolation::Linear, BladeEdge{}), std::invalid_argument);
  EXPECT_THROW(Trajectory({key(1, {0, 0, 0}), key(1, {1, 0, 0})}, Interpolation::Linear, BladeEdge{}),
               std::invalid_argument);
  EXPECT_THROW(Trajectory({key(0, {0, 0, 0}, {0, 0, 0})}, Interpolation::Linear, BladeEdge{}),
               std::invalid_argument);
  EXPECT_THROW(Trajectory({key(0, {0, 0, 0}, {0, 0, -1}, {0, 0, 2})}, Interpolation::Linear, BladeEdge{}),
               std::invalid_argument);
  EXPECT_THROW(Trajectory({key(0, {0, 0, 0})}, Interpolation::Linear, BladeEdge::fromLength(0)),
               std::invalid_argument);
  EXPECT_THROW(interpolateTrack({}, {}, Interpolation::Linear, 0), std::invalid_argument);
}

TEST(Trajectory, SweepSubdividesToMaxLength) {
  const Trajectory tr({key(0, {0, 0, -4}), key(1, {10, 0, -4})}, Interpolation::Linear, BladeEdge::fromLength(20));
  const auto quads = tr.sweep(0, 1, 1.0);
  ASSERT_EQ(quads.size(), 10u);
  for (std::size_t i = 0; i < quads.size(); ++i) {
    const EdgeQuad& q = quads[i];
    EXPECT_LE((q.corners[2] - q.corners[1]).norm(), 1.0 + 1e-12); // tip travel
    EXPECT_LE((q.corners[3] - q.corners[0]).norm(), 1.0 + 1e-12); // heel travel
    expectNear(q.corners[0], tr.poseAt(q.t0).heel);
    expectNear(q.corners[1], tr.poseAt(q.t0).tip);
    expectNear(q.corners[2], tr.poseAt(q.t1).tip);
    expectNear(q.corners[3], tr.poseAt(q.t1).heel);
    if (i > 0) {
      EXPECT_DOUBLE_EQ(q.t0, quads[i - 1].t1);
      expectNear(q.corners[1], quads[i - 1].corners[2]);
    }
  }
  EXPECT_DOUBLE_EQ(quads.front().t0, 0.0);
  EXPECT_DOUBLE_EQ(quads.back().t1, 1.0);
  EXPECT_EQ(tr.sweep(0, 1, 2.5).size(), 4u); // ceil(10 / 2.5)
  EXPECT_EQ(tr.sweep(0.3, 0.3, 1.0).size(), 0u);
  EXPECT_THROW(tr.sweep(1, 0, 1.0), std::invalid_argument);
  EXPECT_THROW(tr.sweep(0, 1, 0.0), std::invalid_argument);
}

TEST(Trajectory, SweepBreaksAtKeyframesAndBoundsRotation) {
  // The blade turns 90 degrees about its tip while the tip moves 1 mm: the heel travels a
  // quarter circle of radius 20 (31.4 mm), so the heel sets the subdivision.
  const Trajectory tr({key(0, {0, 0, 0}, {0, 0, -1}, {0, 1, 0}), key(1, {1, 0, 0}, {1, 0, 0}, {0, 1, 0}),
                       key(2, {2, 0, 0}, {1, 0, 0}, {0, 1, 0})},
                      Interpolation::Linear, BladeEdge::fromLength(20));
  const auto quads = tr.sweep(0.5, 2, 0.5);
  bool hasBreak = false;
  for (const EdgeQuad& q : quads) {
    EXPECT_LE((q.corners[3] - q.corners[0]).norm(), 0.5 + 1e-12);
    EXPECT_LE((q.corners[2] - q.corners[1]).norm(), 0.5 + 1e-12);
    hasBreak = hasBreak || q.t1 == 1.0;
  }
  EXPECT_TRUE(hasBreak);
  EXPECT_GE(quads.size(), 30u);
  // The second piece is a straight 1 mm slide: two quads of 0.5 mm.
  std::size_t after = 0;
  for (const EdgeQuad& q : quads)
    after += q.t0 >= 1.0 ? 1 : 0;
  EXPECT_EQ(after, 2u);
}

TEST(Trajectory, ReachBoxHoldsTheEdge) {
  const Trajectory tr({key(0, {-20, 0, 8}), key(1, {-20, 0, -4}), key(5, {20, 0, -4}), key(6, {20, 0, 8})},
                      Interpolation::Linear, BladeEdge::fromLength(20));
  const Aabb box = tr.reachBox();
  expectNear(box.min, {-20.25, -0.25, -4.25});
  expectNear(box.max, {20.25, 0.25, 28.25});
  for (int i = 0; i <= 600; ++i) {
    const BladePose p = tr.poseAt(i * 0.01);
    EXPECT_TRUE(box.contains(p.tip));
    EXPECT_TRUE(box.contains(p.heel));
  }
}

TEST(Aabb, UnionAndInflate) {
  Aabb box = Aabb::empty();
  EXPECT_TRUE(box.isEmpty());
  box.extend(Vector3d(1, 2, 3));
  box.extend(Vector3d(-1, 0, 5));
  EXPECT_FALSE(box.isEmpty());
  const Aabb big = box.inflated(1);
  expectNear(big.min, {-2, -1, 2});
  expectNear(big.max, {2, 3, 6});
  EXPECT_TRUE(big.contains({2, 3, 6}));
  EXPECT_FALSE(big.contains({2.1, 3, 6}));
}
