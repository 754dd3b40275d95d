// MetaImage reader: .mha with attached data and .mhd with a detached file, written by hand.
#include <filesystem>

#include <gtest/gtest.h>

#include "incise/base/error.h"
#include "incise/volumes/volume.h"
#include "volume_grid.h"
#include "volume_test_files.h"

using namespace incise::volumes;
using namespace incise::volumes::testing;

namespace {
/// 3x2x2 uint16 voxels: value 1000 + index.
Bytes voxels(bool msb) {
  Bytes b;
  for (int n = 0; n < 12; ++n) put<std::uint16_t>(b, std::uint16_t(1000 + n * 11), msb);
  return b;
}

std::string header(const std::string& extra, const std::string& dataFile) {
  return "ObjectType = Image\nNDims = 3\nDimSize = 3 2 2\nElementType = MET_USHORT\n"
         "ElementSpacing = 0.5 2 3\nOffset = 10 20 30\n"
         "TransformMatrix = 0 1 0 -1 0 0 0 0 1\n" + extra + "ElementDataFile = " + dataFile + "\n";
}

Bytes cat(const std::string& text, const Bytes& data) {
  Bytes b(text.begin(), text.end());
  b.insert(b.end(), data.begin(), data.end());
  return b;
}

void expectVolume(const Volume& v) {
  auto acc = gridOf(v)->getConstAccessor();
  for (int n = 0; n < 12; ++n)
    EXPECT_EQ(acc.getValue({n % 3, (n / 3) % 2, n / 6}), float(1000 + n * 11));
  // LPS: axis i = (0,1,0)*0.5, axis j = (-1,0,0)*2, axis k = (0,0,1)*3, origin (10,20,30);
  // RAS negates x and y.
  const openvdb::Vec3d w = gridOf(v)->transform().indexToWorld(openvdb::Vec3d(2, 1, 1));
  EXPECT_NEAR(w[0], -(10 - 2.0), 1e-9);
  EXPECT_NEAR(w[1], -(20 + 1.0), 1e-9);
  EXPECT_NEAR(w[2], 30 + 3.0, 1e-9);
  EXPECT_NEAR(v.info.origin[0], -10, 1e-9);
  EXPECT_NEAR(v.info.spacing[1], 2, 1e-9);
  EXPECT_EQ(v.info.format, "metaimage");
}
} // namespace

TEST(MetaImageReader, AttachedLittleEndian) {
  const std::string p = tmpPath("attached.mha");
  writeFile(p, cat(header("ElementByteOrderMSB = False\n", "LOCAL"), voxels(false)));
  expectVolume(readVolume(p));
}

TEST(MetaImageReader, DetachedBigEndianRelativeToHeader) {
  std::filesystem::create_directories(tmpPath("mhd_dir"));
  const std::string p = tmpPath("mhd_dir/detached.mhd");
  writeFile(p, cat(header("BinaryDataByteOrderMSB = True\n", "detached.raw"), {}));
  writeFile(tmpPath("mhd_dir/detached.raw"), voxels(true));
  expectVolume(readVolume(p));
}

TEST(MetaImageReader, CompressedAttachedAndDetached) {
  const std::string p = tmpPath("compressed.mha");
  writeFile(p, cat(header("CompressedData = True\n", "LOCAL"), zlibCompress(voxels(false))));
  expectVolume(readVolume(p));
  const std::string d = tmpPath("compressed.mhd");
  writeFile(d, cat(header("CompressedData = True\n", "compressed.zraw"), {}));
  writeFile(tmpPath("compressed.zraw"), zlibCompress(voxels(false)));
  expectVolume(readVolume(d));
}

TEST(MetaImageReader, TruncatedAndOversizedDataAreInputErrors) {
  Bytes short_ = voxels(false);
  short_.resize(20);
  const std::string p = tmpPath("short.mha");
  writeFile(p, cat(header("", "LOCAL"), short_));
  try {
    readVolume(p);
    FAIL();
  } catch (const incise::InputError& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("header says 3x2x2 uint16 (24 bytes) but the file holds 20 bytes"), std::string::npos) << m;
    EXPECT_NE(m.find("truncated"), std::string::npos) << m;
  }
  Bytes longer = voxels(false);
  longer.resize(40, 0);
  writeFile(p, cat(header("", "LOCAL"), longer));
  EXPECT_THROW(readVolume(p), incise::InputError);
  Bytes packed = zlibCompress(voxels(false));
  packed.resize(packed.size() / 2);
  writeFile(p, cat(header("CompressedData = True\n", "LOCAL"), packed));
  EXPECT_THROW(readVolume(p), incise::InputError);
  const std::string missing = tmpPath("missing_raw.mhd");
  writeFile(missing, cat(header("", "nowhere.raw"), {}));
  EXPECT_THROW(readVolume(missing), incise::InputError);
}

