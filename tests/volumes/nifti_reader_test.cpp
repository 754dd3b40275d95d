// NIfTI reader: files written byte by byte with known voxels and transforms.
#include <chrono>
#include <cmath>
#include <limits>

#include <gtest/gtest.h>

#include "incise/base/error.h"
#include "incise/volumes/volume.h"
#include "volume_grid.h"
#include "volume_test_files.h"

using namespace incise::volumes;
using namespace incise::volumes::testing;

namespace {

/// Builds a 4x3x2 int16 file whose voxel (i,j,k) holds 100*k + 10*j + i - 50.
Bytes int16Volume(NiftiHeader h) {
  h.dim = {3, 4, 3, 2, 1, 1, 1, 1};
  h.datatype = 4;
  h.bitpix = 16;
  Bytes b = niftiHeaderBytes(h);
  for (int k = 0; k < 2; ++k)
    for (int j = 0; j < 3; ++j)
      for (int i = 0; i < 4; ++i) put<std::int16_t>(b, std::int16_t(100 * k + 10 * j + i - 50), h.bigEndian);
  return b;
}

void expectVoxels(const Volume& v) {
  auto acc = gridOf(v)->getConstAccessor();
  for (int k = 0; k < 2; ++k)
    for (int j = 0; j < 3; ++j)
      for (int i = 0; i < 4; ++i)
        EXPECT_EQ(acc.getValue({i, j, k}), float(100 * k + 10 * j + i - 50)) << i << j << k;
  EXPECT_EQ(v.info.background, -50.0f); // the smallest value
  EXPECT_FALSE(acc.isValueOn({0, 0, 0}));
  EXPECT_TRUE(acc.isValueOn({1, 0, 0}));
}

void expectWorld(const Volume& v, const std::array<double, 12>& m) {
  for (int k = 0; k < 2; ++k)
    for (int j = 0; j < 3; ++j)
      for (int i = 0; i < 4; ++i) {
        const openvdb::Vec3d w = gridOf(v)->transform().indexToWorld(openvdb::Vec3d(i, j, k));
        for (int r = 0; r < 3; ++r) {
          const double want = m[r * 4] * i + m[r * 4 + 1] * j + m[r * 4 + 2] * k + m[r * 4 + 3];
          EXPECT_NEAR(w[r], want, 1e-4);
          EXPECT_NEAR(v.info.indexToWorld[r * 4] * i + v.info.indexToWorld[r * 4 + 1] * j +
                          v.info.indexToWorld[r * 4 + 2] * k + v.info.indexToWorld[r * 4 + 3],
                      want, 1e-4);
        }
      }
}

} // namespace

TEST(NiftiReader, SformLittleEndianRawWithShear) {
  NiftiHeader h;
  h.sformCode = 1;
  h.srow = {0.5f, 0.1f, 0, 10, 0, 0.75f, 0.2f, -20, 0, 0, 2, 30}; // shear kept
  const std::string p = tmpPath("sform_le.nii");
  writeFile(p, int16Volume(h));
  Volume v = readVolume(p);
  expectVoxels(v);
  expectWorld(v, {0.5, 0.1, 0, 10, 0, 0.75, 0.2, -20, 0, 0, 2, 30});
  EXPECT_EQ(v.info.format, "nifti");
  EXPECT_EQ(v.info.dataType, "int16");
  EXPECT_EQ(v.info.dims, (std::array<int, 3>{4, 3, 2}));
  EXPECT_NEAR(v.info.spacing[0], 0.5, 1e-6);
  EXPECT_NEAR(v.info.spacing[2], std::sqrt(0.04 + 4.0), 1e-6);
  EXPECT_NEAR(v.info.origin[1], -20, 1e-6);
  EXPECT_TRUE(v.info.warnings.empty());
}

TEST(NiftiReader, QformBigEndianGzipRotationAndQfac) {
  NiftiHeader h;
  h.bigEndian = true;
  h.qformCode = 1;
  // 90 degrees about z: b = c = 0, d = sin(45 deg); qfac = -1 flips k.
  h.qd = float(std::sqrt(0.5));
  h.pixdim = {-1, 2, 3, 4, 1, 1, 1, 1};
  h.qx = 1;
  h.qy = 2;
  h.qz = 3;
  const std::string p = tmpPath("qform_be.nii.gz");
  writeGz(p, int16Volume(h));
  Volume v = readVolume(p);
  expectVoxels(v);
  // R = [[0,-1,0],[1,0,0],[0,0,1]]; columns scaled by 2, 3, -4.
  expectWorld(v, {0, -3, 0, 1, 2, 0, 0, 2, 0, 0, -4, 3});
}

