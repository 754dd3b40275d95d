// OpenVDB write and read: the round trip restores the voxels and every VolumeInfo field.
#include <chrono>
#include <fstream>
#include <iterator>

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

TEST(VdbIo, CorruptInfoMetadataIsAnInputError) {
  const std::string p = incise::volumes::testing::tmpPath("bad_meta.vdb");
  Volume a = makePhantom("phantom:sphere?radius=5&spacing=1");
  Volume bad = a;
  bad.info.dims = {-5, 19, 19};
  writeVdb(bad, p);
  std::string m = incise::volumes::testing::inputErrorOf([&] { readVolume(p); });
  EXPECT_NE(m.find("axis 0"), std::string::npos) << m;
  bad = a;
  bad.info.indexToWorld[0] = bad.info.indexToWorld[4] = bad.info.indexToWorld[8] = 0;
  writeVdb(bad, p);
  m = incise::volumes::testing::inputErrorOf([&] { readVolume(p); });
  EXPECT_NE(m.find("spacing"), std::string::npos) << m;
  bad = a;
  bad.info.dims = {2, 2, 2}; // the sphere's active voxels reach further
  writeVdb(bad, p);
  m = incise::volumes::testing::inputErrorOf([&] { readVolume(p); });
  EXPECT_NE(m.find("outside the dims"), std::string::npos) << m;
}

TEST(VdbIo, GeometryIsRederivedFromTheMatrixNotTrusted) {
  const std::string p = incise::volumes::testing::tmpPath("stale_spacing.vdb");
  Volume a = makePhantom("phantom:sphere?radius=5&spacing=1");
  Volume bad = a;
  bad.info.spacing = {0, 0, 0};
  bad.info.leftHanded = true;
  writeVdb(bad, p);
  Volume b = readVolume(p);
  EXPECT_EQ(b.info.spacing, a.info.spacing);
  EXPECT_FALSE(b.info.leftHanded);
}

TEST(VdbIo, DamagedFilesNeverCrash) {
  // Duplicated or flipped bytes inside the tree (OpenVDB trusts its buffer sizes and can
  // double free, or loop): each damaged file either reads or gives an InputError, within the
  // decoder timeout.
  Volume a = makePhantom("phantom:sphere?radius=5&spacing=1");
  const std::string good = incise::volumes::testing::tmpPath("good.vdb");
  writeVdb(a, good);
  std::ifstream in(good, std::ios::binary);
  const std::string bytes((std::istreambuf_iterator<char>(in)), {});
  const std::string p = incise::volumes::testing::tmpPath("damaged.vdb");
  int outcomes = 0;
  for (std::size_t at = 64; at + 8 < bytes.size(); at += bytes.size() / 40) {
    for (int mode = 0; mode < 2; ++mode) {
      std::string b = bytes;
      if (mode == 0) b.insert(at, b.substr(at, 4)); // four duplicated bytes
      else b[at] = char(b[at] ^ 0x77);
      std::ofstream(p, std::ios::binary | std::ios::trunc) << b;
      ReadOptions options;
      options.decoderTimeoutSeconds = 2;
      const auto t0 = std::chrono::steady_clock::now();
      try {
        readVolume(p, options);
      } catch (const incise::InputError& e) {
        EXPECT_NE(std::string(e.what()).find(p), std::string::npos) << e.what();
      }
      const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      EXPECT_LT(s, 3.0) << "byte " << at << (mode == 0 ? " duplicated" : " flipped");
      ++outcomes;
    }
  }
  EXPECT_GT(outcomes, 40);
}

TEST(VdbIo, InProcessReadGivesTheSameVolume) {
  Volume a = makePhantom("phantom:sphere?radius=5&spacing=1");
  const std::string p = incise::volumes::testing::tmpPath("direct.vdb");
  writeVdb(a, p);
  ReadOptions direct;
  direct.isolateDecoders = false;
  Volume b = readVolume(p, direct), c = readVolume(p);
  EXPECT_EQ(b.info.indexToWorld, c.info.indexToWorld);
  EXPECT_EQ(gridOf(b)->activeVoxelCount(), gridOf(c)->activeVoxelCount());
}

TEST(VdbIo, DamagedHeaderLengthIsRefusedBeforeOpenVdbReadsIt) {
  // Four bytes duplicated in the header shift a string length; OpenVDB read for about a
  // minute before failing on such a file.
  Volume a = makePhantom("phantom:sphere?radius=5&spacing=1");
  const std::string good = incise::volumes::testing::tmpPath("header_good.vdb");
  writeVdb(a, good);
  std::ifstream in(good, std::ios::binary);
  std::string b((std::istreambuf_iterator<char>(in)), {});
  b.insert(64, b.substr(64, 4));
  const std::string p = incise::volumes::testing::tmpPath("header_damaged.vdb");
  std::ofstream(p, std::ios::binary | std::ios::trunc) << b;
  const auto t0 = std::chrono::steady_clock::now();
  const std::string m = incise::volumes::testing::inputErrorOf([&] { readVolume(p); });
  EXPECT_NE(m.find("damaged at byte"), std::string::npos) << m;
  EXPECT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(), 1.0);
}
