#include <gtest/gtest.h>

#include <filesystem>

#include "incise/base/atomic_file.h"
#include "incise/base/error.h"
#include "incise/render/png_queue.h"
#include "incise/render/renderer.h"

#include "test_meshes.h"

namespace incise::render {
namespace {

Image gradient(int w, int h) {
  Image im{w, h, std::vector<std::uint8_t>(std::size_t(w) * h * 3)};
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      std::uint8_t* p = &im.rgb[3 * (std::size_t(y) * w + x)];
      p[0] = std::uint8_t(x * 7);
      p[1] = std::uint8_t(y * 13);
      p[2] = std::uint8_t((x ^ y) * 3);
    }
  return im;
}

TEST(Png, RoundTripIsExact) {
  const std::string dir = test::tmpPath("png_io");
  std::filesystem::create_directories(dir);
  const Image im = gradient(37, 21); // odd width: rows are not 4-byte aligned
  for (int level : {0, 1, 6, 9}) {
    const std::string path = dir + "/round_trip_" + std::to_string(level) + ".png";
    writePng(im, path, level);
    const Image back = readPng(path);
    EXPECT_EQ(back.width, 37);
    EXPECT_EQ(back.height, 21);
    EXPECT_EQ(back.rgb, im.rgb) << "level " << level;
  }
  writePng(im, dir + "/default.png");
  EXPECT_EQ(readPng(dir + "/default.png").rgb, im.rgb);
  // The temporary file is gone after the rename.
  for (const auto& entry : std::filesystem::directory_iterator(dir))
    EXPECT_EQ(entry.path().string().find(".tmp-"), std::string::npos) << entry.path();
}

TEST(Png, BadInputsThrow) {
  EXPECT_THROW(writePng(Image{2, 2, {1, 2, 3}}, test::tmpPath("bad.png")), std::invalid_argument);
  EXPECT_THROW(writePng(gradient(2, 2), "/nonexistent-dir/x.png"), InputError);
  EXPECT_THROW(readPng("/nonexistent-dir/x.png"), InputError);
  const std::string notPng = test::tmpPath("not_a.png");
  writeFileAtomically(notPng, [](std::ostream& os) { os << "hello"; });
  EXPECT_THROW(readPng(notPng), InputError);
}

} // namespace
} // namespace incise::render
