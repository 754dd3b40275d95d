// class.html: the class table, the score distribution and each trainee's key frame and profiles.
#pragma once

#include <filesystem>
#include <string>

#include <nlohmann/json.hpp>

namespace incise::scenarios {

/// The page for @p cls (class.json's content); key frames are read from
/// @p dir/trainees/NAME/frames and embedded.
std::string classHtml(const nlohmann::json& cls, const std::filesystem::path& dir);

} // namespace incise::scenarios
