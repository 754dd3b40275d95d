// Sweeps: parsing the options and sweep files, the product of the axes, the reference point,
// shards, and the checks made before anything runs.
#include <algorithm>
#include <cstdlib>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>

#include "incise/base/error.h"
#include "incise/scenarios/scenario.h"
#include "incise/scenarios/sweep.h"
#include "scenario_tree.h"
#include "sweep_internal.h"

namespace incise::scenarios {
namespace {

std::vector<std::string> splitList(const std::string& text, char sep) {
  std::vector<std::string> out;
  std::string item;
  std::istringstream in(text);
  while (std::getline(in, item, sep)) out.push_back(item);
  if (!text.empty() && text.back() == sep) out.push_back("");
  return out;
}

std::size_t parseCount(const std::string& text, const std::string& what) {
  if (text.empty() || text.size() > 9 || text.find_first_not_of("0123456789") != std::string::npos)
    throw InputError(what + ": expected a whole number, got '" + text + "'");
  return static_cast<std::size_t>(std::stoul(text));
}

/// Whether @p key is @p name or ends in ".name".
bool namesKey(const std::string& key, const std::string& name) {
  return key == name || (key.size() > name.size() && key.compare(key.size() - name.size() - 1, std::string::npos, "." + name) == 0);
}

/// Whether a smaller value of @p key is the finer one (+1), a larger one (-1), or neither (0).
int finerDirection(const std::string& key) {
  for (const char* k : {"spacing_mm", "dt", "cluster_radius_mm"})
    if (namesKey(key, k)) return 1;
  for (const char* k : {"substeps", "iterations"})
    if (namesKey(key, k)) return -1;
  return 0;
}

double numberOf(const std::string& key, const std::string& value) {
  char* end = nullptr;
  const double v = std::strtod(value.c_str(), &end);
  if (value.empty() || *end != '\0')
    throw InputError("--vary " + key + ": '" + value + "' is not a number");
  return v;
}

} // namespace

SweepAxis parseSweepAxis(const std::string& text) {
  const auto eq = text.find('=');
  if (eq == std::string::npos || eq == 0)
    throw InputError("--vary " + text + ": expected KEY=V1,V2,... (for example simulation.spacing_mm=1,0.5)");
  SweepAxis axis;
  axis.key = text.substr(0, eq);
  axis.values = splitList(text.substr(eq + 1), ',');
  if (axis.values.empty())
    throw InputError("--vary " + text + ": no values; give at least one after '='");
  for (const auto& v : axis.values)
    if (v.empty()) throw InputError("--vary " + text + ": an empty value; separate values by single commas");
  std::set<std::string> seen(axis.values.begin(), axis.values.end());
  if (seen.size() != axis.values.size())
    throw InputError("--vary " + text + ": a value is listed twice");
  return axis;
}

std::vector<std::pair<std::string, std::string>> parseSweepReference(const std::string& text) {
  std::vector<std::pair<std::string, std::string>> out;
  for (const auto& part : splitList(text, ',')) {
    const auto eq = part.find('=');
    if (eq == std::string::npos || eq == 0 || eq + 1 == part.size())
      throw InputError("--reference " + text + ": expected KEY=VALUE,KEY=VALUE (one value per varied key)");
    out.emplace_back(part.substr(0, eq), part.substr(eq + 1));
  }
  return out;
}

std::pair<std::size_t, std::size_t> parseShard(const std::string& text) {
  const auto slash = text.find('/');
  std::size_t index = 0, count = 0;
  if (slash == std::string::npos) {
    count = parseCount(text, "--shard");
    const char* env = std::getenv("SLURM_ARRAY_TASK_ID");
    const char* name = "SLURM_ARRAY_TASK_ID";
    if (!env) {
      env = std::getenv("JOB_COMPLETION_INDEX");
      name = "JOB_COMPLETION_INDEX";
    }
    if (!env)
      throw InputError("--shard " + text + ": no shard index; give --shard I/N, or run it as a Slurm array task "
                       "(SLURM_ARRAY_TASK_ID) or a Kubernetes Indexed Job (JOB_COMPLETION_INDEX)");
    index = parseCount(env, name);
  } else {
    index = parseCount(text.substr(0, slash), "--shard " + text + " (index)");
    count = parseCount(text.substr(slash + 1), "--shard " + text + " (count)");
  }
  if (count == 0 || index >= count)
    throw InputError("--shard " + text + ": the index must be at least 0 and below the count (got " +
                     std::to_string(index) + " of " + std::to_string(count) + ")");
  return {index, count};
}

SweepSpec readSweepFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(path + ": cannot open the sweep file; check the path");
  std::ostringstream text;
  text << in.rdbuf();
  detail::TreeNode root;
  std::vector<std::string> errors;
  if (!detail::loadTree(text.str(), path, root, errors) || !errors.empty() || root.kind != detail::TreeNode::Kind::Map)
    throw InputError(errors.empty() ? path + ": expected a map with scenario, vary and reference" : errors.front());
  SweepSpec spec;
  for (const auto& [key, value] : root.entries) {
    const std::string& k = key.scalar;
    if (k == "scenario" && value.kind == detail::TreeNode::Kind::Scalar) {
      spec.scenario = value.scalar;
      // Relative to the sweep file, like the paths inside a scenario.
      if (!spec.scenario.empty() && spec.scenario[0] != '/')
        spec.scenario = (std::filesystem::path(path).parent_path() / spec.scenario).lexically_normal().string();
    } else if (k == "set" && value.kind == detail::TreeNode::Kind::Sequence) {
      for (const auto& item : value.items) spec.overrides.push_back(item.scalar);
    } else if (k == "vary" && value.kind == detail::TreeNode::Kind::Map) {
      for (const auto& [axisKey, values] : value.entries) {
        SweepAxis axis{axisKey.scalar, {}};
        if (values.kind != detail::TreeNode::Kind::Sequence || values.items.empty())
          throw InputError(values.where + ": vary." + axisKey.scalar + ": expected a list of values");
        for (const auto& v : values.items) axis.values.push_back(v.scalar);
        spec.axes.push_back(axis);
      }
    } else if (k == "reference" && value.kind == detail::TreeNode::Kind::Map) {
      for (const auto& [refKey, v] : value.entries) spec.reference.emplace_back(refKey.scalar, v.scalar);
    } else {
      throw InputError(key.where + ": '" + k + "': expected scenario (a path), set (a list), vary (a map of "
                       "lists) or reference (a map)");
    }
  }
  if (spec.scenario.empty()) throw InputError(path + ": no scenario given");
  return spec;
}

