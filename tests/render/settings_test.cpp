#include <gtest/gtest.h>

#include "incise/base/error.h"
#include "incise/render/renderer.h"

namespace incise::render {
namespace {

std::string messageOf(const RenderSettings& s) {
  try {
    validateSettings(s);
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
}

TEST(ValidateSettings, DefaultsAreValid) { EXPECT_NO_THROW(validateSettings(RenderSettings{})); }

TEST(ValidateSettings, ZeroWidthNamesTheFieldAndRange) {
  RenderSettings s;
  s.width = 0;
  const std::string m = messageOf(s);
  EXPECT_NE(m.find("render.width"), std::string::npos) << m;
  EXPECT_NE(m.find("1..16384"), std::string::npos) << m;
}

TEST(ValidateSettings, HeightAboveLimitThrows) {
  RenderSettings s;
  s.height = 16385;
  EXPECT_NE(messageOf(s).find("render.height = 16385"), std::string::npos);
  s.height = 16384;
  EXPECT_NO_THROW(validateSettings(s));
}

TEST(ValidateSettings, OtherFields) {
  RenderSettings s;
  s.samples = -1;
  EXPECT_THROW(validateSettings(s), InputError);
  s = {};
  s.creaseAngleDeg = 200;
  EXPECT_THROW(validateSettings(s), InputError);
  s = {};
  s.lightDir = {0, 0, 0};
  EXPECT_THROW(validateSettings(s), InputError);
  s = {};
  s.heatMap = true;
  s.heatMin = s.heatMax = 2;
  EXPECT_THROW(validateSettings(s), InputError);
}

TEST(ValidateSettings, RendererConstructorValidatesBeforeTouchingEgl) {
  RenderSettings s;
  s.width = 0;
  EXPECT_THROW(Renderer{s}, InputError);
}

TEST(ValidateCamera, RejectsDegenerateCameras) {
  EXPECT_NO_THROW(validateCamera(Camera{}));
  Camera c;
  c.target = c.eye;
  EXPECT_THROW(validateCamera(c), InputError);
  c = {};
  c.up = {0, 200, -150}; // along the view direction
  EXPECT_THROW(validateCamera(c), InputError);
  c = {};
  c.fovYDeg = 180;
  EXPECT_THROW(validateCamera(c), InputError);
  c = {};
  c.nearMm = 10;
  c.farMm = 5;
  EXPECT_THROW(validateCamera(c), InputError);
}

TEST(CompareImages, CountsPixelsAboveTolerance) {
  Image a{2, 1, {0, 0, 0, 100, 100, 100}};
  Image b = a;
  EXPECT_EQ(compareImages(a, b).differing, 0u);
  b.rgb[4] = 125; // 25 > 24
  const ImageDiff d = compareImages(a, b, 24);
  EXPECT_TRUE(d.sameSize);
  EXPECT_EQ(d.differing, 1u);
  EXPECT_DOUBLE_EQ(d.fraction, 0.5);
  EXPECT_EQ(d.maxDifference, 25);
  b.rgb[4] = 124;
  EXPECT_EQ(compareImages(a, b, 24).differing, 0u);
  Image c{1, 1, {0, 0, 0}};
  EXPECT_FALSE(compareImages(a, c).sameSize);
}

} // namespace
} // namespace incise::render
