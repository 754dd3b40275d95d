// computeStats, inspectJson and inspectText.
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "incise/volumes/inspect.h"
#include "incise/volumes/phantom.h"
#include "incise/volumes/volume.h"
#include "volume_test_files.h"

using namespace incise::volumes;
using namespace incise::volumes::testing;

namespace {
/// A 10x10x1 NIfTI whose voxels hold 0..99 (0 is the background).
Volume ramp100() {
  NiftiHeader h;
  h.dim = {3, 10, 10, 1, 1, 1, 1, 1};
  Bytes b = niftiHeaderBytes(h);
  for (int n = 0; n < 100; ++n) put<std::int16_t>(b, std::int16_t(n), false);
  const std::string p = tmpPath("ramp100.nii");
  writeFile(p, b);
  return readVolume(p);
}
} // namespace

TEST(Inspect, ExactStatisticsIncludeTheBackground) {
  Volume v = ramp100();
  VolumeStats s = computeStats(v);
  EXPECT_EQ(s.minValue, 0);
  EXPECT_EQ(s.maxValue, 99);
  EXPECT_DOUBLE_EQ(s.mean, 49.5);
  ASSERT_EQ(s.percentiles.size(), 7u);
  EXPECT_EQ(s.percentiles[0].first, 1);
  EXPECT_NEAR(s.percentiles[0].second, 0.99, 1e-5); // numpy: percentile(arange(100), 1)
  EXPECT_NEAR(s.percentiles[3].second, 49.5, 1e-5);
  EXPECT_NEAR(s.percentiles[6].second, 98.01, 1e-4);
  EXPECT_FALSE(s.looksLikeHU);
  ASSERT_EQ(s.suggestedIso.size(), 1u);
  EXPECT_GT(s.suggestedIso[0].second, 0);
  EXPECT_LT(s.suggestedIso[0].second, 99);
}

TEST(Inspect, HounsfieldVolumesGetSkinAndBoneIso) {
  Volume v = makePhantom("phantom:skin-pad?spacing=1");
  VolumeStats s = computeStats(v);
  EXPECT_TRUE(s.looksLikeHU);
  ASSERT_EQ(s.suggestedIso.size(), 2u);
  EXPECT_EQ(s.suggestedIso[0], (std::pair<std::string, float>{"skin", -500}));
  EXPECT_EQ(s.suggestedIso[1], (std::pair<std::string, float>{"bone", 300}));
}

TEST(Inspect, JsonAndTextCarryEveryInfoField) {
  Volume v = ramp100();
  VolumeStats s = computeStats(v);
  nlohmann::json j = inspectJson(v, s);
  for (const char* k : {"source", "format", "dims", "spacing_mm", "direction", "origin_mm",
                        "index_to_world", "data_type", "units", "modality", "background",
                        "non_finite_voxels", "warnings", "world_bounds_mm", "stats"})
    EXPECT_TRUE(j.contains(k)) << k;
  EXPECT_EQ(j["dims"][0], 10);
  EXPECT_EQ(j["stats"]["percentiles"]["50"], 49.5);
  const std::string t = inspectText(v, s);
  for (const char* k : {"source:", "dims:", "spacing (mm):", "origin (mm):", "direction:",
                        "data type:", "units:", "modality:", "background:", "non-finite",
                        "suggested iso"})
    EXPECT_NE(t.find(k), std::string::npos) << k;
}

TEST(Inspect, JsonOfNonUtf8StringsIsValid) {
  Volume v = ramp100();
  v.info.modality = std::string("M\xff\xfeR");
  v.info.warnings.push_back(std::string("series \xc3(\x80 ok \xe2\x82\xac"));
  const std::string text = inspectJson(v, computeStats(v)).dump();
  const nlohmann::json back = nlohmann::json::parse(text);
  EXPECT_EQ(back["modality"], "M??R");
  EXPECT_EQ(back["warnings"].back(), "series ?(? ok \xe2\x82\xac"); // valid UTF-8 (the euro) kept
}

TEST(Inspect, LeftHandedIsReported) {
  Volume v = ramp100();
  EXPECT_EQ(inspectJson(v, computeStats(v))["left_handed"], false);
  v.info.leftHanded = true;
  EXPECT_NE(inspectText(v, computeStats(v)).find("left-handed:       yes"), std::string::npos);
}