std::vector<SweepPoint> sweepPoints(const SweepSpec& spec) {
  std::set<std::string> keys;
  std::size_t total = 1;
  for (const auto& a : spec.axes) {
    if (!keys.insert(a.key).second) throw InputError("--vary " + a.key + ": the key is varied twice");
    if (a.values.empty()) throw InputError("--vary " + a.key + ": no values, so the product is empty");
    total *= a.values.size();
    if (total > 10000) throw InputError("sweep: more than 10000 runs in the product; vary fewer values");
  }
  std::vector<SweepPoint> points(total);
  for (std::size_t i = 0; i < total; ++i) {
    points[i].index = i;
    char id[32];
    std::snprintf(id, sizeof id, "run-%04zu", i);
    points[i].id = id;
    std::size_t rest = i;
    // First axis slowest: decompose from the last.
    std::vector<std::pair<std::string, std::string>> values(spec.axes.size());
    for (std::size_t a = spec.axes.size(); a-- > 0;) {
      const auto& axis = spec.axes[a];
      values[a] = {axis.key, axis.values[rest % axis.values.size()]};
      rest /= axis.values.size();
    }
    points[i].values = values;
  }
  return points;
}

std::size_t referencePoint(const SweepSpec& spec, const std::vector<SweepPoint>& points) {
  std::vector<std::string> want(spec.axes.size());
  for (std::size_t a = 0; a < spec.axes.size(); ++a) {
    const SweepAxis& axis = spec.axes[a];
    want[a] = axis.values.back();
    if (axis.key == "cut.mode" && std::find(axis.values.begin(), axis.values.end(), "split") != axis.values.end())
      want[a] = "split"; // cuts cells along the blade: the finer of the two modes
    if (const int dir = finerDirection(axis.key); dir != 0) {
      auto finer = [&](const std::string& x, const std::string& y) {
        return dir > 0 ? numberOf(axis.key, x) < numberOf(axis.key, y) : numberOf(axis.key, x) > numberOf(axis.key, y);
      };
      want[a] = *std::min_element(axis.values.begin(), axis.values.end(), finer);
    }
  }
  for (const auto& ref : spec.reference) {
    const std::string& key = ref.first;
    const std::string& value = ref.second;
    auto it = std::find_if(spec.axes.begin(), spec.axes.end(), [&](const SweepAxis& a) { return a.key == key; });
    if (it == spec.axes.end())
      throw InputError("--reference " + key + "=" + value + ": " + key + " is not a varied key");
    if (std::find(it->values.begin(), it->values.end(), value) == it->values.end())
      throw InputError("--reference " + key + "=" + value + ": " + value + " is not one of the values of " + key +
                       ", so the reference is outside the product");
    want[static_cast<std::size_t>(it - spec.axes.begin())] = value;
  }
  for (const auto& p : points) {
    bool match = true;
    for (std::size_t a = 0; a < want.size(); ++a) match = match && p.values[a].second == want[a];
    if (match) return p.index;
  }
  throw InputError("sweep: the reference point is not in the product");
}

