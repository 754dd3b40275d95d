// sampleField, sampleAt and worldBounds on phantoms and lattices with known values.
#include <cmath>

#include <gtest/gtest.h>

#include "incise/base/error.h"
#include "incise/volumes/field.h"
#include "incise/volumes/phantom.h"
#include "volume_grid.h"

using namespace incise::volumes;

TEST(Field, VoxelLatticeKeepsTheTransformAndAddsABorder) {
  Volume v = makePhantom("phantom:slab?x=8&y=6&z=4&spacing=1");
  SampledField f = sampleField(v, {});
  for (int a = 0; a < 3; ++a) EXPECT_EQ(f.dims[a], v.info.dims[a] + 2);
  EXPECT_EQ(f.outsideValue, v.info.background);
  auto acc = gridOf(v)->getConstAccessor();
  for (int z = 0; z < f.dims[2]; ++z)
    for (int y = 0; y < f.dims[1]; ++y)
      for (int x = 0; x < f.dims[0]; ++x) {
        const float s = f.values[x + y * f.dims[0] + z * f.dims[0] * f.dims[1]];
        const bool border = x == 0 || y == 0 || z == 0 || x == f.dims[0] - 1 ||
                            y == f.dims[1] - 1 || z == f.dims[2] - 1;
        if (border) ASSERT_EQ(s, f.outsideValue);
        else ASSERT_EQ(s, acc.getValue({x - 1, y - 1, z - 1}));
      }
  // Lattice sample (1,1,1) is voxel (0,0,0).
  for (int r = 0; r < 3; ++r)
    EXPECT_NEAR(f.indexToWorld[r * 4 + 3] + f.indexToWorld[r * 4] + f.indexToWorld[r * 4 + 1] +
                    f.indexToWorld[r * 4 + 2],
                v.info.origin[r], 1e-12);
  EXPECT_NEAR(f.cellSize(), 1.0, 1e-12);
}

TEST(Field, SpacingModeIsAxisAlignedAndTrilinear) {
  Volume v = makePhantom("phantom:slab?x=20&y=20&z=20&spacing=1");
  FieldOptions o;
  o.spacingMm = 0.5;
  o.roi = WorldBox{{-12, -1, -1}, {0, 1, 1}};
  SampledField f = sampleField(v, o);
  EXPECT_EQ(f.dims[0], 12 * 2 + 1 + 2);
  EXPECT_EQ(f.dims[1], 2 * 2 + 1 + 2);
  EXPECT_NEAR(f.cellSize(), 0.5, 1e-12);
  EXPECT_NEAR(f.indexToWorld[3], -12.5, 1e-12);
  // Along x the slab ramp is linear: value = 500 - (|x| - 10) * 250, clamped to [0, 1000].
  const int y = 3, z = 3;
  for (int x = 1; x < f.dims[0] - 1; ++x) {
    const double wx = f.indexToWorld[3] + 0.5 * x;
    const double want = std::min(1000.0, std::max(0.0, 500 - (std::fabs(wx) - 10) * 250));
    EXPECT_NEAR(f.values[x + y * f.dims[0] + z * f.dims[0] * f.dims[1]], want, 1e-3) << wx;
  }
}

TEST(Field, RoiCropsTheVoxelLattice) {
  Volume v = makePhantom("phantom:sphere?radius=10&spacing=1");
  FieldOptions o;
  o.roi = WorldBox{{-2.5, -3, 0}, {2.5, 3, 4}};
  SampledField f = sampleField(v, o);
  EXPECT_EQ(f.dims[0], 5 + 2);
  EXPECT_EQ(f.dims[1], 7 + 2);
  EXPECT_EQ(f.dims[2], 5 + 2);
  EXPECT_NEAR(f.indexToWorld[3] + f.indexToWorld[0], -2, 1e-12);
}

TEST(Field, LabelsFollowTheTissueRanges) {
  Volume v = makePhantom("phantom:sphere?radius=6&spacing=1");
  FieldOptions o;
  o.tissues = {{"core", 900, 1000}, {"shell", 1, 899}};
  SampledField f = sampleField(v, o);
  ASSERT_EQ(f.labels.size(), f.values.size());
  int core = 0, none = 0;
  for (std::size_t s = 0; s < f.values.size(); ++s) {
    const float val = f.values[s];
    const int want = val >= 900 ? 0 : val >= 1 ? 1 : 255;
    ASSERT_EQ(f.labels[s], want);
    core += want == 0;
    none += want == 255;
  }
  EXPECT_GT(core, 0);
  EXPECT_GT(none, 0);
}

TEST(Field, BadOptionsAreInputErrors) {
  Volume v = makePhantom("phantom:sphere?radius=5&spacing=1");
  FieldOptions o;
  o.spacingMm = 0;
  EXPECT_THROW(sampleField(v, o), incise::InputError);
  o.spacingMm = -1;
  EXPECT_THROW(sampleField(v, o), incise::InputError);
  o.spacingMm.reset();
  o.roi = WorldBox{{0, 0, 0}, {0, 1, 1}};
  EXPECT_THROW(sampleField(v, o), incise::InputError);
  o.roi = WorldBox{{100, 100, 100}, {200, 200, 200}};
  EXPECT_THROW(sampleField(v, o), incise::InputError);
  o.roi.reset();
  o.maxSamples = 100;
  try {
    sampleField(v, o);
    FAIL();
  } catch (const incise::InputError& e) {
    EXPECT_NE(std::string(e.what()).find("maxSamples"), std::string::npos);
  }
}

