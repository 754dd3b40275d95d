// Tissue material presets: representative small-strain values inside the published ranges
// (the README's "Materials" section gives the sources). A scenario names one with
// `material: skin` or `material: {preset: skin, ...}`; a tissue named like a preset starts
// from it.
#pragma once

#include <string>
#include <vector>

#include "incise/engine/body.h"

namespace incise::scenarios {

/// The preset names, in a fixed order: soft, skin, fat, muscle, vessel.
const std::vector<std::string>& materialPresetNames();

/// The preset @p preset (one of materialPresetNames()) with its name set to @p name.
/// @throws std::out_of_range for an unknown preset
engine::Material materialPreset(const std::string& preset, const std::string& name);

} // namespace incise::scenarios
