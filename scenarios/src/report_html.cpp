// report.html: one self-contained page (inline CSS and SVG, key frames as data URIs).

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "incise/base/base64.h"
#include "incise/scenarios/runner.h"

namespace incise::scenarios {
namespace {

using nlohmann::json;

std::string esc(const std::string& s) {
  std::string o;
  for (char c : s) {
    if (c == '<')
      o += "&lt;";
    else if (c == '>')
      o += "&gt;";
    else if (c == '&')
      o += "&amp;";
    else if (c == '"')
      o += "&quot;";
    else
      o += c;
  }
  return o;
}

std::string fmt(const json& v, int digits = 3, const std::string& unit = "") {
  if (v.is_null())
    return "&ndash;";
  if (v.is_boolean())
    return v.get<bool>() ? "yes" : "no";
  if (v.is_number()) {
    char b[64];
    std::snprintf(b, sizeof b, "%.*g", digits, v.get<double>());
    return std::string(b) + (unit.empty() ? "" : " " + unit);
  }
  if (v.is_string())
    return esc(v.get<std::string>());
  return esc(v.dump());
}

const json& at(const json& j, std::initializer_list<const char*> path) {
  static const json null;
  const json* cur = &j;
  for (const char* k : path) {
    if (!cur->is_object() || !cur->contains(k))
      return null;
    cur = &(*cur)[k];
  }
  return *cur;
}

/// A line plot as inline SVG. Each series: name, colour, x and y arrays (nulls skipped).
struct Series {
  std::string name, colour;
  std::vector<double> x, y;
};

std::string svgPlot(const std::string& title, const std::string& xLabel, const std::string& yLabel,
                    const std::vector<Series>& series, bool invertY = false) {
  const double W = 560, H = 240, L = 56, R = 14, T = 28, B = 38;
  double x0 = INFINITY, x1 = -INFINITY, y0 = INFINITY, y1 = -INFINITY;
  for (const auto& s : series)
    for (std::size_t i = 0; i < s.x.size(); ++i)
      if (std::isfinite(s.y[i])) {
        x0 = std::min(x0, s.x[i]);
        x1 = std::max(x1, s.x[i]);
        y0 = std::min(y0, s.y[i]);
        y1 = std::max(y1, s.y[i]);
      }
  std::ostringstream o;
  o << "<svg viewBox='0 0 " << W << ' ' << H << "' class='plot' role='img' aria-label='" << esc(title) << "'>";
  o << "<text x='" << L << "' y='18' class='pt'>" << esc(title) << "</text>";
  if (!std::isfinite(x0)) {
    o << "<text x='" << W / 2 << "' y='" << H / 2 << "' text-anchor='middle' class='muted'>no data</text></svg>";
    return o.str();
  }
  if (x1 - x0 < 1e-12)
    x1 = x0 + 1;
  if (y1 - y0 < 1e-12) {
    y0 -= 0.5;
    y1 += 0.5;
  }
  const double pad = 0.05 * (y1 - y0);
  y0 -= pad;
  y1 += pad;
  auto X = [&](double x) { return L + (x - x0) / (x1 - x0) * (W - L - R); };
  auto Y = [&](double y) {
    const double f = (y - y0) / (y1 - y0);
    return invertY ? T + f * (H - T - B) : H - B - f * (H - T - B);
  };
  o << "<rect x='" << L << "' y='" << T << "' width='" << W - L - R << "' height='" << H - T - B << "' class='frame'/>";
  for (int k = 0; k <= 4; ++k) {
    const double yv = y0 + (y1 - y0) * k / 4, xv = x0 + (x1 - x0) * k / 4;
    char b[32];
    std::snprintf(b, sizeof b, "%.3g", yv);
    o << "<line x1='" << L << "' x2='" << W - R << "' y1='" << Y(yv) << "' y2='" << Y(yv) << "' class='grid'/>";
    o << "<text x='" << L - 4 << "' y='" << Y(yv) + 4 << "' text-anchor='end' class='tick'>" << b << "</text>";
    std::snprintf(b, sizeof b, "%.3g", xv);
    o << "<text x='" << X(xv) << "' y='" << H - B + 14 << "' text-anchor='middle' class='tick'>" << b << "</text>";
  }
  o << "<text x='" << (L + W - R) / 2 << "' y='" << H - 6 << "' text-anchor='middle' class='axis'>" << esc(xLabel) << "</text>";
  o << "<text x='12' y='" << (T + H - B) / 2 << "' text-anchor='middle' class='axis' transform='rotate(-90 12 "
    << (T + H - B) / 2 << ")'>" << esc(yLabel) << "</text>";
  double legendX = W - R - 8;
  for (auto it = series.rbegin(); it != series.rend(); ++it) {
    const auto& s = *it;
    std::ostringstream path;
    bool pen = false;
    for (std::size_t i = 0; i < s.x.size(); ++i) {
      if (!std::isfinite(s.y[i])) {
        pen = false;
        continue;
      }
      path << (pen ? 'L' : 'M') << X(s.x[i]) << ',' << Y(s.y[i]) << ' ';
      pen = true;
    }
    o << "<path d='" << path.str() << "' fill='none' stroke='" << s.colour << "' stroke-width='1.8'/>";
    const double w = 7.0 * double(s.name.size()) + 18;
    legendX -= w;
    o << "<line x1='" << legendX << "' x2='" << legendX + 12 << "' y1='16' y2='16' stroke='" << s.colour
      << "' stroke-width='3'/><text x='" << legendX + 15 << "' y='20' class='tick'>" << esc(s.name) << "</text>";
  }
  o << "</svg>";
  return o.str();
}

std::vector<double> numbers(const json& a) {
  std::vector<double> v;
  if (a.is_array())
    for (const auto& e : a)
      v.push_back(e.is_number() ? e.get<double>() : NAN);
  return v;
}

std::string dataUri(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in)
    return "";
  std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  return "data:image/png;base64," + base64(reinterpret_cast<const std::uint8_t*>(bytes.data()), bytes.size());
}

std::string row(const std::string& k, const std::string& v) {
  return "<tr><th>" + esc(k) + "</th><td>" + v + "</td></tr>";
}

} // namespace

