// OpenVDB write and read: the round trip restores the voxels and every VolumeInfo field.
#include <gtest/gtest.h>

#include "incise/base/error.h"
#include "incise/volumes/phantom.h"
#include "incise/volumes/volume.h"
#include "volume_grid.h"
#include "volume_test_files.h"

using namespace incise::volumes;

TEST(VdbIo, RoundTripRestoresVoxelsAndInfo) {
  Volume a = makePhantom("phantom:sphere?radius=5&spacing=1");
  a.info.warnings.push_back("a warning");
  a.info.nonFiniteVoxels = 3;
  const std::string p = incise::volumes::testing::tmpPath("round.vdb");
  writeVdb(a, p);
  Volume b = readVolume(p);
  EXPECT_EQ(b.info.source, a.info.source);
  EXPECT_EQ(b.info.format, a.info.format);
  EXPECT_EQ(b.info.dims, a.info.dims);
  EXPECT_EQ(b.info.spacing, a.info.spacing);
  EXPECT_EQ(b.info.direction, a.info.direction);
  EXPECT_EQ(b.info.origin, a.info.origin);
  EXPECT_EQ(b.info.indexToWorld, a.info.indexToWorld);
  EXPECT_EQ(b.info.dataType, a.info.dataType);
  EXPECT_EQ(b.info.units, a.info.units);
  EXPECT_EQ(b.info.modality, a.info.modality);
  EXPECT_EQ(b.info.background, a.info.background);
  EXPECT_EQ(b.info.nonFiniteVoxels, 3);
  EXPECT_EQ(b.info.warnings, a.info.warnings);
  EXPECT_EQ(gridOf(b)->activeVoxelCount(), gridOf(a)->activeVoxelCount());
  auto accA = gridOf(a)->getConstAccessor();
  auto accB = gridOf(b)->getConstAccessor();
  for (auto it = gridOf(a)->cbeginValueOn(); it; ++it) EXPECT_EQ(accB.getValue(it.getCoord()), *it);
  const openvdb::Vec3d wa = gridOf(a)->transform().indexToWorld(openvdb::Vec3d(1, 2, 3));
  const openvdb::Vec3d wb = gridOf(b)->transform().indexToWorld(openvdb::Vec3d(1, 2, 3));
  EXPECT_NEAR((wa - wb).length(), 0, 1e-12);
  (void)accA;
}

TEST(VdbIo, ForeignGridIsShiftedToStartAtIndexZero) {
  openvdb::initialize();
  auto g = openvdb::FloatGrid::create(0.0f);
  g->setTransform(openvdb::math::Transform::createLinearTransform(2.0));
  g->tree().setValue(openvdb::Coord(5, 6, 7), 3.0f);
  g->tree().setValue(openvdb::Coord(6, 8, 7), 4.0f);
  const std::string p = incise::volumes::testing::tmpPath("foreign.vdb");
  openvdb::io::File(p).write({g});
  Volume v = readVolume(p);
  EXPECT_EQ(v.info.dims, (std::array<int, 3>{2, 3, 1}));
  EXPECT_EQ(gridOf(v)->getConstAccessor().getValue({1, 2, 0}), 4.0f);
  const openvdb::Vec3d w = gridOf(v)->transform().indexToWorld(openvdb::Vec3d(1, 2, 0));
  EXPECT_NEAR(w[0], 12, 1e-12);
  EXPECT_NEAR(w[1], 16, 1e-12);
  EXPECT_NEAR(w[2], 14, 1e-12);
}

TEST(VdbIo, CorruptFileIsAnInputError) {
  const std::string p = incise::volumes::testing::tmpPath("corrupt.vdb");
  incise::volumes::testing::writeFile(p, incise::volumes::testing::Bytes(100, 1));
  EXPECT_THROW(readVolume(p), incise::InputError);
}
