// DICOM reader on the pydicom test files (Debian python3-pydicom) and folders built from them.
#include <filesystem>
#include <chrono>
#include <cstring>
#include <fstream>
#include <iterator>

#include <gtest/gtest.h>

#include "incise/base/error.h"
#include "incise/volumes/volume.h"
#include "volume_grid.h"
#include "volume_test_files.h"

using namespace incise::volumes;
namespace fs = std::filesystem;

namespace {
const std::string kPydicom = "/usr/lib/python3/dist-packages/pydicom/data/test_files/";

#define REQUIRE_FILE(p) \
  if (!fs::exists(p)) GTEST_SKIP() << p << " not installed"
} // namespace

TEST(DicomReader, CtSmallIsOneSliceInHounsfieldUnits) {
  const std::string p = kPydicom + "CT_small.dcm";
  REQUIRE_FILE(p);
  Volume v = readVolume(p);
  EXPECT_EQ(v.info.format, "dicom");
  EXPECT_EQ(v.info.modality, "CT");
  EXPECT_EQ(v.info.units, "HU");
  EXPECT_EQ(v.info.dims, (std::array<int, 3>{128, 128, 1}));
  EXPECT_NEAR(v.info.spacing[0], 0.661468, 1e-5);
  // ImagePositionPatient (LPS) -158.135803, -179.035797, -75.699997 -> RAS negates x and y.
  EXPECT_NEAR(v.info.origin[0], 158.135803, 1e-4);
  EXPECT_NEAR(v.info.origin[1], 179.035797, 1e-4);
  EXPECT_NEAR(v.info.origin[2], -75.699997, 1e-4);
  const openvdb::Vec3d w = gridOf(v)->transform().indexToWorld(openvdb::Vec3d(10, 0, 0));
  EXPECT_NEAR(w[0], 158.135803 - 10 * 0.661468, 1e-3); // row direction +x in LPS
  EXPECT_GT(gridOf(v)->activeVoxelCount(), 1000u);
}

TEST(DicomReader, EveryTransferSyntaxDecodesToTheSameVoxels) {
  const std::string ref = kPydicom + "MR_small.dcm";
  REQUIRE_FILE(ref);
  Volume a = readVolume(ref);
  EXPECT_EQ(a.info.modality, "MR");
  EXPECT_EQ(a.info.units, "raw");
  auto accA = gridOf(a)->getConstAccessor();
  for (const char* name : {"MR_small_bigendian.dcm", "MR_small_expb.dcm", "MR_small_implicit.dcm",
                           "MR_small_RLE.dcm", "MR_small_jp2klossless.dcm",
                           "MR_small_jpeg_ls_lossless.dcm", "MR_small_padded.dcm"}) {
    const std::string p = kPydicom + name;
    if (!fs::exists(p)) continue;
    Volume b = readVolume(p);
    ASSERT_EQ(b.info.dims, a.info.dims) << name;
    auto accB = gridOf(b)->getConstAccessor();
    int diffs = 0;
    for (int j = 0; j < a.info.dims[1]; ++j)
      for (int i = 0; i < a.info.dims[0]; ++i)
        diffs += accA.getValue({i, j, 0}) != accB.getValue({i, j, 0});
    EXPECT_EQ(diffs, 0) << name;
  }
}

TEST(DicomReader, TruncatedFileIsAnInputError) {
  const std::string p = kPydicom + "MR_truncated.dcm";
  REQUIRE_FILE(p);
  try {
    readVolume(p);
    FAIL();
  } catch (const incise::InputError& e) {
    EXPECT_NE(std::string(e.what()).find("MR_truncated.dcm"), std::string::npos) << e.what();
  }
}

TEST(DicomReader, FolderWithoutImagesIsAnInputError) {
  const std::string dir = incise::volumes::testing::tmpPath("dicom_empty");
  fs::create_directories(dir);
  std::ofstream(dir + "/README.txt") << "not an image\n";
  try {
    readVolume(dir);
    FAIL();
  } catch (const incise::InputError& e) {
    EXPECT_NE(std::string(e.what()).find("no DICOM images"), std::string::npos) << e.what();
  }
}

TEST(DicomReader, SeveralSeriesTakeTheLargestAndWarn) {
  const std::string ct = kPydicom + "CT_small.dcm", mr = kPydicom + "MR_small.dcm";
  REQUIRE_FILE(ct);
  REQUIRE_FILE(mr);
  const std::string dir = incise::volumes::testing::tmpPath("dicom_two_series");
  fs::remove_all(dir);
  fs::create_directories(dir);
  fs::copy_file(ct, dir + "/a.dcm");
  fs::copy_file(mr, dir + "/b.dcm");
  Volume v = readVolume(dir);
  ASSERT_FALSE(v.info.warnings.empty());
  EXPECT_NE(v.info.warnings[0].find("series"), std::string::npos);
  EXPECT_THROW(readVolume(dir + "?series=1.2.3.nonexistent"), incise::InputError);
}

