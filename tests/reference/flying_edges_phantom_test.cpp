// The mesher against VTK's vtkFlyingEdges3D on built-in phantoms and small synthetic lattices
// (no shared data needed): the same comparison as the real-data suite, plus lattices chosen to
// stress ambiguous faces and a mirrored index->world map.
#include <cmath>
#include <random>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "flying_edges_compare.h"

using namespace incise;

namespace {

void comparePhantom(const std::string& spec, float iso) {
  const reference::LoadedField l = reference::loadField(spec);
  const reference::FlyingEdgesComparison c = reference::compareWithFlyingEdges(l.view(), iso);
  reference::expectAgreement(spec, iso, c);
  reference::expectWholeSurfaceAgreement(spec, iso, c);
}

/// A lattice owning its values; the outer layer is left outside so the surface closes.
struct Lattice {
  std::array<int, 3> dims{0, 0, 0};
  std::array<double, 12> m{1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0};
  std::vector<float> values;
  engine::LatticeFieldView view() const {
    engine::LatticeFieldView v;
    v.dims = dims;
    v.indexToWorld = m;
    v.values = values.data();
    return v;
  }
};

/// Uniform noise in [-1, 1] inside a border of -1: every marching-cubes configuration,
/// ambiguous faces decided both ways, many joined.
Lattice noiseLattice(int n, unsigned seed) {
  Lattice l;
  l.dims = {n, n, n};
  l.values.resize(std::size_t(n) * n * n);
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  for (int z = 0; z < n; ++z)
    for (int y = 0; y < n; ++y)
      for (int x = 0; x < n; ++x) {
        const bool border = x == 0 || y == 0 || z == 0 || x == n - 1 || y == n - 1 || z == n - 1;
        l.values[std::size_t(x) + std::size_t(n) * (y + std::size_t(n) * z)] = border ? -1.0f : u(rng);
      }
  return l;
}

/// Signed distance of a ball of radius r (positive inside) on an n^3 lattice of step h mm.
Lattice ballLattice(int n, double h, double r) {
  Lattice l;
  l.dims = {n, n, n};
  const double c = 0.5 * (n - 1) + 0.17; // off-centre: crossings fall everywhere along edges
  l.m = {h, 0, 0, -c * h, 0, h, 0, -c * h, 0, 0, h, -c * h};
  for (int z = 0; z < n; ++z)
    for (int y = 0; y < n; ++y)
      for (int x = 0; x < n; ++x)
        l.values.push_back(float(r - h * std::sqrt((x - c) * (x - c) + (y - c) * (y - c) + (z - c) * (z - c))));
  return l;
}

} // namespace

TEST(FlyingEdgesPhantom, Sphere) { comparePhantom("phantom:sphere", 500.0f); }

// The skin pad at 1 mm (the default 0.5 mm is 8x the cells; the benchmark meshes that one).
TEST(FlyingEdgesPhantom, SkinPad) { comparePhantom("phantom:skin-pad?spacing=1", -500.0f); }

// Integer samples equal to the iso value are outside for both (value > iso is inside), and
// the mesher's crossings next to them sit at the 1e-3 clamp.
TEST(FlyingEdgesPhantom, SamplesOnTheIsoValue) {
  Lattice l = ballLattice(14, 1.0, 4.6);
  for (float& v : l.values)
    v = std::round(4.0f * v); // many samples exactly 0
  const reference::FlyingEdgesComparison c = reference::compareWithFlyingEdges(l.view(), 0.0f);
  reference::expectAgreement("rounded ball", 0.0f, c);
  reference::expectWholeSurfaceAgreement("rounded ball", 0.0f, c);
  EXPECT_GT(c.ourClamped, 0u) << "the lattice was meant to exercise the clamp";
}

// A mirrored, sheared and anisotropic index->world map (as a left-handed NRRD or a gantry
// tilt gives) must not change the comparison.
TEST(FlyingEdgesPhantom, MirroredShearedLattice) {
  Lattice l = ballLattice(16, 1.0, 5.3);
  l.m = {0.9, 0, 0.2, -7, 0, -1.1, 0, 8, 0, 0, 1.6, -12};
  const reference::FlyingEdgesComparison c = reference::compareWithFlyingEdges(l.view(), 0.0f);
  reference::expectAgreement("mirrored ball", 0.0f, c);
  reference::expectWholeSurfaceAgreement("mirrored ball", 0.0f, c);
}

// Noise: only the vertex positions and validity are held to the peer here; the triangle
// counts, area and Hausdorff distance legitimately differ where ambiguous faces are decided
// differently (the asymptotic decider here, VTK's fixed case table there), and noise makes
// that most of the surface.
TEST(FlyingEdgesPhantom, NoiseLatticeVerticesAgree) {
  for (unsigned seed = 1; seed <= 4; ++seed) {
    const Lattice l = noiseLattice(12, seed);
    const reference::FlyingEdgesComparison c = reference::compareWithFlyingEdges(l.view(), 0.0f);
    const std::string s = reference::report("noise seed " + std::to_string(seed), 0.0f, c);
    EXPECT_EQ(c.feUnmatched, 0u) << s;
    EXPECT_EQ(c.oursUnmatched, 0u) << s;
    EXPECT_LE(c.maxExcess, c.slackIndex) << s;
    EXPECT_EQ(c.ourOnEdge, c.fePoints) << s;
    EXPECT_EQ(c.ourOnCorner, 0u) << s;
    EXPECT_TRUE(c.valid) << c.problems << s;
  }
}