TEST(MetaImageReader, BadHeadersAreInputErrors) {
  const std::string p = tmpPath("bad.mha");
  for (const std::string& text :
       {std::string("NDims = 3\nDimSize = 3 2 2\nElementType = MET_USHORT\nElementSpacing = 0 1 1\nElementDataFile = LOCAL\n"),
        std::string("NDims = 3\nDimSize = 3 2 2\nElementType = MET_USHORT\nElementSpacing = 1 -1 1\nElementDataFile = LOCAL\n"),
        std::string("NDims = 3\nDimSize = 3 2 2\nElementType = MET_USHORT\nTransformMatrix = 1 0 0 1 0 0 0 0 1\nElementDataFile = LOCAL\n"),
        std::string("NDims = 3\nDimSize = 3 2 2\nElementType = MET_RGB\nElementDataFile = LOCAL\n"),
        std::string("NDims = 3\nDimSize = 3 2\nElementType = MET_USHORT\nElementDataFile = LOCAL\n"),
        std::string("NDims = 3\nDimSize = 3 2 2\nElementType = MET_USHORT\n")})
    {
      writeFile(p, cat(text, voxels(false)));
      EXPECT_THROW(readVolume(p), incise::InputError) << text;
    }
}

TEST(MetaImageReader, EmptyOrAbsurdFieldsAreInputErrors) {
  const std::string p = tmpPath("absurd.mha");
  struct Case {
    std::string text, expect;
  };
  const std::string tail = "ElementType = MET_USHORT\nElementDataFile = LOCAL\n";
  for (const Case& c : {
           Case{"NDims =\nDimSize = 3 2 2\n" + tail, "NDims"},
           Case{"NDims = 3.5\nDimSize = 3 2 2\n" + tail, "NDims"},
           Case{"NDims = 3\nDimSize = 3 2 1e300\n" + tail, "DimSize"},
           Case{"NDims = 3\nDimSize = 3 2 nan\n" + tail, "DimSize"},
           Case{"NDims = 3\nDimSize = 3 2 2\nOffset = 1e308 0 0\n" + tail, "origin"},
           Case{"NDims = 3\nDimSize = 3 2 2\nElementSpacing = 1e-30 1 1\n" + tail, "spacing"},
           Case{"NDims = 3\nDimSize = 3 2 2\nHeaderSize =\nElementType = MET_USHORT\n"
                "ElementDataFile = x.raw\n", "HeaderSize"},
           Case{"NDims = 3\nDimSize = 3 2 2\nElementType = MET_USHORT\n"
                "ElementDataFile = s%d.raw a b\n", "ElementDataFile"},
       }) {
    writeFile(p, cat(c.text, voxels(false)));
    const std::string m = inputErrorOf([&] { readVolume(p); });
    EXPECT_NE(m.find(c.expect), std::string::npos) << c.text << "\n" << m;
  }
}

TEST(MetaImageReader, ADataFileThatIsAFolderIsAnInputError) {
  // A folder opens as a stream but has no size: read as one, it once asked for 2^63 bytes.
  const std::string p = tmpPath("folder_data.mhd");
  std::filesystem::create_directories(tmpPath("a_folder"));
  for (const char* compressed : {"False", "True"}) {
    writeFile(p, cat(std::string("NDims = 3\nDimSize = 3 2 2\nElementType = MET_USHORT\nCompressedData = ") +
                         compressed + "\nElementDataFile = a_folder\n",
                     {}));
    const std::string m = inputErrorOf([&] { readVolume(p); });
    EXPECT_NE(m.find("not a file"), std::string::npos) << compressed << ": " << m;
  }
}

TEST(MetaImageReader, DimsLargerThanTheFileAreRefusedBeforeAllocating) {
  const std::string p = tmpPath("storm.mha");
  const std::string text = "NDims = 3\nDimSize = 1000 1000 500\nElementType = MET_USHORT\n"
                           "ElementDataFile = LOCAL\n";
  writeFile(p, cat(text, voxels(false)));
  std::string m = inputErrorOf([&] { readVolume(p); });
  EXPECT_NE(m.find("truncated"), std::string::npos) << m;
  writeFile(p, cat("CompressedData = True\n" + text, zlibCompress(voxels(false))));
  m = inputErrorOf([&] { readVolume(p); });
  EXPECT_NE(m.find("cannot inflate"), std::string::npos) << m;
}