TEST(NiftiReader, DisagreeingQformAndSformWarnsAndUsesSform) {
  NiftiHeader h;
  h.qformCode = 1;
  h.sformCode = 2;
  h.srow = {2, 0, 0, 5, 0, 2, 0, 5, 0, 0, 2, 5};
  const std::string p = tmpPath("q_s_disagree.nii");
  writeFile(p, int16Volume(h));
  Volume v = readVolume(p);
  expectWorld(v, {2, 0, 0, 5, 0, 2, 0, 5, 0, 0, 2, 5});
  ASSERT_EQ(v.info.warnings.size(), 1u);
  EXPECT_NE(v.info.warnings[0].find("disagree"), std::string::npos);
}

TEST(NiftiReader, PixdimOnlyWhenNoQformOrSform) {
  NiftiHeader h;
  h.pixdim = {1, 1.5f, 2.5f, 3.5f, 1, 1, 1, 1};
  const std::string p = tmpPath("pixdim.nii");
  writeFile(p, int16Volume(h));
  Volume v = readVolume(p);
  expectWorld(v, {1.5, 0, 0, 0, 0, 2.5, 0, 0, 0, 0, 3.5, 0});
}

TEST(NiftiReader, ScaleSlopeAndInterceptAreApplied) {
  NiftiHeader h;
  h.sclSlope = 2;
  h.sclInter = -1000;
  const std::string p = tmpPath("slope.nii");
  writeFile(p, int16Volume(h));
  Volume v = readVolume(p);
  EXPECT_EQ(gridOf(v)->getConstAccessor().getValue({3, 2, 1}),
            float(2 * (100 + 20 + 3 - 50) - 1000));
}

TEST(NiftiReader, EveryDatatypeInBothByteOrders) {
  struct T { std::int16_t code, bits; };
  for (T t : {T{2, 8}, T{256, 8}, T{4, 16}, T{512, 16}, T{8, 32}, T{768, 32}, T{16, 32}, T{64, 64}})
    for (bool be : {false, true}) {
      NiftiHeader h;
      h.bigEndian = be;
      h.dim = {3, 3, 2, 2, 1, 1, 1, 1};
      h.datatype = t.code;
      h.bitpix = t.bits;
      Bytes b = niftiHeaderBytes(h);
      for (int n = 0; n < 12; ++n) {
        const int v = n * 7 + 1;
        switch (t.code) {
        case 2: put<std::uint8_t>(b, std::uint8_t(v), be); break;
        case 256: put<std::int8_t>(b, std::int8_t(-v), be); break;
        case 4: put<std::int16_t>(b, std::int16_t(-v * 300), be); break;
        case 512: put<std::uint16_t>(b, std::uint16_t(v * 700), be); break;
        case 8: put<std::int32_t>(b, -v * 100000, be); break;
        case 768: put<std::uint32_t>(b, std::uint32_t(v) * 100000u, be); break;
        case 16: put<float>(b, float(v) * 0.25f, be); break;
        case 64: put<double>(b, double(v) * -0.5, be); break;
        }
      }
      const std::string p = tmpPath("type_" + std::to_string(t.code) + (be ? "_be" : "_le") + ".nii");
      writeFile(p, b);
      Volume vol = readVolume(p);
      auto acc = gridOf(vol)->getConstAccessor();
      for (int n = 0; n < 12; ++n) {
        const int v = n * 7 + 1;
        double want = 0;
        switch (t.code) {
        case 2: want = v; break;
        case 256: want = -v; break;
        case 4: want = -v * 300; break;
        case 512: want = v * 700; break;
        case 8: want = -v * 100000.0; break;
        case 768: want = v * 100000.0; break;
        case 16: want = v * 0.25; break;
        case 64: want = v * -0.5; break;
        }
        EXPECT_EQ(acc.getValue({n % 3, (n / 3) % 2, n / 6}), float(want)) << p << " n=" << n;
      }
    }
}

TEST(NiftiReader, FourDimensionalTakesTheFirstVolumeAndWarns) {
  NiftiHeader h;
  h.dim = {4, 2, 2, 1, 3, 1, 1, 1};
  Bytes b = niftiHeaderBytes(h);
  for (int n = 0; n < 12; ++n) put<std::int16_t>(b, std::int16_t(n), false);
  const std::string p = tmpPath("four_d.nii");
  writeFile(p, b);
  Volume v = readVolume(p);
  EXPECT_EQ(v.info.dims, (std::array<int, 3>{2, 2, 1}));
  EXPECT_EQ(gridOf(v)->getConstAccessor().getValue({1, 1, 0}), 3.0f);
  ASSERT_FALSE(v.info.warnings.empty());
  EXPECT_NE(v.info.warnings[0].find("first"), std::string::npos);
}

