// DICOM reader on the pydicom test files (Debian python3-pydicom) and folders built from them.
#include <filesystem>
#include <fstream>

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
