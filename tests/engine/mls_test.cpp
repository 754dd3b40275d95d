#include "incise/engine/mls.h"

#include <cmath>

#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include "incise/engine/lattice_body.h"
#include "incise/engine/lattice_field.h"
#include "incise/engine/tissue_map.h"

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

/// The body the mesher makes of a ball of radius 6 mm sampled at 1 mm: its surface particles
/// sit on lattice edges at arbitrary fractions, so their neighbourhoods are irregular, some
/// flat and some with very short edges.
BodyDef meshedBall() {
  const int n = 9;
  const double h = 1.0;
  std::vector<float> values;
  for (int z = -n; z <= n; ++z)
    for (int y = -n; y <= n; ++y)
      for (int x = -n; x <= n; ++x)
        values.push_back(float(6.0 - std::sqrt(double(x * x + y * y + z * z)) * h));
  LatticeFieldView v;
  v.dims = {2 * n + 1, 2 * n + 1, 2 * n + 1};
  v.values = values.data();
  v.indexToWorld = {h, 0, 0, -n * h, 0, h, 0, -n * h, 0, 0, h, -n * h};
  return TissueMap::fromLattice(v, MeshOptions{}).body();
}

TEST(Mls, RigidMotionOfAMeshedBallGivesNoStrainAtAnyParticle) {
  const BodyDef body = meshedBall();
  const MlsModel mls(body);
  const double angle = 30.0 * M_PI / 180.0;
  const Eigen::Matrix3d r = Eigen::AngleAxisd(angle, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  const std::vector<Eigen::Vector3d> x = mapped(body, r, {12, -7, 3});
  std::vector<Eigen::Matrix3d> f;
  mls.deformationGradients(x, f);
  std::vector<double> e;
  mls.greenStrain(x, e);
  for (std::size_t p = 0; p < e.size(); ++p) {
    EXPECT_LT(e[p], 1e-9) << "particle " << p << " (rank " << mls.rank(p) << ")";
    if (mls.rank(p) > 0) {
      EXPECT_LT((f[p] - r).norm(), 1e-9) << "particle " << p;
    }
  }
}

TEST(Mls, UniformStretchOfAMeshedBallGivesTheAnalyticGreenStrain) {
  const BodyDef body = meshedBall();
  const MlsModel mls(body);
  const Eigen::Matrix3d a = Eigen::Vector3d(1.1, 1.0, 1.0).asDiagonal();
  const Eigen::Matrix3d analytic = 0.5 * (a.transpose() * a - Eigen::Matrix3d::Identity()); // 0.105 along x
  std::vector<Eigen::Matrix3d> f;
  mls.deformationGradients(mapped(body, a, {1, 2, 3}), f);
  std::vector<double> e;
  mls.greenStrain(mapped(body, a, {1, 2, 3}), e);
  std::size_t full = 0;
  for (std::size_t p = 0; p < f.size(); ++p) {
    const Eigen::Matrix3d green = 0.5 * (f[p].transpose() * f[p] - Eigen::Matrix3d::Identity());
    if (mls.rank(p) == 3) {
      ++full;
      EXPECT_LT((green - analytic).norm(), 1e-9) << "particle " << p;
      EXPECT_NEAR(e[p], 0.105, 1e-9) << "particle " << p;
      continue;
    }
    // Within the directions the neighbours span, the strain is the analytic one.
    const Eigen::MatrixXd span = mls.frame(p).leftCols(mls.rank(p));
    EXPECT_LT((span.transpose() * (green - analytic) * span).norm(), 1e-9) << "particle " << p;
    EXPECT_LE(e[p], 0.105 + 1e-9) << "particle " << p;
  }
  EXPECT_GT(full, f.size() / 2);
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

TEST(Mls, RigidMotionOfFlatAndLinearNeighbourhoodsGivesTheRotation) {
  // A 3 x 3 grid in the plane z = 0 (every neighbourhood flat) and a line (collinear).
  BodyDef body;
  for (int j = 0; j < 3; ++j)
    for (int i = 0; i < 3; ++i) body.restPositions.push_back({2.0 * i, 1.5 * j, 0});
  for (int j = 0; j < 3; ++j)
    for (int i = 0; i < 3; ++i) {
      const std::uint32_t p = std::uint32_t(3 * j + i);
      if (i < 2) body.edges.push_back({p, p + 1});
      if (j < 2) body.edges.push_back({p, p + 3});
    }
  for (int i = 0; i < 3; ++i) body.restPositions.push_back({10.0 + i, 1, 1});
  body.edges.push_back({9, 10});
  body.edges.push_back({10, 11});
  body.masses.assign(body.restPositions.size(), 1.0);
  const MlsModel mls(body);
  ASSERT_EQ(mls.clampedParticles(), body.particleCount());
  const Eigen::Matrix3d r =
      Eigen::AngleAxisd(30.0 * M_PI / 180.0, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  std::vector<Eigen::Matrix3d> f;
  mls.deformationGradients(mapped(body, r, {4, -3, 2}), f);
  std::vector<double> e;
  mls.greenStrain(mapped(body, r, {4, -3, 2}), e);
  for (std::size_t p = 0; p < f.size(); ++p) {
    // A line says nothing of the turn about itself: there F takes the line to its image and
    // is a rotation; a plane fixes the whole rotation.
    if (mls.rank(p) == 1) {
      EXPECT_LT((f[p] * mls.frame(p).col(0) - r * mls.frame(p).col(0)).norm(), 1e-12) << "particle " << p;
      EXPECT_LT((f[p].transpose() * f[p] - Eigen::Matrix3d::Identity()).norm(), 1e-12) << "particle " << p;
    } else {
      EXPECT_LT((f[p] - r).norm(), 1e-12) << "particle " << p << " (rank " << mls.rank(p) << ")";
    }
    EXPECT_LT(e[p], 1e-12) << "particle " << p;
  }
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
