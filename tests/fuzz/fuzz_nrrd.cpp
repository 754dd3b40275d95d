// libFuzzer target: the nrrd reader on one file (extension .nrrd) through readVolume.
#include "fuzz_input.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string path = incise::fuzz::writeInput(data, size, ".nrrd");
  return incise::fuzz::expectOnlyInputError(
      [&] { incise::volumes::readVolume(path, incise::fuzz::fuzzReadOptions()); });
}
