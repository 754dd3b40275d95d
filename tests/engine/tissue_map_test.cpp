#include "incise/engine/tissue_map.h"

#include <cmath>
#include <random>

#include <gtest/gtest.h>

#include "incise/base/error.h"

using namespace incise::engine;

namespace {

/// A lattice field owning its values.
struct Field {
  std::array<int, 3> dims;
  std::vector<float> values;
  std::vector<std::uint8_t> labels;
  std::array<double, 12> m{1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0};
  LatticeFieldView view() const {
    LatticeFieldView v;
    v.dims = dims;
    v.values = values.data();
    v.labels = labels.empty() ? nullptr : labels.data();
    v.indexToWorld = m;
    return v;
  }
};

void expectValid(const TissueMap& map) {
  const MapValidation v = map.validate();
  std::string all;
  for (const auto& p : v.problems)
    all += p + "\n";
  EXPECT_TRUE(v.cgalValid) << all;
  EXPECT_TRUE(v.closed) << all;
  EXPECT_TRUE(v.manifold) << all;
  EXPECT_TRUE(v.noDuplicateVertices) << all;
  EXPECT_TRUE(v.orbitCountsMatch) << all;
  EXPECT_TRUE(v.positiveVolumes) << all;
  EXPECT_TRUE(v.outward) << all;
  EXPECT_LT(v.massRelativeError, 1e-9);
}

/// Signed distance of a sphere (positive inside), sampled at spacing h around the origin.
Field sphereField(double radius, double h) {
  Field f;
  const int n = int(std::ceil((radius + 3 * h) / h));
  f.dims = {2 * n + 1, 2 * n + 1, 2 * n + 1};
  f.m = {h, 0, 0, -n * h, 0, h, 0, -n * h, 0, 0, h, -n * h};
  f.values.resize(std::size_t(f.dims[0]) * f.dims[1] * f.dims[2]);
  for (int z = 0; z < f.dims[2]; ++z)
    for (int y = 0; y < f.dims[1]; ++y)
      for (int x = 0; x < f.dims[0]; ++x) {
        const double px = (x - n) * h, py = (y - n) * h, pz = (z - n) * h;
        f.values[x + f.dims[0] * (y + f.dims[1] * z)] =
            float(radius - std::sqrt(px * px + py * py + pz * pz));
      }
  return f;
}

/// Lattice of dims whose corner values take the sign given by the bits of @p pattern
/// (bit i for sample i), with random magnitudes so ambiguous faces go both ways.
Field patternField(std::array<int, 3> dims, std::uint32_t pattern, std::mt19937& rng) {
  Field f;
  f.dims = dims;
  std::uniform_real_distribution<float> mag(0.05f, 1.0f);
  const int n = dims[0] * dims[1] * dims[2];
  for (int i = 0; i < n; ++i)
    f.values.push_back((pattern >> i & 1) ? mag(rng) : -mag(rng));
  return f;
}

} // namespace

TEST(TissueMap, FullLatticeIsHexahedra) {
  Field f;
  f.dims = {4, 3, 2};
  f.values.assign(24, 1.0f);
  const TissueMap map = TissueMap::fromLattice(f.view(), MeshOptions{});
  const MapCounts c = map.counts();
  EXPECT_EQ(c.cells, 6u);
  EXPECT_EQ(c.darts, 6u * 48u);
  EXPECT_EQ(c.vertices, 24u);
  EXPECT_EQ(c.edges, std::size_t(3 * 3 * 2 + 4 * 2 * 2 + 4 * 3 * 1));
  EXPECT_EQ(c.faces, std::size_t(4 * 2 * 1 + 3 * 3 * 1 + 3 * 2 * 2)); // x-, y- and z-normal faces
  expectValid(map);
  EXPECT_NEAR(map.totalCellVolume(), 6.0, 1e-12);
  EXPECT_NEAR(map.totalMass(), 6.0 * Material{}.density, 1e-15);
  const SurfaceMesh s = map.boundary();
  EXPECT_EQ(s.triangles.size(), 2u * (2 * (3 * 2) + 2 * (3 * 1) + 2 * (2 * 1)));
  EXPECT_NEAR(s.area(), 2.0 * (6 + 3 + 2), 1e-12);
  EXPECT_NEAR(s.enclosedVolume(), 6.0, 1e-12);
  // Every interior lattice edge sums to the material's edge stiffness; boundary edges less.
  EXPECT_NEAR(map.totalEdgeStiffness(), 6 * 12 / 4.0 * Material{}.edgeStiffness, 1e-12);
}

TEST(TissueMap, EveryCubeConfigurationAlone) {
  std::mt19937 rng(7);
  for (std::uint32_t pattern = 1; pattern < 256; ++pattern) {
    SCOPED_TRACE("pattern " + std::to_string(pattern));
    const Field f = patternField({2, 2, 2}, pattern, rng);
    const TissueMap map = TissueMap::fromLattice(f.view(), MeshOptions{});
    expectValid(map);
    const SurfaceMesh s = map.boundary();
    EXPECT_NEAR(s.enclosedVolume(), map.totalCellVolume(), 1e-9);
  }
}

