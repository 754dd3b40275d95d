// libFuzzer target: the scenario parser on YAML text. Relative paths in the scenario resolve
// against an empty folder, so a volume path names no real file.
#include "incise/scenarios/scenario.h"

#include "fuzz_input.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string yaml(reinterpret_cast<const char*>(data), size);
  const std::string baseDir = incise::fuzz::workDir().string();
  return incise::fuzz::expectOnlyInputError(
      [&] { incise::scenarios::parseScenarioString(yaml, "fuzz.yaml", baseDir); });
}
