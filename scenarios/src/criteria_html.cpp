// The verdict and kinematics sections of report.html.
#include "criteria_html.h"

#include <sstream>

#include "incise/base/format.h"

namespace incise::scenarios {

std::string verdictAndKinematicsHtml(const RunReport& r) {
  std::ostringstream o;
  if (r.verdict) {
    o << "<section><h2>Criteria: <span class='" << (r.verdict->pass ? "good'>pass" : "bad'>fail")
      << "</span></h2><table><tr><th>criterion</th><th>metric</th><th>result</th><th>why</th></tr>";
    for (const CriterionResult& c : r.verdict->results)
      o << "<tr><td>" << htmlEscape(c.name) << "</td><td><code>" << htmlEscape(c.metric) << "</code></td><td class='"
        << (c.pass ? "good'>pass" : "bad'>fail") << "</td><td>" << htmlEscape(c.reason) << "</td></tr>";
    o << "</table></section>";
  }
  if (!r.kinematics.empty()) {
    o << "<section><h2>Kinematics</h2><table><tr><th>instrument</th><th>time</th><th>in tissue</th>"
         "<th>path length</th><th>strokes</th><th>mean speed</th><th>peak speed</th><th>idle</th></tr>";
    for (const KinematicsSection& k : r.kinematics)
      o << "<tr><td>" << htmlEscape(k.instrument) << "</td><td>" << fmt(k.timeS, 4) << " s</td><td>"
        << fmt(k.timeInTissueS, 4) << " s</td><td>" << fmt(k.pathLengthMm, 4) << " mm</td><td>" << k.strokes
        << "</td><td>" << fmt(k.meanSpeedMmS, 3) << " mm/s</td><td>" << fmt(k.peakSpeedMmS, 3) << " mm/s</td><td>"
        << fmt(k.idleS, 3) << " s</td></tr>";
    o << "</table></section>";
  }
  return o.str();
}

} // namespace incise::scenarios
