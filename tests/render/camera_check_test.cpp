#include <gtest/gtest.h>

#include "incise/render/camera_check.h"

namespace incise::render {
namespace {

const std::array<float, 3> kMin{-20, -20, -20}, kMax{20, 20, 20};

bool mentions(const std::vector<std::string>& warnings, const std::string& word) {
  for (const auto& w : warnings)
    if (w.find(word) != std::string::npos)
      return true;
  return false;
}

TEST(CameraWarnings, GoodCameraHasNone) {
  Camera c;
  c.eye = {0, -200, 150};
  EXPECT_TRUE(cameraWarnings(c, kMin, kMax, 16.f / 9.f).empty());
}

TEST(CameraWarnings, EyeInsideBounds) {
  Camera c;
  c.eye = {1, 2, 3};
  c.target = {0, 10, 3};
  EXPECT_TRUE(mentions(cameraWarnings(c, kMin, kMax, 1.f), "inside"));
}

TEST(CameraWarnings, LookingAway) {
  Camera c;
  c.eye = {0, -200, 0};
  c.target = {0, -400, 0}; // the mesh is behind the eye
  EXPECT_TRUE(mentions(cameraWarnings(c, kMin, kMax, 1.f), "behind"));
}

TEST(CameraWarnings, MeshOutsideFieldOfView) {
  Camera c;
  c.eye = {0, -200, 0};
  c.target = {300, -200, 0}; // looking sideways, 90 degrees off
  c.up = {0, 0, 1};
  const auto w = cameraWarnings(c, kMin, kMax, 1.f);
  ASSERT_FALSE(w.empty());
  EXPECT_TRUE(mentions(w, "field of view") || mentions(w, "behind"));
}

TEST(CameraWarnings, BeyondFarPlane) {
  Camera c;
  c.eye = {0, -200, 0};
  c.target = {0, 0, 0};
  c.farMm = 100;
  EXPECT_TRUE(mentions(cameraWarnings(c, kMin, kMax, 1.f), "farMm"));
}

TEST(ViewProjection, TargetMapsToScreenCentre) {
  Camera c;
  c.eye = {30, -100, 70};
  c.target = {5, 6, 7};
  const auto m = viewProjection(c, 1.5f);
  float clip[4];
  for (int r = 0; r < 4; ++r)
    clip[r] = m[r] * 5 + m[4 + r] * 6 + m[8 + r] * 7 + m[12 + r];
  EXPECT_NEAR(clip[0] / clip[3], 0, 1e-5);
  EXPECT_NEAR(clip[1] / clip[3], 0, 1e-5);
  EXPECT_GT(clip[3], 0);
}

} // namespace
} // namespace incise::render