TEST(NiftiReader, TruncatedFilesAreInputErrors) {
  NiftiHeader h;
  Bytes b = int16Volume(h);
  b.resize(b.size() - 10);
  for (const char* name : {"trunc.nii", "trunc.nii.gz"}) {
    const std::string p = tmpPath(name);
    if (std::string(name).size() > 9) writeGz(p, b); else writeFile(p, b);
    try {
      readVolume(p);
      FAIL() << "no error for " << p;
    } catch (const incise::InputError& e) {
      const std::string m = e.what();
      EXPECT_NE(m.find(p), std::string::npos) << m;
      EXPECT_NE(m.find("header says 4x3x2 int16 (48 bytes)"), std::string::npos) << m;
      EXPECT_NE(m.find("38 bytes"), std::string::npos) << m;
      EXPECT_NE(m.find("truncated"), std::string::npos) << m;
    }
  }
  const std::string p = tmpPath("header_only.nii");
  writeFile(p, Bytes(b.begin(), b.begin() + 100));
  EXPECT_THROW(readVolume(p), incise::InputError);
  // A gzip stream cut in the middle.
  const std::string gz = tmpPath("cut.nii.gz");
  writeGz(gz, int16Volume(h));
  Bytes packed;
  {
    std::ifstream in(gz, std::ios::binary);
    packed.assign(std::istreambuf_iterator<char>(in), {});
  }
  packed.resize(packed.size() / 2);
  writeFile(gz, packed);
  EXPECT_THROW(readVolume(gz), incise::InputError);
}

TEST(NiftiReader, AbsurdDimensionsAreRefusedBeforeAllocating) {
  NiftiHeader h;
  h.dim = {3, 30000, 30000, 30000, 1, 1, 1, 1};
  const std::string p = tmpPath("absurd.nii");
  writeFile(p, niftiHeaderBytes(h));
  try {
    readVolume(p);
    FAIL();
  } catch (const incise::InputError& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("1000000000"), std::string::npos) << m;
    EXPECT_NE(m.find("--max-voxels"), std::string::npos) << m;
  }
  ReadOptions small;
  small.maxVoxels = 10;
  writeFile(p, int16Volume(NiftiHeader{}));
  EXPECT_THROW(readVolume(p, small), incise::InputError);
}

TEST(NiftiReader, NonFiniteVoxelsAreCountedAndBecomeBackground) {
  NiftiHeader h;
  h.dim = {3, 2, 2, 1, 1, 1, 1, 1};
  h.datatype = 16;
  h.bitpix = 32;
  Bytes b = niftiHeaderBytes(h);
  for (float v : {1.0f, std::numeric_limits<float>::quiet_NaN(), 5.0f,
                  std::numeric_limits<float>::infinity()})
    put<float>(b, v, false);
  const std::string p = tmpPath("nan.nii");
  writeFile(p, b);
  Volume v = readVolume(p);
  EXPECT_EQ(v.info.nonFiniteVoxels, 2);
  EXPECT_EQ(v.info.background, 1.0f);
  auto acc = gridOf(v)->getConstAccessor();
  EXPECT_EQ(acc.getValue({1, 0, 0}), 1.0f);
  EXPECT_FALSE(acc.isValueOn({1, 0, 0}));
  EXPECT_EQ(acc.getValue({0, 1, 0}), 5.0f);
  ASSERT_FALSE(v.info.warnings.empty());
  EXPECT_NE(v.info.warnings.back().find("NaN"), std::string::npos);
}

TEST(NiftiReader, BadSpacingAndSingularOrientationAreInputErrors) {
  for (float bad : {0.0f, -1.0f, std::numeric_limits<float>::quiet_NaN()}) {
    NiftiHeader h;
    h.pixdim = {1, 1, bad, 1, 1, 1, 1, 1};
    const std::string p = tmpPath("badspacing.nii");
    writeFile(p, int16Volume(h));
    EXPECT_THROW(readVolume(p), incise::InputError) << bad;
    h.qformCode = 1;
    writeFile(p, int16Volume(h));
    EXPECT_THROW(readVolume(p), incise::InputError) << bad;
  }
  NiftiHeader h;
  h.sformCode = 1;
  h.srow = {1, 1, 0, 0, 1, 1, 0, 0, 0, 0, 0, 0}; // third column zero, first two parallel
  const std::string p = tmpPath("singular.nii");
  writeFile(p, int16Volume(h));
  EXPECT_THROW(readVolume(p), incise::InputError);
  h.srow = {1, 2, 0, 0, 2, 4, 0, 0, 0, 0, 1, 0}; // parallel columns
  writeFile(p, int16Volume(h));
  try {
    readVolume(p);
    FAIL();
  } catch (const incise::InputError& e) {
    EXPECT_NE(std::string(e.what()).find("singular"), std::string::npos) << e.what();
  }
}