namespace {
using incise::volumes::testing::Bytes;

Bytes readBytes(const std::string& p) {
  std::ifstream in(p, std::ios::binary);
  return Bytes(std::istreambuf_iterator<char>(in), {});
}

/// Overwrites the value of the explicit-VR little-endian US element (0028,elem) of @p b.
void patchUs(Bytes& b, std::uint16_t elem, std::uint16_t value) {
  const unsigned char tag[8] = {0x28, 0x00, static_cast<unsigned char>(elem & 0xff),
                                static_cast<unsigned char>(elem >> 8), 'U', 'S', 2, 0};
  for (std::size_t i = 132; i + 10 <= b.size(); ++i)
    if (std::memcmp(b.data() + i, tag, 8) == 0) {
      b[i + 8] = static_cast<unsigned char>(value & 0xff);
      b[i + 9] = static_cast<unsigned char>(value >> 8);
      return;
    }
  ADD_FAILURE() << "no (0028," << std::hex << elem << ") US element";
}
} // namespace

TEST(DicomReader, ImpossiblePixelModuleIsAnInputErrorNamingTheField) {
  const std::string ref = kPydicom + "MR_small.dcm";
  REQUIRE_FILE(ref);
  struct Case {
    std::uint16_t elem, value;
    const char* field;
  };
  const std::string p = incise::volumes::testing::tmpPath("pixel_module.dcm");
  for (const Case& c : {Case{0x0002, 0, "SamplesPerPixel"}, Case{0x0002, 12, "SamplesPerPixel"},
                        Case{0x0100, 1, "BitsAllocated"}, Case{0x0100, 7, "BitsAllocated"},
                        Case{0x0100, 12, "BitsAllocated"}, Case{0x0101, 20, "BitsStored"},
                        Case{0x0101, 0, "BitsStored"}, Case{0x0102, 3, "HighBit"},
                        Case{0x0010, 128, "PixelData"}, Case{0x0011, 0, "Rows x Columns"}}) {
    Bytes b = readBytes(ref);
    patchUs(b, c.elem, c.value);
    incise::volumes::testing::writeFile(p, b);
    const std::string m = incise::volumes::testing::inputErrorOf([&] { readVolume(p); });
    EXPECT_NE(m.find(c.field), std::string::npos) << c.field << "=" << c.value << ": " << m;
    EXPECT_NE(m.find(p), std::string::npos) << m;
  }
}

TEST(DicomReader, Jpeg2000StreamDisagreeingWithRowsIsAnInputError) {
  const std::string ref = kPydicom + "MR_small_jp2klossless.dcm";
  REQUIRE_FILE(ref);
  Bytes b = readBytes(ref);
  patchUs(b, 0x0010, 80); // Rows 64 -> 80: OpenJPEG would write past its buffer
  const std::string p = incise::volumes::testing::tmpPath("j2k_rows.dcm");
  incise::volumes::testing::writeFile(p, b);
  const std::string m = incise::volumes::testing::inputErrorOf([&] { readVolume(p); });
  EXPECT_NE(m.find("JPEG 2000"), std::string::npos) << m;
}

TEST(DicomReader, DroppedOrFlippedBytesNeverCrash) {
  // Damage anywhere in the header: each file either reads or gives an InputError (GDCM's
  // assertions, such as FileMetaInformation::ReadCompat, fire in the child process).
  const std::string ref = kPydicom + "MR_small.dcm";
  REQUIRE_FILE(ref);
  const Bytes good = readBytes(ref);
  const std::string p = incise::volumes::testing::tmpPath("damaged.dcm");
  ReadOptions options;
  options.decoderTimeoutSeconds = 5;
  int errors = 0, reads = 0;
  for (std::size_t at = 128; at < 1200 && at < good.size(); at += 23) {
    for (int mode = 0; mode < 2; ++mode) {
      Bytes b = good;
      if (mode == 0) b.erase(b.begin() + std::ptrdiff_t(at));
      else b[at] ^= 0x5a;
      incise::volumes::testing::writeFile(p, b);
      const auto t0 = std::chrono::steady_clock::now();
      try {
        readVolume(p, options);
        ++reads;
      } catch (const incise::InputError& e) {
        ++errors;
        EXPECT_NE(std::string(e.what()).find(p), std::string::npos) << e.what();
      }
      const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      EXPECT_LT(s, 1.0) << "byte " << at << (mode == 0 ? " dropped" : " flipped");
    }
  }
  EXPECT_GT(errors, 0);
  EXPECT_GT(reads + errors, 40);
}

TEST(DicomReader, InProcessDecodeGivesTheSameVolume) {
  const std::string ref = kPydicom + "CT_small.dcm";
  REQUIRE_FILE(ref);
  ReadOptions direct;
  direct.isolateDecoders = false;
  Volume a = readVolume(ref), b = readVolume(ref, direct);
  EXPECT_EQ(a.info.dims, b.info.dims);
  EXPECT_EQ(a.info.indexToWorld, b.info.indexToWorld);
  EXPECT_EQ(a.info.warnings, b.info.warnings);
  EXPECT_EQ(gridOf(a)->activeVoxelCount(), gridOf(b)->activeVoxelCount());
  auto accB = gridOf(b)->getConstAccessor();
  for (auto it = gridOf(a)->cbeginValueOn(); it; ++it) ASSERT_EQ(accB.getValue(it.getCoord()), *it);
}
