#include <gtest/gtest.h>

#include <filesystem>

#include "incise/base/error.h"
#include "incise/render/png_queue.h"

#include "test_meshes.h"

namespace incise::render {
namespace {

Image solid(std::uint8_t v) { return Image{16, 8, std::vector<std::uint8_t>(16 * 8 * 3, v)}; }

TEST(PngWriterQueue, WritesEverythingInOrderAndFlushes) {
  const std::string dir = test::tmpPath("png_queue");
  std::filesystem::create_directories(dir);
  PngWriterQueue queue(2, 1);
  for (int i = 0; i < 10; ++i) {
    queue.push(solid(std::uint8_t(i * 20)), dir + "/frame_" + std::to_string(i) + ".png");
    EXPECT_LE(queue.pending(), 2u); // bounded: push blocks instead of growing the queue
  }
  queue.flush();
  EXPECT_EQ(queue.pending(), 0u);
  for (int i = 0; i < 10; ++i) {
    const Image im = readPng(dir + "/frame_" + std::to_string(i) + ".png");
    EXPECT_EQ(im.rgb[0], std::uint8_t(i * 20));
  }
}

TEST(PngWriterQueue, ErrorIsRethrownOnFlushThenQueueRecovers) {
  const std::string dir = test::tmpPath("png_queue");
  std::filesystem::create_directories(dir);
  PngWriterQueue queue(4);
  queue.push(solid(1), "/nonexistent-dir/frame.png");
  EXPECT_THROW(queue.flush(), InputError);
  queue.push(solid(2), dir + "/after_error.png");
  EXPECT_NO_THROW(queue.flush());
  EXPECT_EQ(readPng(dir + "/after_error.png").rgb[0], 2);
}

TEST(PngWriterQueue, DestructorWritesWhatIsQueued) {
  const std::string path = test::tmpPath("png_queue_destructor.png");
  std::filesystem::remove(path);
  {
    PngWriterQueue queue(8);
    queue.push(solid(7), path);
  }
  EXPECT_EQ(readPng(path).rgb[0], 7);
}

TEST(PngWriterQueue, RejectsBadOptions) {
  EXPECT_THROW(PngWriterQueue(0), std::invalid_argument);
  EXPECT_THROW(PngWriterQueue(1, 10), std::invalid_argument);
}

} // namespace
} // namespace incise::render