std::vector<std::string> pointOverrides(const SweepSpec& spec, const SweepPoint& point, std::string* outThreads) {
  std::vector<std::string> out = spec.overrides;
  for (const auto& [key, value] : point.values) {
    if (key == "threads") {
      if (outThreads) *outThreads = value;
      continue;
    }
    out.push_back(key + "=" + value);
  }
  return out;
}

void checkSweep(const SweepSpec& spec, const std::vector<SweepPoint>& points) {
  if (spec.jobs < 1 || spec.jobs > 256)
    throw InputError("--jobs " + std::to_string(spec.jobs) + ": give 1 to 256 runs at once");
  if (spec.shardCount == 0 || spec.shardIndex >= spec.shardCount)
    throw InputError("--shard: the index " + std::to_string(spec.shardIndex) + " is outside 0.." +
                     std::to_string(spec.shardCount == 0 ? 0 : spec.shardCount - 1));
  if (spec.shardCount > points.size())
    throw InputError("--shard: " + std::to_string(spec.shardCount) + " shards for " + std::to_string(points.size()) +
                     " runs would leave some shards empty; use at most " + std::to_string(points.size()));
  for (const auto& p : points) {
    std::string threads;
    ParseOptions po;
    po.overrides = pointOverrides(spec, p, &threads);
    if (!threads.empty()) {
      const std::size_t t = parseCount(threads, "--vary threads");
      if (t < 1 || t > 1024) throw InputError("--vary threads: " + threads + " is outside 1..1024");
    }
    try {
      (void)parseScenarioFile(spec.scenario, po);
    } catch (const InputError& e) {
      throw InputError("sweep point " + p.id + ": " + e.what());
    }
  }
  (void)referencePoint(spec, points);
}

nlohmann::json specJson(const SweepSpec& spec) {
  nlohmann::json axes = nlohmann::json::array();
  for (const auto& a : spec.axes) axes.push_back({{"key", a.key}, {"values", a.values}});
  nlohmann::json ref = nlohmann::json::array();
  for (const auto& [k, v] : spec.reference) ref.push_back({k, v});
  return {{"scenario", spec.scenario}, {"set", spec.overrides}, {"axes", axes}, {"reference", ref}};
}

SweepSpec specFromJson(const nlohmann::json& j) {
  SweepSpec spec;
  spec.scenario = j.at("scenario").get<std::string>();
  spec.overrides = j.at("set").get<std::vector<std::string>>();
  for (const auto& a : j.at("axes")) spec.axes.push_back({a.at("key").get<std::string>(), a.at("values").get<std::vector<std::string>>()});
  for (const auto& r : j.at("reference")) spec.reference.emplace_back(r.at(0).get<std::string>(), r.at(1).get<std::string>());
  return spec;
}

} // namespace incise::scenarios
