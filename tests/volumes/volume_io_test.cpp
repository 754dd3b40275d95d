// readVolume dispatch: unknown extensions, missing files, limits.
#include <gtest/gtest.h>

#include "incise/base/error.h"
#include "incise/volumes/volume.h"
#include "volume_test_files.h"

using namespace incise::volumes;

TEST(ReadVolume, MissingFileIsAnInputError) {
  try {
    readVolume("/nonexistent/x.nii.gz");
    FAIL();
  } catch (const incise::InputError& e) {
    EXPECT_NE(std::string(e.what()).find("/nonexistent/x.nii.gz"), std::string::npos);
  }
}

TEST(ReadVolume, UnknownExtensionIsAnInputError) {
  const std::string p = incise::volumes::testing::tmpPath("volume.xyz");
  incise::volumes::testing::writeFile(p, {1, 2, 3});
  try {
    readVolume(p);
    FAIL();
  } catch (const incise::InputError& e) {
    EXPECT_NE(std::string(e.what()).find(".nii.gz"), std::string::npos) << e.what();
  }
}

TEST(ReadVolume, NonPositiveVoxelLimitIsAnInputError) {
  ReadOptions o;
  o.maxVoxels = 0;
  EXPECT_THROW(readVolume("/nonexistent.nii", o), incise::InputError);
}

TEST(ReadVolume, VoxelsTooSmallForTheGridTransformAreAnInputError) {
  using namespace incise::volumes::testing;
  NiftiHeader h;
  h.dim = {3, 2, 2, 2, 1, 1, 1, 1};
  h.sformCode = 1;
  // 1e-6 mm axes: orthogonal, so the singularity test (relative to the axis lengths) passes,
  // but the voxel volume is below the absolute limit of OpenVDB's affine map.
  h.srow = {1e-6f, 0, 0, 0, 0, 1e-6f, 0, 0, 0, 0, 1e-6f, 0};
  Bytes b = niftiHeaderBytes(h);
  b.resize(b.size() + 8 * sizeof(std::int16_t), 0);
  const std::string p = tmpPath("tiny_voxels.nii");
  writeFile(p, b);
  try {
    readVolume(p);
    FAIL();
  } catch (const incise::InputError& e) {
    // Refused by the spacing range check, or (for spacings inside it) by the transform's.
    const std::string what = e.what();
    EXPECT_NE(what.find("tiny_voxels.nii"), std::string::npos) << what;
    EXPECT_TRUE(what.find("too small") != std::string::npos || what.find("sane range") != std::string::npos) << what;
  }
}
