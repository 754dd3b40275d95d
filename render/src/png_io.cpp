// PNG encoding and decoding with libpng. Encoding goes to memory first, so the file itself is
// written in one go under a temporary name (no half-written frame is ever visible).
#include <png.h>

#include <csetjmp>
#include <cstring>
#include <fstream>
#include <iterator>
#include <stdexcept>

#include "incise/base/atomic_file.h"
#include "incise/base/error.h"
#include "incise/render/png_queue.h"
#include "incise/render/renderer.h"

namespace incise::render {
namespace {

struct MemoryOut {
  std::vector<std::uint8_t>* bytes;
  bool failed = false;
};

void writeToMemory(png_structp png, png_bytep data, png_size_t length) {
  auto* out = static_cast<MemoryOut*>(png_get_io_ptr(png));
  try {
    out->bytes->insert(out->bytes->end(), data, data + length);
  } catch (...) {
    out->failed = true;
    png_error(png, "out of memory");
  }
}

void flushNothing(png_structp) {}

// Returns nullptr on success or a static error text. Kept free of objects with destructors
// between setjmp and the end, because libpng reports errors by longjmp.
const char* encode(const std::uint8_t* rgb, int width, int height, int level,
                   std::vector<png_bytep>& rows, MemoryOut& out) {
  png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, nullptr, nullptr, nullptr);
  if (!png)
    return "png_create_write_struct failed";
  png_infop info = png_create_info_struct(png);
  if (!info) {
    png_destroy_write_struct(&png, nullptr);
    return "png_create_info_struct failed";
  }
  if (setjmp(png_jmpbuf(png))) {
    png_destroy_write_struct(&png, &info);
    return "libpng failed to encode the image";
  }
  png_set_write_fn(png, &out, writeToMemory, flushNothing);
  png_set_IHDR(png, info, png_uint_32(width), png_uint_32(height), 8, PNG_COLOR_TYPE_RGB,
               PNG_INTERLACE_NONE, PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
  png_set_compression_level(png, level);
  // Fast levels skip adaptive filtering: on rendered frames (flat background, smooth shading)
  // it costs about half the encoding time at level 1 and saves only a few per cent of size.
  if (level <= 2)
    png_set_filter(png, 0, PNG_FILTER_NONE);
  else if (level == 3)
    png_set_filter(png, 0, PNG_FILTER_SUB);
  for (int y = 0; y < height; ++y)
    rows[std::size_t(y)] = const_cast<png_bytep>(rgb + std::size_t(y) * std::size_t(width) * 3);
  png_set_rows(png, info, rows.data());
  png_write_png(png, info, PNG_TRANSFORM_IDENTITY, nullptr);
  png_destroy_write_struct(&png, &info);
  return nullptr;
}

} // namespace

void writePng(const Image& image, const std::string& path, int compressionLevel) {
  if (image.width <= 0 || image.height <= 0 ||
      image.rgb.size() != std::size_t(image.width) * std::size_t(image.height) * 3)
    throw std::invalid_argument("writePng(" + path + "): image is " + std::to_string(image.width) +
                                "x" + std::to_string(image.height) + " with " +
                                std::to_string(image.rgb.size()) +
                                " bytes; expected width*height*3 > 0 bytes");
  if (compressionLevel < 0 || compressionLevel > 9)
    throw std::invalid_argument("writePng: compressionLevel " + std::to_string(compressionLevel) +
                                " is outside 0..9");
  std::vector<std::uint8_t> bytes;
  bytes.reserve(image.rgb.size() / 4 + 1024);
  MemoryOut out{&bytes};
  std::vector<png_bytep> rows(std::size_t(image.height));
  if (const char* error =
          encode(image.rgb.data(), image.width, image.height, compressionLevel, rows, out))
    throw std::runtime_error("writePng(" + path + "): " + error);
  writeFileAtomically(
      path,
      [&](std::ostream& os) {
        os.write(reinterpret_cast<const char*>(bytes.data()), std::streamsize(bytes.size()));
      },
      true);
}

void writePng(const Image& image, const std::string& path) { writePng(image, path, 6); }

Image readPng(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in)
    throw InputError(path + ": cannot open PNG file; check that it exists and is readable");
  const std::vector<char> bytes((std::istreambuf_iterator<char>(in)),
                                std::istreambuf_iterator<char>());
  png_image png;
  std::memset(&png, 0, sizeof png);
  png.version = PNG_IMAGE_VERSION;
  if (!png_image_begin_read_from_memory(&png, bytes.data(), bytes.size()))
    throw InputError(path + ": not a readable PNG (" + png.message + ")");
  // Read as RGBA and drop alpha ourselves: the simplified API would otherwise composite.
  png.format = PNG_FORMAT_RGBA;
  std::vector<std::uint8_t> rgba(PNG_IMAGE_SIZE(png));
  if (!png_image_finish_read(&png, nullptr, rgba.data(), 0, nullptr)) {
    const std::string message = png.message;
    png_image_free(&png);
    throw InputError(path + ": corrupt PNG (" + message + ")");
  }
  Image image;
  image.width = int(png.width);
  image.height = int(png.height);
  const std::size_t count = std::size_t(png.width) * png.height;
  image.rgb.resize(3 * count);
  for (std::size_t i = 0; i < count; ++i)
    std::memcpy(&image.rgb[3 * i], &rgba[4 * i], 3);
  return image;
}

} // namespace incise::render