TEST(NiftiReader, NotANiftiFile) {
  const std::string p = tmpPath("garbage.nii");
  writeFile(p, Bytes(400, 7));
  EXPECT_THROW(readVolume(p), incise::InputError);
}

TEST(NiftiReader, DimsLargerThanTheFileAreRefusedBeforeAllocating) {
  // 1000x1000x500 int16 is 1 GB; the file is only the 352-byte header.
  NiftiHeader h;
  h.dim = {3, 1000, 1000, 500, 1, 1, 1, 1};
  const std::string p = tmpPath("storm.nii");
  writeFile(p, niftiHeaderBytes(h));
  const auto t0 = std::chrono::steady_clock::now();
  std::string m = inputErrorOf([&] { readVolume(p); });
  EXPECT_NE(m.find("holds 352 bytes"), std::string::npos) << m;
  EXPECT_NE(m.find(p), std::string::npos) << m;
  // The same header gzipped: 352 compressed bytes cannot inflate to 1 GB.
  const std::string gz = tmpPath("storm.nii.gz");
  writeGz(gz, niftiHeaderBytes(h));
  m = inputErrorOf([&] { readVolume(gz); });
  EXPECT_NE(m.find("cannot inflate"), std::string::npos) << m;
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_LT(seconds, 0.5); // no 1 GB buffer was zero-filled
}

TEST(NiftiReader, VoxOffsetBeyondTheFileIsAnInputError) {
  for (float offset : {4e9f, 1e10f, 1e30f}) {
    Bytes b = int16Volume(NiftiHeader{});
    poke<float>(b, 108, offset, false);
    const std::string p = tmpPath("far_offset.nii");
    writeFile(p, b);
    std::string m = inputErrorOf([&] { readVolume(p); });
    EXPECT_NE(m.find("vox_offset"), std::string::npos) << m;
    const std::string gz = tmpPath("far_offset.nii.gz");
    writeGz(gz, b);
    m = inputErrorOf([&] { readVolume(gz); });
    EXPECT_NE(m.find("vox_offset"), std::string::npos) << m;
  }
}

TEST(NiftiReader, GzipStreamEndingEarlyIsAnInputError) {
  Bytes b = int16Volume(NiftiHeader{});
  b.resize(b.size() - 10);
  const std::string gz = tmpPath("short_stream.nii.gz");
  writeGz(gz, b);
  const std::string m = inputErrorOf([&] { readVolume(gz); });
  EXPECT_NE(m.find("truncated"), std::string::npos) << m;
}

TEST(NiftiReader, SpacingOutsideTheSaneRangeIsAnInputError) {
  for (float pix : {1e-30f, 1e-6f, 1e6f}) {
    NiftiHeader h;
    h.pixdim = {1, pix, 1, 1, 1, 1, 1, 1};
    const std::string p = tmpPath("tiny_pixdim.nii");
    writeFile(p, int16Volume(h));
    const std::string m = inputErrorOf([&] { readVolume(p); });
    EXPECT_NE(m.find("spacing"), std::string::npos) << pix << ": " << m;
    EXPECT_NE(m.find("pixdim"), std::string::npos) << m;
  }
}

TEST(NiftiReader, QuaternionFarFromUnitIsAnInputError) {
  NiftiHeader h;
  h.qformCode = 1;
  h.qb = 1e30f;
  const std::string p = tmpPath("big_quaternion.nii");
  writeFile(p, int16Volume(h));
  const std::string m = inputErrorOf([&] { readVolume(p); });
  EXPECT_NE(m.find("quatern"), std::string::npos) << m;
}

TEST(NiftiReader, QuaternionJustOverUnitIsNormalised) {
  // b^2 + c^2 + d^2 a few float round-offs above 1 (a 180 degree rotation written in float).
  NiftiHeader h;
  h.qformCode = 1;
  h.qb = 0.577351f;
  h.qc = 0.577351f;
  h.qd = 0.577351f;
  const std::string p = tmpPath("unit_quaternion.nii");
  writeFile(p, int16Volume(h));
  Volume v = readVolume(p);
  for (int a = 0; a < 3; ++a) EXPECT_NEAR(v.info.spacing[a], 1.0, 1e-6) << a;
}

TEST(NiftiReader, QfacMinusOneIsLeftHanded) {
  NiftiHeader h;
  h.qformCode = 1;
  EXPECT_FALSE(readVolume([&] {
                 const std::string p = tmpPath("qfac_plus.nii");
                 writeFile(p, int16Volume(h));
                 return p;
               }()).info.leftHanded);
  h.pixdim[0] = -1; // qfac
  const std::string p = tmpPath("qfac_minus.nii");
  writeFile(p, int16Volume(h));
  EXPECT_TRUE(readVolume(p).info.leftHanded);
}
