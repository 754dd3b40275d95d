// class.html: a self-contained page (inline SVG, key frames as data URIs).
#include "score_class_html.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>

#include "criteria_html.h"
#include "incise/base/format.h"

namespace incise::scenarios {
namespace {

using nlohmann::json;

std::string cell(const json& v, int digits = 3) {
  if (v.is_null())
    return "&ndash;";
  if (v.is_boolean())
    return v.get<bool>() ? "yes" : "no";
  if (v.is_number())
    return fmt(v.get<double>(), digits);
  if (v.is_string())
    return htmlEscape(v.get<std::string>());
  return htmlEscape(v.dump());
}

/// The score histogram as bars, ten bins of ten points.
std::string histogram(const json& bins) {
  if (!bins.is_array() || bins.size() != 10)
    return "";
  int top = 1;
  for (const json& b : bins) top = std::max(top, b.get<int>());
  std::ostringstream o;
  o << "<svg class='plot' viewBox='0 0 420 170' width='420' height='170'><text x='10' y='16' class='pt'>score "
       "distribution</text>";
  for (int i = 0; i < 10; ++i) {
    const int n = bins[std::size_t(i)].get<int>();
    const double h = 110.0 * n / top;
    o << "<rect x='" << 20 + 39 * i << "' y='" << 140 - h << "' width='34' height='" << h << "' fill='#4a78c2'/>"
      << "<text x='" << 28 + 39 * i << "' y='156' class='tick'>" << 10 * i << "</text>";
    if (n > 0)
      o << "<text x='" << 32 + 39 * i << "' y='" << 136 - h << "' class='tick'>" << n << "</text>";
  }
  o << "</svg>";
  return o.str();
}

/// A small line plot of @p y against @p x (nulls break the line), zero marked.
std::string sparkline(const std::string& title, const json& x, const json& y, const std::string& unit) {
  if (!x.is_array() || !y.is_array() || x.size() != y.size() || x.empty())
    return "";
  double lo = 0, hi = 0, x0 = INFINITY, x1 = -INFINITY;
  for (std::size_t i = 0; i < x.size(); ++i) {
    if (!x[i].is_number() || !y[i].is_number())
      continue;
    lo = std::min(lo, y[i].get<double>());
    hi = std::max(hi, y[i].get<double>());
    x0 = std::min(x0, x[i].get<double>());
    x1 = std::max(x1, x[i].get<double>());
  }
  if (!(x1 > x0))
    return "";
  hi = std::max(hi, lo + 0.5);
  const double W = 300, H = 90, top = 18;
  auto px = [&](double v) { return 4 + (v - x0) / (x1 - x0) * (W - 8); };
  auto py = [&](double v) { return top + (hi - v) / (hi - lo) * (H - top - 4); };
  std::ostringstream o;
  o << "<svg class='plot' viewBox='0 0 " << W << " " << H << "' width='" << W << "' height='" << H << "'><text x='4' y='12' class='tick'>"
    << htmlEscape(title) << " (" << fmt(lo, 2) << " to " << fmt(hi, 2) << " " << unit << ")</text>"
    << "<line x1='4' x2='" << W - 4 << "' y1='" << py(0) << "' y2='" << py(0) << "' stroke='#c9ced8'/><path fill='none' stroke='#b3261e' d='";
  bool pen = false;
  for (std::size_t i = 0; i < x.size(); ++i) {
    if (!x[i].is_number() || !y[i].is_number()) {
      pen = false;
      continue;
    }
    o << (pen ? "L" : "M") << fmt(px(x[i].get<double>()), 5) << " " << fmt(py(y[i].get<double>()), 5) << " ";
    pen = true;
  }
  o << "'/></svg>";
  return o.str();
}

/// The trainee's last key frame (the final cut), as a data URI, or "".
std::string keyFrame(const std::filesystem::path& runDir) {
  std::ifstream in(runDir / "report.json");
  if (!in)
    return "";
  json r;
  try {
    r = json::parse(in);
  } catch (const json::exception&) {
    return "";
  }
  if (!r.contains("render") || !r["render"].contains("key_frames") || r["render"]["key_frames"].empty())
    return "";
  char name[32];
  std::snprintf(name, sizeof name, "frame_%05d.png", r["render"]["key_frames"].back().value("frame", 0));
  return pngDataUri((runDir / "frames" / name).string());
}

std::string table(const json& rows) {
  std::ostringstream o;
  o << "<table><tr><th>trainee</th><th>verdict</th><th>score</th><th>completeness</th><th>mean dev. mm</th>"
       "<th>depth err. mean |e| mm</th><th>depth err. max mm</th><th>lateral max |d| mm</th><th>no-go</th>"
       "<th>time s</th><th>path mm</th><th>strokes</th><th>idle s</th><th>why</th></tr>";
  for (const json& r : rows) {
    const json pass = r.value("pass", json());
    const std::string verdict = r.value("status", std::string()) != "ok" ? "<span class='bad'>" + cell(r["status"]) + "</span>"
                                : pass.is_null() ? "&ndash;"
                                : pass.get<bool>() ? "<span class='good'>pass</span>" : "<span class='bad'>fail</span>";
    std::string why;
    if (r.contains("failed_criteria"))
      for (const json& f : r["failed_criteria"]) why += (why.empty() ? "" : "<br>") + htmlEscape(f.get<std::string>());
    if (r.contains("reason"))
      why += htmlEscape(r["reason"].get<std::string>());
    auto v = [&](const char* k, int d = 3) { return "<td>" + cell(r.value(k, json()), d) + "</td>"; };
    o << "<tr><td>" << cell(r["name"]) << "</td><td>" << verdict << "</td>" << v("score", 4) << v("completeness")
      << v("mean_deviation_mm") << v("depth_error_mean_abs_mm") << v("depth_error_max_mm")
      << v("lateral_deviation_max_abs_mm") << v("no_go_touched") << v("time_s") << v("path_length_mm", 4)
      << v("strokes") << v("idle_s") << "<td>" << why << "</td></tr>";
  }
  o << "</table>";
  return o.str();
}

} // namespace

std::string classHtml(const json& cls, const std::filesystem::path& dir) {
  std::ostringstream o;
  const json& d = cls["distribution"];
  o << "<!doctype html><html lang='en'><head><meta charset='utf-8'><title>incise class report</title><style>"
       "body{font:15px/1.45 system-ui,sans-serif;margin:0;background:#f5f6f8;color:#1d2330}"
       "header{background:#1d2330;color:#fff;padding:18px 32px}header h1{margin:0;font-size:22px}main{padding:20px 32px}"
       "table{border-collapse:collapse;background:#fff;box-shadow:0 1px 3px #0002}th,td{padding:5px 10px;"
       "border-bottom:1px solid #e6e8ec;text-align:left;font-size:13px}th{color:#5b6475;font-weight:500}"
       ".good{color:#1b7f3b}.bad{color:#b3261e}section{margin-top:22px}h2{font-size:17px}"
       ".plot{background:#fff;border-radius:6px;box-shadow:0 1px 3px #0002}.plot .pt{font-size:13px;font-weight:600}"
       ".plot .tick{font-size:10px;fill:#5b6475}.trainee{display:flex;gap:12px;align-items:center;flex-wrap:wrap;"
       "margin-bottom:10px}.trainee img{max-width:260px;border-radius:4px}</style></head><body>";
  o << "<header><h1>Class report</h1><p>" << htmlEscape(cls.value("scenario", std::string())) << "</p></header><main>";
  o << "<p>" << cell(d["trainees_scored"]) << " trainees scored, " << cell(d["passed"]) << " of " << cell(d["judged"])
    << " passed. Score mean " << cell(d.value("score_mean", json())) << " (sd " << cell(d.value("score_sd", json()))
    << "), median " << cell(d.value("score_median", json())) << ", range " << cell(d.value("score_min", json())) << " to "
    << cell(d.value("score_max", json())) << ".</p>";
  o << "<section>" << table(cls["trainees"]) << "</section><section>" << histogram(d.value("score_histogram", json()))
    << "</section><section><h2>Trainees</h2>";
  for (const json& r : cls["trainees"]) {
    const std::string name = r["name"].get<std::string>();
    o << "<div class='trainee'><b style='min-width:140px'>" << htmlEscape(name) << "</b>";
    const std::string uri = keyFrame(dir / "trainees" / name);
    if (!uri.empty())
      o << "<img alt='final cut of " << htmlEscape(name) << "' src='" << uri << "'>";
    std::error_code ec;
    if (std::filesystem::is_regular_file(dir / "trainees" / name / "frames" / "video.mp4", ec))
      o << "<a href='trainees/" << htmlEscape(name) << "/frames/video.mp4'>video</a>";
    if (r.contains("profile")) {
      const json& p = r["profile"];
      o << sparkline("depth error along the incision", p["arc_mm"], p["depth_error_mm"], "mm")
        << sparkline("lateral deviation", p["arc_mm"], p["lateral_deviation_mm"], "mm");
    }
    o << "</div>";
  }
  const json& t = cls["timing"];
  o << "</section><p class='tick'>mesh " << cell(t["mesh_ms"]) << " ms, built once" << (t["mesh_shared"].get<bool>() ? "" : " (not shared: each run meshed its own)")
    << "; " << cell(t["jobs"]) << " runs at once; class " << cell(t["wall_s"]) << " s</p></main></body></html>\n";
  return o.str();
}

} // namespace incise::scenarios
