// Procedural phantoms: layer values, geometry, determinism and spec errors.
#include <cmath>

#include <gtest/gtest.h>
#include <openvdb/tools/Interpolation.h>

#include "incise/base/error.h"
#include "incise/volumes/phantom.h"
#include "incise/volumes/volume.h"
#include "volume_grid.h"

using namespace incise::volumes;

namespace {
float at(const Volume& v, double x, double y, double z) {
  return openvdb::tools::BoxSampler::sample(
      gridOf(v)->tree(), gridOf(v)->transform().worldToIndex(openvdb::Vec3d(x, y, z)));
}
} // namespace

TEST(Phantom, SkinPadLayersWithoutNoise) {
  Volume v = makePhantom("phantom:skin-pad?noise=0&spacing=0.5");
  EXPECT_EQ(v.info.units, "HU");
  EXPECT_EQ(v.info.modality, "CT");
  EXPECT_NEAR(at(v, 0, 0, 3), -1000, 1);     // air above
  EXPECT_NEAR(at(v, 0, 10, -1), 40, 2);      // skin
  EXPECT_NEAR(at(v, 0, 10, -5), -100, 2);    // fat
  EXPECT_NEAR(at(v, 0, 10, -15), 50, 2);     // muscle
  EXPECT_NEAR(at(v, 20, 0, -10.5), 300, 2);  // vessel along x
  EXPECT_NEAR(at(v, 0, 10, -29), -1000, 1);  // air below
  EXPECT_NEAR(at(v, 43, 0, -10), -1000, 1);  // air beside
  EXPECT_NEAR(at(v, 0, 10, 0), -480, 30);    // the skin iso -500 lies at z = 0
}

TEST(Phantom, SkinPadNoiseIsDeterministicAndScannerLike) {
  Volume a = makePhantom("phantom:skin-pad?spacing=1");
  Volume b = makePhantom("phantom:skin-pad?spacing=1");
  Volume c = makePhantom("phantom:skin-pad?spacing=1&seed=2");
  auto accA = gridOf(a)->getConstAccessor(), accB = gridOf(b)->getConstAccessor(),
       accC = gridOf(c)->getConstAccessor();
  double sum = 0, sum2 = 0;
  int n = 0, differ = 0;
  for (int k = 0; k < a.info.dims[2]; ++k)
    for (int j = 0; j < a.info.dims[1]; ++j)
      for (int i = 0; i < a.info.dims[0]; ++i) {
        const openvdb::Coord ijk(i, j, k);
        ASSERT_EQ(accA.getValue(ijk), accB.getValue(ijk));
        differ += accA.getValue(ijk) != accC.getValue(ijk);
        const openvdb::Vec3d w = gridOf(a)->transform().indexToWorld(ijk);
        if (w[2] > 2) { // air: the noise alone
          const double d = accA.getValue(ijk) + 1000.0;
          sum += d;
          sum2 += d * d;
          ++n;
        }
      }
  EXPECT_GT(differ, 1000);
  ASSERT_GT(n, 1000);
  EXPECT_NEAR(sum / n, 0, 1.0);
  EXPECT_NEAR(std::sqrt(sum2 / n), 10, 0.5);
}

TEST(Phantom, SkinPadIsCentredWithItsTopAtZero) {
  Volume v = makePhantom("phantom:skin-pad?noise=0&spacing=1");
  // Across the top face the value passes -500 at z = 0, and across the sides at x = +-40, y = +-30.
  EXPECT_LT(at(v, 0, 0, 0.6), -500);
  EXPECT_GT(at(v, 0, 0, -0.6), -500);
  EXPECT_LT(at(v, 40.6, 10, -15), -500);
  EXPECT_GT(at(v, 39.4, 10, -15), -500);
  EXPECT_LT(at(v, -40.6, 10, -15), -500);
  EXPECT_LT(at(v, 0, 30.6, -15), -500);
  EXPECT_GT(at(v, 0, -29.4, -15), -500);
  EXPECT_LT(at(v, 0, 10, -25.6), -500);
  EXPECT_GT(at(v, 0, 10, -24.4), -500);
}

TEST(Phantom, SphereTorusSlabPutIso500OnTheSurface) {
  Volume s = makePhantom("phantom:sphere?radius=10&spacing=1");
  EXPECT_NEAR(at(s, 10, 0, 0), 500, 1e-3);
  EXPECT_NEAR(at(s, 0, 0, -10), 500, 1e-3);
  EXPECT_NEAR(at(s, 0, 0, 0), 1000, 1e-3);
  EXPECT_EQ(s.info.background, 0.0f);
  EXPECT_NEAR(at(s, 0, 0, 13), 0, 1e-3);
  Volume t = makePhantom("phantom:torus?major=12&minor=4&spacing=1");
  EXPECT_NEAR(at(t, 16, 0, 0), 500, 1e-3);
  EXPECT_NEAR(at(t, 8, 0, 0), 500, 1e-3);
  EXPECT_NEAR(at(t, 0, 12, 4), 500, 1e-3);
  EXPECT_NEAR(at(t, 0, 0, 0), 0, 1e-3);
  Volume b = makePhantom("phantom:slab?x=20&y=10&z=6&spacing=1");
  EXPECT_NEAR(at(b, 10, 0, 0), 500, 1e-3);
  EXPECT_NEAR(at(b, 0, -5, 0), 500, 1e-3);
  EXPECT_NEAR(at(b, 0, 0, 3), 500, 1e-3);
  EXPECT_NEAR(at(b, 0, 0, 0), 1000, 1e-3);
}

TEST(Phantom, BadSpecsAreInputErrorsListingKnownNames) {
  EXPECT_FALSE(isPhantomSpec("/data/x.nii"));
  EXPECT_TRUE(isPhantomSpec("phantom:sphere"));
  try {
    makePhantom("phantom:sphere?radius=5&colour=red");
    FAIL();
  } catch (const incise::InputError& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("colour"), std::string::npos) << m;
    EXPECT_NE(m.find("radius, spacing"), std::string::npos) << m;
  }
  try {
    makePhantom("phantom:cube");
    FAIL();
  } catch (const incise::InputError& e) {
    EXPECT_NE(std::string(e.what()).find("skin-pad, sphere, torus, slab"), std::string::npos);
  }
  EXPECT_THROW(makePhantom("phantom:sphere?radius=abc"), incise::InputError);
  EXPECT_THROW(makePhantom("phantom:sphere?spacing=0"), incise::InputError);
  EXPECT_THROW(makePhantom("phantom:sphere?spacing=-1"), incise::InputError);
  EXPECT_THROW(makePhantom("phantom:torus?major=5&minor=8"), incise::InputError);
  EXPECT_THROW(makePhantom("phantom:sphere?radius=1000&spacing=0.01"), incise::InputError);
  EXPECT_NO_THROW(readVolume("phantom:slab?x=4&y=4&z=4"));
}
