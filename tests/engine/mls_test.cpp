#include "incise/engine/mls.h"

#include <cmath>

#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include "incise/engine/lattice_body.h"

namespace incise::engine {
namespace {

std::vector<Eigen::Vector3d> mapped(const BodyDef& body, const Eigen::Matrix3d& a,
                                    const Eigen::Vector3d& t) {
  std::vector<Eigen::Vector3d> x;
  for (const auto& r : body.restPositions) x.push_back(a * r + t);
  return x;
}

TEST(Mls, RigidMotionGivesTheRotationAndNoStrain) {
  const BodyDef body = makeLatticeBody({3, 3, 3}, 1.0);
  const MlsModel mls(body);
  const Eigen::Matrix3d r = Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  std::vector<Eigen::Matrix3d> f;
  mls.deformationGradients(mapped(body, r, {5, -2, 1}), f);
  for (const auto& fi : f) EXPECT_LT((fi - r).norm(), 1e-10);
  std::vector<double> e;
  mls.greenStrain(mapped(body, r, {5, -2, 1}), e);
  for (double ei : e) EXPECT_LT(ei, 1e-10);
}

TEST(Mls, AffineStretchIsExactAtBoundaryParticlesToo) {
  const BodyDef body = makeLatticeBody({2, 2, 2}, 2.0);
  const MlsModel mls(body);
  EXPECT_EQ(mls.clampedParticles(), 0u);
  const Eigen::Matrix3d a = Eigen::Vector3d(1.1, 1.0, 0.9).asDiagonal();
  std::vector<double> e;
  mls.greenStrain(mapped(body, a, Eigen::Vector3d::Zero()), e);
  const double expected = 0.5 * std::sqrt(std::pow(1.21 - 1, 2) + std::pow(0.81 - 1, 2));
  for (double ei : e) EXPECT_NEAR(ei, expected, 1e-10);
}

TEST(Mls, CollinearNeighboursAreClampedAndStayFinite) {
  BodyDef body;
  body.restPositions = {{0, 0, 0}, {1, 0, 0}, {2, 0, 0}};
  body.masses = {1, 1, 1};
  body.edges = {{0, 1}, {1, 2}};
  const MlsModel mls(body);
  EXPECT_EQ(mls.clampedParticles(), 3u);
  std::vector<Eigen::Matrix3d> f;
  mls.deformationGradients({{0, 0, 0}, {2, 0, 0}, {4, 0, 0}}, f);
  for (const auto& fi : f) {
    ASSERT_TRUE(fi.allFinite());
    EXPECT_NEAR(fi(0, 0), 2.0, 1e-12);
    // The unseen directions read as unstretched.
    EXPECT_NEAR(fi(1, 1), 1.0, 1e-12);
    EXPECT_NEAR(fi(2, 2), 1.0, 1e-12);
  }
}

TEST(Mls, StrainDoesNotCrossACut) {
  const BodyDef whole = makeLatticeBody({4, 2, 2}, 1.0);
  TopologyChange change;
  const BodyDef cut = cutBodyAlongPlane(whole, {2, 0, 0}, {1, 0, 0}, &change);
  const MlsModel mls(cut);
  // Move the positive side far away rigidly: no particle should feel it.
  std::vector<Eigen::Vector3d> x = cut.restPositions;
  std::vector<std::uint8_t> positive(cut.particleCount(), 0);
  for (std::size_t c = 0; c < cut.cellCount(); ++c) {
    Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
    for (std::uint32_t k = cut.cellOffsets[c]; k < cut.cellOffsets[c + 1]; ++k)
      centroid += cut.restPositions[cut.cellParticles[k]] / 8.0;
    if (centroid.x() > 2)
      for (std::uint32_t k = cut.cellOffsets[c]; k < cut.cellOffsets[c + 1]; ++k)
        positive[cut.cellParticles[k]] = 1;
  }
  for (std::size_t p = 0; p < x.size(); ++p)
    if (positive[p]) x[p] += Eigen::Vector3d(10, 0, 0);
  std::vector<double> e;
  mls.greenStrain(x, e);
  for (double ei : e) EXPECT_LT(ei, 1e-10);
}

TEST(PseudoInverse, ClampsTheNullDirection) {
  int clamped = -1;
  const Eigen::Matrix3d a = Eigen::Vector3d(2.0, 4.0, 0.0).asDiagonal();
  const Eigen::Matrix3d inv = pseudoInverseSymmetric(a, 1e-6, &clamped);
  EXPECT_EQ(clamped, 1);
  EXPECT_NEAR(inv(0, 0), 0.5, 1e-14);
  EXPECT_NEAR(inv(1, 1), 0.25, 1e-14);
  EXPECT_NEAR(inv(2, 2), 0.0, 1e-14);
  EXPECT_EQ(pseudoInverseSymmetric(Eigen::Matrix3d::Zero(), 1e-6, &clamped), Eigen::Matrix3d::Zero());
  EXPECT_EQ(clamped, 3);
}

TEST(EmbedPoint, ReproducesAffineMotionAndSumsToOne) {
  const BodyDef body = makeLatticeBody({1, 1, 1}, 2.0);
  std::vector<std::uint32_t> ids;
  for (std::uint32_t p = 0; p < 8; ++p) ids.push_back(p);
  const Eigen::Vector3d point(0.3, 1.1, 1.7);
  const PointEmbedding emb = embedPoint(point, ids, body.restPositions);
  double sum = 0.0;
  for (double c : emb.coefficients) sum += c;
  EXPECT_NEAR(sum, 1.0, 1e-12);
  Eigen::Matrix3d a;
  a << 1.1, 0.2, 0.0, -0.1, 0.9, 0.3, 0.0, 0.1, 1.2;
  const Eigen::Vector3d t(3, 4, 5);
  EXPECT_LT((evaluateEmbedding(emb, mapped(body, a, t)) - (a * point + t)).norm(), 1e-10);
}

TEST(EmbedPoint, OnATriangleIsBarycentric) {
  const std::vector<Eigen::Vector3d> rest{{0, 0, 0}, {1, 0, 0}, {0, 1, 0}};
  const PointEmbedding emb = embedPoint({0.25, 0.25, 0}, {0, 1, 2}, rest);
  const std::vector<Eigen::Vector3d> x{{0, 0, 1}, {2, 0, 1}, {0, 2, 1}};
  EXPECT_LT((evaluateEmbedding(emb, x) - Eigen::Vector3d(0.5, 0.5, 1)).norm(), 1e-10);
}

} // namespace
} // namespace incise::engine
