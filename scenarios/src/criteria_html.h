// Parts of report.html: the verdict and kinematics sections, and key frames as data URIs (which class.html uses too).
#pragma once

#include <string>

#include "incise/scenarios/report.h"

namespace incise::scenarios {

/// The verdict (pass or fail, each criterion with its reason) and the kinematics table, as
/// HTML sections; "" when the report has neither.
std::string verdictAndKinematicsHtml(const RunReport& report);

/// The PNG file at @p path as a data URI; "" when it cannot be read.
std::string pngDataUri(const std::string& path);

} // namespace incise::scenarios
