// NRRD reader: attached and detached, raw and gzip, with hand-written headers.
#include <gtest/gtest.h>

#include "incise/base/error.h"
#include "incise/volumes/volume.h"
#include "volume_grid.h"
#include "volume_test_files.h"

using namespace incise::volumes;
using namespace incise::volumes::testing;

namespace {
/// 2x3x2 int32 voxels: -5000 + 37 * index.
Bytes voxels(bool big) {
  Bytes b;
  for (int n = 0; n < 12; ++n) put<std::int32_t>(b, -5000 + 37 * n, big);
  return b;
}

std::string header(const std::string& space, const std::string& extra) {
  return "NRRD0004\n# a comment\ntype: int\ndimension: 3\nspace: " + space +
         "\nsizes: 2 3 2\nspace directions: (0,1.5,0) (2,0,0) (0,0.5,3)\n"
         "space origin: (1,2,3)\nkinds: domain domain domain\n" + extra;
}

Bytes cat(const std::string& text, const Bytes& data) {
  Bytes b(text.begin(), text.end());
  b.insert(b.end(), data.begin(), data.end());
  return b;
}

/// World position of voxel (1,2,1) in the file's own space.
std::array<double, 3> fileWorld() { return {1 + 2 * 2.0, 2 + 1.5 + 0.5, 3 + 3.0}; }

void expectVolume(const Volume& v, std::array<double, 3> sign) {
  auto acc = gridOf(v)->getConstAccessor();
  for (int n = 0; n < 12; ++n)
    EXPECT_EQ(acc.getValue({n % 2, (n / 2) % 3, n / 6}), float(-5000 + 37 * n));
  const openvdb::Vec3d w = gridOf(v)->transform().indexToWorld(openvdb::Vec3d(1, 2, 1));
  const auto f = fileWorld();
  for (int a = 0; a < 3; ++a) EXPECT_NEAR(w[a], sign[a] * f[a], 1e-9) << a;
  EXPECT_EQ(v.info.format, "nrrd");
  EXPECT_EQ(v.info.dataType, "int32");
}
} // namespace

TEST(NrrdReader, AttachedRawLpsIsConvertedToRas) {
  const std::string p = tmpPath("lps.nrrd");
  writeFile(p, cat(header("left-posterior-superior", "endian: little\nencoding: raw\n\n"), voxels(false)));
  expectVolume(readVolume(p), {-1, -1, 1});
}

TEST(NrrdReader, AttachedGzipRasBigEndian) {
  const std::string p = tmpPath("ras.nrrd");
  writeFile(p, cat(header("RAS", "endian: big\nencoding: gzip\n\n"), gzipCompress(voxels(true))));
  expectVolume(readVolume(p), {1, 1, 1});
}

TEST(NrrdReader, DetachedSingleFileWithByteSkipAndLeftAnterior) {
  const std::string p = tmpPath("detached.nhdr");
  writeFile(p, cat(header("left-anterior-superior",
                          "endian: little\nencoding: raw\nbyte skip: 5\ndata file: detached.raw\n"), {}));
  Bytes data(5, 0xAB);
  Bytes v = voxels(false);
  data.insert(data.end(), v.begin(), v.end());
  writeFile(tmpPath("detached.raw"), data);
  expectVolume(readVolume(p), {-1, 1, 1});
}

TEST(NrrdReader, DetachedPatternAndListFiles) {
  Bytes v = voxels(false);
  writeFile(tmpPath("slice.1"), Bytes(v.begin(), v.begin() + 24));
  writeFile(tmpPath("slice.2"), Bytes(v.begin() + 24, v.end()));
  const std::string p = tmpPath("pattern.nhdr");
  writeFile(p, cat(header("RAS", "endian: little\nencoding: raw\ndata file: slice.%d 1 2 1\n"), {}));
  expectVolume(readVolume(p), {1, 1, 1});
  const std::string l = tmpPath("list.nhdr");
  writeFile(l, cat(header("RAS", "endian: little\nencoding: raw\ndata file: LIST\nslice.1\nslice.2\n"), {}));
  expectVolume(readVolume(l), {1, 1, 1});
}

TEST(NrrdReader, SpacingsWithoutSpaceDirections) {
  const std::string p = tmpPath("spacings.nrrd");
  writeFile(p, cat("NRRD0004\ntype: int32\ndimension: 3\nsizes: 2 3 2\nspacings: 0.5 0.25 4\n"
                   "endian: little\nencoding: raw\n\n", voxels(false)));
  Volume v = readVolume(p);
  const openvdb::Vec3d w = gridOf(v)->transform().indexToWorld(openvdb::Vec3d(1, 2, 1));
  EXPECT_NEAR(w[0], 0.5, 1e-12);
  EXPECT_NEAR(w[1], 0.5, 1e-12);
  EXPECT_NEAR(w[2], 4, 1e-12);
  // 3D-left-handed mirrors y.
  writeFile(p, cat("NRRD0004\ntype: int32\ndimension: 3\nsizes: 2 3 2\nspacings: 0.5 0.25 4\n"
                   "space: 3D-left-handed\nendian: little\nencoding: raw\n\n", voxels(false)));
  EXPECT_NEAR(gridOf(readVolume(p))->transform().indexToWorld(openvdb::Vec3d(1, 2, 1))[1], -0.5,
              1e-12);
}