TEST(Field, WorldBoundsAreTheVoxelCentres) {
  Volume v = makePhantom("phantom:slab?x=10&y=6&z=4&spacing=1");
  WorldBox b = worldBounds(v);
  EXPECT_NEAR(b.min[0], -9, 1e-12);
  EXPECT_NEAR(b.max[0], 9, 1e-12);
  EXPECT_NEAR(b.min[2], -6, 1e-12);
}

namespace {
/// A sheared, rotated, offset 5x4x3 lattice holding the linear function 2x - 3y + 0.5z + 7 of
/// world position: trilinear interpolation reproduces it exactly inside every cell.
SampledField linearField() {
  SampledField f;
  f.dims = {5, 4, 3};
  f.indexToWorld = {0.0, -1.5, 0.2, 10.0, 2.0, 0.0, 0.0, -4.0, 0.3, 0.1, 0.8, 1.0};
  f.outsideValue = -1000;
  for (int z = 0; z < 3; ++z)
    for (int y = 0; y < 4; ++y)
      for (int x = 0; x < 5; ++x) {
        const auto& m = f.indexToWorld;
        const double w[3] = {m[0] * x + m[1] * y + m[2] * z + m[3],
                             m[4] * x + m[5] * y + m[6] * z + m[7],
                             m[8] * x + m[9] * y + m[10] * z + m[11]};
        f.values.push_back(float(2 * w[0] - 3 * w[1] + 0.5 * w[2] + 7));
      }
  return f;
}
std::array<double, 3> worldOf(const SampledField& f, double x, double y, double z) {
  const auto& m = f.indexToWorld;
  return {m[0] * x + m[1] * y + m[2] * z + m[3], m[4] * x + m[5] * y + m[6] * z + m[7],
          m[8] * x + m[9] * y + m[10] * z + m[11]};
}
} // namespace

TEST(FieldSampleAt, ReproducesALinearFieldInsideTheLattice) {
  const SampledField f = linearField();
  // Off the lattice's outer faces, where rounding in world -> lattice may go either way.
  for (double z : {0.001, 0.5, 1.25, 1.999})
    for (double y : {0.001, 0.3, 2.0, 2.9})
      for (double x : {0.001, 0.7, 3.5, 3.999}) {
        const auto w = worldOf(f, x, y, z);
        EXPECT_NEAR(sampleAt(f, w), 2 * w[0] - 3 * w[1] + 0.5 * w[2] + 7, 1e-3)
            << x << " " << y << " " << z;
      }
  // On a sample the value is the sample's own.
  EXPECT_FLOAT_EQ(sampleAt(f, worldOf(f, 2, 1, 1)), f.values[2 + 1 * 5 + 1 * 20]);
}

TEST(FieldSampleAt, IsTrilinearBetweenTheEightCorners) {
  SampledField f;
  f.dims = {2, 2, 2};
  f.indexToWorld = {2, 0, 0, 0, 0, 2, 0, 0, 0, 0, 2, 0};
  f.values = {0, 1, 0, 0, 0, 0, 0, 8}; // (1,0,0) = 1, (1,1,1) = 8
  f.outsideValue = -5;
  // At lattice (0.5, 0.25, 0.75): 1 * 0.5*0.75*0.25 + 8 * 0.5*0.25*0.75.
  EXPECT_NEAR(sampleAt(f, {1.0, 0.5, 1.5}), 0.5 * 0.75 * 0.25 + 8 * 0.5 * 0.25 * 0.75, 1e-6);
  // The first sample starts a cell; the last along an axis starts none and is outside.
  EXPECT_EQ(sampleAt(f, {0, 0, 0}), 0.0f);
  EXPECT_EQ(sampleAt(f, {2.0, 0.5, 0.5}), -5.0f);
  EXPECT_EQ(sampleAt(f, {0.5, 0.5, 2.0}), -5.0f);
}

TEST(FieldSampleAt, GivesTheOutsideValueBeyondTheLattice) {
  const SampledField f = linearField();
  EXPECT_EQ(sampleAt(f, worldOf(f, -0.01, 1, 1)), f.outsideValue);
  EXPECT_EQ(sampleAt(f, worldOf(f, 1, 1, -0.5)), f.outsideValue);
  EXPECT_EQ(sampleAt(f, worldOf(f, 4.001, 1, 1)), f.outsideValue);
  EXPECT_EQ(sampleAt(f, worldOf(f, 1, 3.5, 1)), f.outsideValue);
  EXPECT_EQ(sampleAt(f, worldOf(f, 1e12, 1, 1)), f.outsideValue);
  EXPECT_EQ(sampleAt(f, {NAN, 0, 0}), f.outsideValue);
  EXPECT_EQ(sampleAt(SampledField{}, {0, 0, 0}), 0.0f);
}

TEST(FieldSampleAt, AgreesWithTheSampledVolume) {
  // A resampled phantom: sampleAt at the lattice points gives the field's own samples.
  Volume v = makePhantom("phantom:sphere?radius=5&spacing=1");
  FieldOptions o;
  o.spacingMm = 0.75;
  const SampledField f = sampleField(v, o);
  for (int z = 0; z + 1 < f.dims[2]; z += 3)
    for (int y = 0; y + 1 < f.dims[1]; y += 2)
      for (int x = 0; x + 1 < f.dims[0]; ++x)
        ASSERT_NEAR(sampleAt(f, worldOf(f, x, y, z)), f.values[x + f.dims[0] * (y + f.dims[1] * z)],
                    1e-3);
}