std::string reportHtml(const json& r, const std::string& outDir) {
  std::ostringstream o;
  const json& acc = at(r, {"cut", "accuracy"});
  const json& fid = at(r, {"cut", "fidelity"});
  o << "<!doctype html><html lang='en'><head><meta charset='utf-8'><title>incise report: "
    << esc(at(r, {"scenario", "name"}).is_string() ? at(r, {"scenario", "name"}).get<std::string>() : "run")
    << "</title><style>"
       "body{font:15px/1.45 system-ui,sans-serif;margin:0;background:#f5f6f8;color:#1d2330}"
       "header{background:#1d2330;color:#fff;padding:18px 32px}header h1{margin:0;font-size:22px}"
       "header p{margin:4px 0 0;color:#b8c0d0}main{padding:20px 32px;max-width:1240px}"
       ".cards{display:flex;gap:14px;flex-wrap:wrap}.card{background:#fff;border-radius:8px;padding:14px 18px;"
       "box-shadow:0 1px 3px #0002;min-width:150px}.card .v{font-size:28px;font-weight:600}.card .k{color:#5b6475;font-size:13px}"
       ".score .v{font-size:44px}.good{color:#1b7f3b}.mid{color:#b26a00}.bad{color:#b3261e}"
       "section{margin-top:22px}h2{font-size:17px;margin:0 0 8px}"
       "table{border-collapse:collapse;background:#fff;box-shadow:0 1px 3px #0002;border-radius:6px}"
       "th,td{padding:5px 12px;border-bottom:1px solid #e6e8ec;text-align:left;font-size:14px}th{color:#5b6475;font-weight:500}"
       ".grid2{display:grid;grid-template-columns:repeat(auto-fit,minmax(520px,1fr));gap:14px}"
       ".plot{background:#fff;border-radius:8px;box-shadow:0 1px 3px #0002;width:100%}"
       ".plot .pt{font-size:13px;font-weight:600;fill:#1d2330}.plot .tick{font-size:10px;fill:#5b6475}"
       ".plot .axis{font-size:11px;fill:#5b6475}.plot .grid{stroke:#eceef2}.plot .frame{fill:none;stroke:#c9ced8}"
       ".muted{color:#5b6475;fill:#5b6475}.frames{display:flex;gap:12px;flex-wrap:wrap}"
       "figure{margin:0;background:#fff;padding:8px;border-radius:8px;box-shadow:0 1px 3px #0002}"
       "figure img{display:block;max-width:380px;border-radius:4px}figcaption{font-size:13px;color:#5b6475;padding-top:4px}"
       ".ran{color:#1b7f3b}.skip{color:#8a909c}ul.warn li{color:#8a4b00}"
       "</style></head><body>";
  o << "<header><h1>" << fmt(at(r, {"scenario", "name"})) << "</h1><p>" << fmt(at(r, {"scenario", "description"}))
    << "</p></header><main>";

  // Headline cards.
  o << "<div class='cards'>";
  const json& score = r.contains("score") ? r["score"] : json();
  std::string cls = "mid";
  if (score.is_number())
    cls = score.get<double>() >= 80 ? "good" : score.get<double>() >= 50 ? "mid" : "bad";
  o << "<div class='card score'><div class='k'>score (0&ndash;100)</div><div class='v " << cls << "'>"
    << (score.is_number() ? fmt(score, 3) : "&ndash;") << "</div></div>";
  auto card = [&](const std::string& k, const json& v, const std::string& unit, int digits = 3) {
    o << "<div class='card'><div class='k'>" << esc(k) << "</div><div class='v'>" << fmt(v, digits, unit) << "</div></div>";
  };
  card("completeness", acc.is_object() ? acc["completeness"] : json(), "");
  card("precision", acc.is_object() ? acc["precision"] : json(), "");
  card("mean deviation", acc.is_object() ? acc["mean_mm"] : json(), "mm");
  card("depth error (mean)", at(acc, {"depth_error_mm", "mean"}), "mm");
  card("simulator error (HD95)", fid.is_object() ? fid["hd95_mm"] : json(), "mm");
  card("run time", at(r, {"timing", "wall_s"}), "s");
  o << "</div>";
  if (at(acc, {"no_go", "touched"}).is_boolean() && at(acc, {"no_go", "touched"}).get<bool>())
    o << "<p class='bad'><b>A no-go structure was cut</b> (" << fmt(at(acc, {"no_go", "area_mm2"}), 3, "mm&sup2;")
      << ", first at " << fmt(at(acc, {"no_go", "first_time_s"}), 3, "s") << "): the score is capped at 40.</p>";

  // Key frames.
  const json& keys = at(r, {"render", "key_frames"});
  if (keys.is_array() && !keys.empty()) {
    o << "<section><h2>Key frames</h2><div class='frames'>";
    for (const auto& k : keys) {
      char name[32];
      std::snprintf(name, sizeof name, "frame_%05d.png", k["frame"].get<int>());
      const std::string uri = dataUri((std::filesystem::path(outDir) / "frames" / name).string());
      if (uri.empty())
        continue;
      o << "<figure><img alt='" << esc(k["label"].get<std::string>()) << "' src='" << uri << "'><figcaption>"
        << esc(k["label"].get<std::string>()) << " (frame " << k["frame"].get<int>() << ")</figcaption></figure>";
    }
    o << "</div></section>";
  }

  // Plots.
  o << "<section><h2>Along the incision and over the run</h2><div class='grid2'>";
  const json& prof = at(acc, {"profile"});
  const std::vector<double> arc = numbers(at(prof, {"arc_mm"}));
  o << svgPlot("Deviation from the plan along the incision", "arc length along the planned path (mm)",
               "sideways deviation (mm)", {{"deviation", "#c2410c", arc, numbers(at(prof, {"lateral_deviation_mm"}))}});
  o << svgPlot("Depth along the incision", "arc length along the planned path (mm)", "depth (mm)",
               {{"planned", "#2563eb", arc, numbers(at(prof, {"planned_depth_mm"}))},
                {"achieved", "#b3261e", arc, numbers(at(prof, {"achieved_depth_mm"}))}},
               true);
  const std::vector<double> stepMs = numbers(at(r, {"timing", "step_ms"}));
  std::vector<double> stepIdx(stepMs.size());
  for (std::size_t i = 0; i < stepIdx.size(); ++i)
    stepIdx[i] = double(i + 1);
  o << svgPlot("Milliseconds per step", "step", "ms", {{"step time", "#334155", stepIdx, stepMs}});
  o << "</div></section>";

  // Metrics tables.
  o << "<section class='grid2'><div><h2>Accuracy (against the plan)</h2><table>";
  if (acc.is_object()) {
    o << row("Hausdorff", fmt(acc["hausdorff_mm"], 3, "mm")) << row("HD95", fmt(acc["hd95_mm"], 3, "mm"))
      << row("mean deviation", fmt(acc["mean_mm"], 3, "mm")) << row("RMS deviation", fmt(acc["rms_mm"], 3, "mm"))
      << row("completeness", fmt(acc["completeness"])) << row("precision", fmt(acc["precision"]))
      << row("depth error mean / max", fmt(at(acc, {"depth_error_mm", "mean"}), 3, "mm") + " / " + fmt(at(acc, {"depth_error_mm", "max"}), 3, "mm"))
      << row("length planned / achieved", fmt(at(acc, {"length_mm", "planned"}), 3, "mm") + " / " + fmt(at(acc, {"length_mm", "achieved"}), 3, "mm"))
      << row("damage outside tolerance", fmt(acc["damage_area_mm2"], 3, "mm&sup2;"))
      << row("no-go touched", fmt(at(acc, {"no_go", "touched"})));
  } else {
    o << row("accuracy", "no target in the scenario");
  }
  o << "</table><p class='muted'>Score formula: " << fmt(r.contains("score_formula") ? r["score_formula"] : json()) << "</p></div>";
  o << "<div><h2>Fidelity (simulated cut against the blade's sweep)</h2><table>";
  if (fid.is_object())
    o << row("Hausdorff", fmt(fid["hausdorff_mm"], 3, "mm")) << row("HD95", fmt(fid["hd95_mm"], 3, "mm"))
      << row("mean", fmt(fid["mean_mm"], 3, "mm")) << row("RMS", fmt(fid["rms_mm"], 3, "mm"))
      << row("cut mode", fmt(at(r, {"cut", "mode"}))) << row("cells split", fmt(at(r, {"cut", "split_cells"}), 6))
      << row("faces dissociated", fmt(at(r, {"cut", "dissociated_faces"}), 6))
      << row("run time", fmt(at(r, {"timing", "wall_s"}), 3, "s"));
  else
    o << row("fidelity", "no cut was made");
  o << "</table></div></section>";

  o << "<section class='grid2'><div><h2>Stability</h2><table>";
  const json& st = at(r, {"stability"});
  if (st.is_object())
    for (auto it = st.begin(); it != st.end(); ++it)
      o << row(it.key(), fmt(it.value(), 4));
  else
    o << row("physics", "did not run");
  o << "</table></div><div><h2>Topology and timing</h2><table>";
  const json& topo = at(r, {"topology"});
  if (topo.is_object())
    for (auto it = topo.begin(); it != topo.end(); ++it)
      o << row(it.key(), fmt(it.value(), 6));
  o << row("step ms p50 / p99", fmt(at(r, {"timing", "step_ms_p50"})) + " / " + fmt(at(r, {"timing", "step_ms_p99"})));
  o << "</table></div></section>";

  o << "<section><h2>Stages</h2><table><tr><th>stage</th><th>ran</th><th>ms</th><th>note</th></tr>";
  if (r.contains("stages"))
    for (const auto& s : r["stages"]) {
      const bool ran = s["ran"].get<bool>();
      o << "<tr><td>" << fmt(s["name"]) << "</td><td class='" << (ran ? "ran'>ran" : "skip'>skipped") << "</td><td>"
        << fmt(at(r, {"timing", "stage_ms"}).contains(s["name"].get<std::string>()) ? at(r, {"timing", "stage_ms"})[s["name"].get<std::string>()] : json(), 4)
        << "</td><td>" << (s.contains("reason") ? fmt(s["reason"]) : "") << "</td></tr>";
    }
  o << "</table></section>";
  if (r.contains("warnings") && !r["warnings"].empty()) {
    o << "<section><h2>Warnings</h2><ul class='warn'>";
    for (const auto& w : r["warnings"])
      o << "<li>" << fmt(w) << "</li>";
    o << "</ul></section>";
  }
  o << "<p class='muted'>report.json schema " << fmt(r["schema_version"]) << "</p></main></body></html>\n";
  return o.str();
}

} // namespace incise::scenarios