TEST(NrrdReader, BadFilesAreInputErrors) {
  const std::string p = tmpPath("bad.nrrd");
  Bytes short_ = voxels(false);
  short_.resize(30);
  writeFile(p, cat(header("RAS", "endian: little\nencoding: raw\n\n"), short_));
  try {
    readVolume(p);
    FAIL();
  } catch (const incise::InputError& e) {
    EXPECT_NE(std::string(e.what()).find("header says 2x3x2 int32 (48 bytes) but the file holds 30 bytes"), std::string::npos) << e.what();
  }
  Bytes packed = gzipCompress(voxels(false));
  packed.resize(packed.size() - 12);
  writeFile(p, cat(header("RAS", "endian: little\nencoding: gzip\n\n"), packed));
  EXPECT_THROW(readVolume(p), incise::InputError);
  for (const std::string& h :
       {std::string("NRRD0004\ntype: int32\ndimension: 3\nsizes: 2 3 2\nspacings: 0 1 1\nendian: little\nencoding: raw\n\n"),
        std::string("NRRD0004\ntype: int32\ndimension: 3\nsizes: 2 3 2\nspace: RAS\nspace directions: (1,0,0) (2,0,0) (0,0,1)\nendian: little\nencoding: raw\n\n"),
        std::string("NRRD0004\ntype: int32\ndimension: 3\nsizes: 2 3 2\nendian: little\nencoding: bzip2\n\n"),
        std::string("NRRD0004\ntype: block\ndimension: 3\nsizes: 2 3 2\nendian: little\nencoding: raw\n\n"),
        std::string("NRRD0004\ntype: int32\ndimension: 3\nsizes: 2 3 2\nspace: martian\nspace directions: (1,0,0) (0,1,0) (0,0,1)\nendian: little\nencoding: raw\n\n"),
        std::string("NRRD0004\ntype: int32\ndimension: 3\nsizes: 200000 300000 200000\nendian: little\nencoding: raw\n\n"),
        std::string("not a nrrd\n")}) {
    writeFile(p, cat(h, voxels(false)));
    EXPECT_THROW(readVolume(p), incise::InputError) << h;
  }
}

TEST(NrrdReader, EmptyOrAbsurdFieldsAreInputErrors) {
  const std::string p = tmpPath("absurd.nrrd");
  struct Case {
    std::string text, expect;
  };
  for (const Case& c : {
           Case{header("RAS", "endian: little\nencoding: raw\nline skip:\n\n"), "line skip"},
           Case{header("RAS", "endian: little\nencoding: raw\nbyte skip: x\n\n"), "byte skip"},
           Case{"NRRD0004\ntype: int\ndimension:\nsizes: 2 3 2\nendian: little\nencoding: raw\n\n",
                "dimension"},
           Case{"NRRD0004\ntype: int\ndimension: 3\nsizes: 2 3 1e300\nendian: little\nencoding: raw\n\n",
                "sizes"},
           Case{"NRRD0004\ntype: int\ndimension: 3\nsizes: 2 3 2\nspacings: 1 NaN 1\nendian: little\n"
                "encoding: raw\n\n",
                "spacings"},
           Case{"NRRD0004\ntype: int\ndimension: 3\nsizes: 2 3 2\nspacings: 1 1e-9 1\nendian: little\n"
                "encoding: raw\n\n",
                "spacing"},
           Case{header("RAS", "endian: little\nencoding: raw\ndata file: s%d.raw 0 z\n\n"), "data file"},
       }) {
    writeFile(p, cat(c.text, voxels(false)));
    const std::string m = inputErrorOf([&] { readVolume(p); });
    EXPECT_NE(m.find(c.expect), std::string::npos) << c.text << "\n" << m;
  }
}

TEST(NrrdReader, DimsLargerThanTheFileAreRefusedBeforeAllocating) {
  const std::string p = tmpPath("storm.nrrd");
  const std::string text = "NRRD0004\ntype: short\ndimension: 3\nsizes: 1000 1000 500\n"
                           "endian: little\nencoding: ";
  writeFile(p, cat(text + "raw\n\n", voxels(false)));
  std::string m = inputErrorOf([&] { readVolume(p); });
  EXPECT_NE(m.find("truncated"), std::string::npos) << m;
  writeFile(p, cat(text + "gzip\n\n", gzipCompress(voxels(false))));
  m = inputErrorOf([&] { readVolume(p); });
  EXPECT_NE(m.find("cannot inflate"), std::string::npos) << m;
}

TEST(NrrdReader, LeftHandedSpaceIsReportedInInfo) {
  const std::string p = tmpPath("handed.nrrd");
  writeFile(p, cat(header("3D-left-handed", "endian: little\nencoding: raw\n\n"), voxels(false)));
  // space directions (0,1.5,0) (2,0,0) (0,0.5,3) already mirror (det < 0); negating y in a
  // left-handed space mirrors them back.
  EXPECT_FALSE(readVolume(p).info.leftHanded);
  writeFile(p, cat(header("RAS", "endian: little\nencoding: raw\n\n"), voxels(false)));
  EXPECT_TRUE(readVolume(p).info.leftHanded);
}
