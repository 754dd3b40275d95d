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
