// libFuzzer target: the DICOM series assembler. The input is a folder of slices joined by
// the separator below (at most 16 slices); each slice becomes NN.dcm in a fresh folder that
// readVolume reads as a series: grouping by series, sorting by position, spacing checks.
#include <algorithm>
#include <cstring>

#include "fuzz_input.h"

namespace {
constexpr char kSeparator[] = "--incise-slice--";
constexpr std::size_t kSeparatorSize = sizeof(kSeparator) - 1;
constexpr int kMaxSlices = 16;
} // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  namespace fs = std::filesystem;
  const fs::path dir = incise::fuzz::workDir() / "series";
  std::error_code ec;
  fs::remove_all(dir, ec);
  fs::create_directories(dir);
  const std::uint8_t* end = data + size;
  const std::uint8_t* begin = data;
  for (int slice = 0; slice < kMaxSlices; ++slice) {
    const std::uint8_t* cut =
        slice + 1 < kMaxSlices ? std::search(begin, end, kSeparator, kSeparator + kSeparatorSize)
                               : end;
    char name[16];
    std::snprintf(name, sizeof name, "%02d.dcm", slice);
    incise::fuzz::writeBytes(dir / name, begin, static_cast<std::size_t>(cut - begin));
    if (cut == end) break;
    begin = cut + kSeparatorSize;
  }
  return incise::fuzz::expectOnlyInputError(
      [&] { incise::volumes::readVolume(dir.string(), incise::fuzz::fuzzReadOptions()); });
}