TEST(TissueMap, EveryConfigurationBesideEveryNeighbour) {
  // Two cubes sharing a face, along each axis: all 2^12 sign patterns of the 12 samples.
  std::mt19937 rng(11);
  const std::array<std::array<int, 3>, 3> shapes{{{3, 2, 2}, {2, 3, 2}, {2, 2, 3}}};
  for (const auto& dims : shapes)
    for (std::uint32_t pattern = 1; pattern < 4096; ++pattern) {
      const Field f = patternField(dims, pattern, rng);
      const TissueMap map = TissueMap::fromLattice(f.view(), MeshOptions{});
      const MapValidation v = map.validate();
      ASSERT_TRUE(v.ok()) << "dims " << dims[0] << dims[1] << dims[2] << " pattern " << pattern
                          << ": " << (v.problems.empty() ? "" : v.problems.front());
      const SurfaceMesh s = map.boundary();
      ASSERT_NEAR(s.enclosedVolume(), map.totalCellVolume(), 1e-9);
    }
}

TEST(TissueMap, SphereAreaAndVolumeWithinOnePercent) {
  const double r = 20.0;
  const Field f = sphereField(r, 1.0);
  const TissueMap map = TissueMap::fromLattice(f.view(), MeshOptions{});
  expectValid(map);
  const SurfaceMesh s = map.boundary();
  const double area = 4 * M_PI * r * r, volume = 4.0 / 3.0 * M_PI * r * r * r;
  EXPECT_NEAR(s.area() / area, 1.0, 0.01);
  EXPECT_NEAR(s.enclosedVolume() / volume, 1.0, 0.01);
  EXPECT_NEAR(map.totalCellVolume(), s.enclosedVolume(), 1e-6 * volume);
  EXPECT_NEAR(map.totalMass(), Material{}.density * s.enclosedVolume(), 1e-9 * map.totalMass());
  for (const auto& p : s.positions)
    EXPECT_NEAR(p.norm(), r, 0.05);
}

TEST(TissueMap, ObliqueShearedLatticeKeepsPositiveVolumes) {
  Field f = sphereField(6.0, 1.0);
  // Rotation about z by 30 degrees, then a shear, then a mirror in x: det < 0.
  const double c = std::cos(M_PI / 6), s = std::sin(M_PI / 6);
  f.m = {-c, -s, 0.2, 1, s, c, 0, 2, 0, 0, 1.5, 3};
  const TissueMap map = TissueMap::fromLattice(f.view(), MeshOptions{});
  expectValid(map);
  // Wound outward in world space although the matrix mirrors: the enclosed volume is the
  // cells' volume, positive, and the same as the unmirrored ball's.
  const double enclosed = map.boundary().enclosedVolume();
  EXPECT_GT(enclosed, 0);
  EXPECT_NEAR(enclosed, map.totalCellVolume(), 1e-9 * map.totalCellVolume());
  const Field plain = sphereField(6.0, 1.0);
  const double det = -c * c * 1.5 - (-s) * (s * 1.5) + 0.2 * 0; // det of the linear part above
  EXPECT_NEAR(enclosed, TissueMap::fromLattice(plain.view(), MeshOptions{}).totalCellVolume() * std::abs(det),
              1e-6 * enclosed);
}

TEST(TissueMap, TissueLabelsGiveCellMaterials) {
  Field f;
  f.dims = {3, 2, 2};
  f.values.assign(12, 1.0f);
  f.labels = {0, 0, 1, 0, 0, 1, 0, 0, 1, 0, 0, 1};
  MeshOptions o;
  o.materials.resize(2);
  o.materials[1].density = 2e-3;
  const TissueMap map = TissueMap::fromLattice(f.view(), o);
  const BodyDef b = map.body();
  ASSERT_EQ(b.cellCount(), 2u);
  EXPECT_EQ(b.cellTissue[0], 0);
  EXPECT_EQ(b.cellTissue[1], 0); // tie between labels 0 and 1: the lower wins
  EXPECT_NEAR(map.totalMass(), 2 * Material{}.density, 1e-15);
}

TEST(TissueMap, BodyListsDistinctParticlesPerCell) {
  Field f;
  f.dims = {3, 3, 3};
  f.values.assign(27, 1.0f);
  const BodyDef b = TissueMap::fromLattice(f.view(), MeshOptions{}).body();
  ASSERT_EQ(b.cellCount(), 8u);
  for (std::size_t c = 0; c < 8; ++c)
    EXPECT_EQ(b.cellOffsets[c + 1] - b.cellOffsets[c], 8u);
  EXPECT_EQ(b.edges.size(), 54u);
  for (const auto& e : b.edges)
    EXPECT_NEAR((b.restPositions[e[0]] - b.restPositions[e[1]]).norm(), 1.0, 1e-12);
}

TEST(TissueMap, EmptyOrTinyFieldIsAnInputError) {
  Field f;
  f.dims = {3, 3, 3};
  f.values.assign(27, -1.0f);
  EXPECT_THROW(TissueMap::fromLattice(f.view(), MeshOptions{}), incise::InputError);
  f.dims = {1, 3, 9};
  EXPECT_THROW(TissueMap::fromLattice(f.view(), MeshOptions{}), incise::InputError);
}

TEST(TissueMap, CornerValuesOnTheIsoValueMakeNoDuplicateVertices) {
  Field f;
  f.dims = {4, 4, 4};
  f.values.assign(64, 0.0f);
  for (int z = 1; z < 3; ++z)
    for (int y = 1; y < 3; ++y)
      for (int x = 1; x < 3; ++x)
        f.values[x + 4 * (y + 4 * z)] = 1.0f;
  const TissueMap map = TissueMap::fromLattice(f.view(), MeshOptions{});
  expectValid(map);
}
