// Scenario validation: walks the document tree section by section, collecting every problem
// with its file position before throwing one InputError.
#include "incise/scenarios/scenario.h"

#include <algorithm>
#include <cerrno>
#include <cfloat>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <limits>
#include <set>
#include <sstream>

#include "incise/base/error.h"
#include "incise/base/format.h"
#include "incise/scenarios/materials.h"
#include "incise/scenarios/scoring.h"
#include "criteria_section.h"
#include "recorded_section.h"
#include "scenario_tree.h"

namespace incise::scenarios {

using detail::TreeNode;
using Kind = TreeNode::Kind;

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kPi = 3.14159265358979323846;

std::string join(const std::string& path, const std::string& key) {
  return path.empty() ? key : path + "." + key;
}

std::string at(const std::string& path, std::size_t i) {
  return path + "[" + std::to_string(i) + "]";
}

std::string listText(const std::vector<std::string>& names) {
  std::string out;
  for (std::size_t i = 0; i < names.size(); ++i)
    out += (i ? ", " : "") + names[i];
  return out;
}

// An interval a number must lie in, printed as "(0, 1]" or "> 0".
struct Range {
  double lo = -kInf, hi = kInf;
  bool loOpen = false, hiOpen = false;
  bool holds(double v) const {
    return (loOpen ? v > lo : v >= lo) && (hiOpen ? v < hi : v <= hi);
  }
  std::string text() const {
    if (hi == kInf)
      return std::string(loOpen ? "> " : ">= ") + fmt(lo);
    if (lo == -kInf)
      return std::string(hiOpen ? "< " : "<= ") + fmt(hi);
    return "in " + std::string(loOpen ? "(" : "[") + fmt(lo) + ", " + fmt(hi) + (hiOpen ? ")" : "]");
  }
};
const Range kAny{};
Range atLeast(double lo) { return {lo, kInf, false, false}; }
Range above(double lo) { return {lo, kInf, true, false}; }
Range closed(double lo, double hi) { return {lo, hi, false, false}; }

// Collects errors and warnings and reads typed values out of the tree.
class Checker {
public:
  std::vector<std::string> errors;
  std::vector<std::string> warnings;

  void error(const TreeNode& n, const std::string& msg) { errors.push_back(n.where + ": " + msg); }
  void warn(const TreeNode& n, const std::string& msg) { warnings.push_back(n.where + ": " + msg); }

  // True if @p n is a map; otherwise an error "path: expected a map, got ...".
  bool isMap(const TreeNode& n, const std::string& path, const std::string& what = "a map") {
    if (n.kind == Kind::Map)
      return true;
    error(n, path + ": expected " + what + ", got " + describe(n));
    return false;
  }

  bool isList(const TreeNode& n, const std::string& path, const std::string& what = "a list") {
    if (n.kind == Kind::Sequence)
      return true;
    error(n, path + ": expected " + what + ", got " + describe(n));
    return false;
  }

  // Reports every key of @p map not in @p known, with the nearest known key.
  void checkKeys(const TreeNode& map, const std::string& path, const std::vector<std::string>& known) {
    for (const auto& [key, value] : map.entries) {
      if (std::find(known.begin(), known.end(), key.scalar) != known.end())
        continue;
      const std::string near = detail::nearest(key.scalar, known);
      error(key, join(path, key.scalar) + " is not a known key; " +
                     (near.empty() ? "known keys are " + listText(known) : "did you mean " + near + "?"));
    }
  }

  // Parses a number; reports "expected a number, got ..." and range violations.
  std::optional<double> number(const TreeNode& n, const std::string& path, const Range& range = kAny) {
    if (n.kind != Kind::Scalar) {
      error(n, path + ": expected a number, got " + describe(n));
      return std::nullopt;
    }
    const char* s = n.scalar.c_str();
    char* end = nullptr;
    errno = 0;
    const double v = std::strtod(s, &end);
    if (end == s || *end != '\0' || errno == ERANGE || !std::isfinite(v)) {
      error(n, path + ": expected a number, got " + describe(n));
      return std::nullopt;
    }
    if (!range.holds(v)) {
      error(n, path + " must be " + range.text() + ", got " + n.scalar);
      return std::nullopt;
    }
    return v;
  }

  std::optional<std::int64_t> integer(const TreeNode& n, const std::string& path, const Range& range = kAny) {
    if (n.kind == Kind::Scalar) {
      const char* s = n.scalar.c_str();
      char* end = nullptr;
      errno = 0;
      const long long v = std::strtoll(s, &end, 10);
      if (end != s && *end == '\0' && errno != ERANGE) {
        if (!range.holds(static_cast<double>(v))) {
          error(n, path + " must be " + range.text() + ", got " + n.scalar);
          return std::nullopt;
        }
        return v;
      }
    }
    error(n, path + ": expected a whole number, got " + describe(n));
    return std::nullopt;
  }

  std::optional<bool> boolean(const TreeNode& n, const std::string& path) {
    if (n.kind == Kind::Scalar) {
      static const std::vector<std::string> yes{"true", "True", "TRUE", "yes", "Yes", "on", "On"};
      static const std::vector<std::string> no{"false", "False", "FALSE", "no", "No", "off", "Off"};
      if (std::find(yes.begin(), yes.end(), n.scalar) != yes.end())
        return true;
      if (std::find(no.begin(), no.end(), n.scalar) != no.end())
        return false;
    }
    error(n, path + ": expected true or false, got " + describe(n));
    return std::nullopt;
  }

  std::optional<std::string> string(const TreeNode& n, const std::string& path) {
    if (n.kind == Kind::Scalar)
      return n.scalar;
    error(n, path + ": expected a string, got " + describe(n));
    return std::nullopt;
  }

  // One of @p names; suggests the nearest on a miss.
  std::optional<std::size_t> choice(const TreeNode& n, const std::string& path,
                                    const std::vector<std::string>& names) {
    if (n.kind == Kind::Scalar) {
      for (std::size_t i = 0; i < names.size(); ++i)
        if (n.scalar == names[i])
          return i;
      const std::string near = detail::nearest(n.scalar, names);
      error(n, path + " must be one of " + listText(names) + ", got " + describe(n) +
                   (near.empty() ? "" : "; did you mean " + near + "?"));
      return std::nullopt;
    }
    error(n, path + ": expected one of " + listText(names) + ", got " + describe(n));
    return std::nullopt;
  }

  // A fixed-size list of numbers.
  std::optional<std::vector<double>> numbers(const TreeNode& n, const std::string& path, std::size_t count,
                                             const Range& range = kAny) {
    const std::string what = "a list of " + std::to_string(count) + " numbers";
    if (!isList(n, path, what))
      return std::nullopt;
    if (n.items.size() != count) {
      error(n, path + ": expected " + what + ", got " + std::to_string(n.items.size()) +
                   (n.items.size() == 1 ? " item" : " items"));
      return std::nullopt;
    }
    std::vector<double> out;
    bool ok = true;
    for (std::size_t i = 0; i < count; ++i) {
      const auto v = number(n.items[i], at(path, i), range);
      ok = ok && v.has_value();
      out.push_back(v.value_or(0.0));
    }
    return ok ? std::optional(out) : std::nullopt;
  }

  std::optional<Eigen::Vector3d> vec3(const TreeNode& n, const std::string& path, const Range& range = kAny) {
    const auto v = numbers(n, path, 3, range);
    if (!v)
      return std::nullopt;
    return Eigen::Vector3d((*v)[0], (*v)[1], (*v)[2]);
  }

  std::optional<Eigen::Vector3d> direction(const TreeNode& n, const std::string& path) {
    const auto v = vec3(n, path);
    if (v && !(v->norm() > 1e-12)) {
      error(n, path + " must be a non-zero vector, got [0, 0, 0]");
      return std::nullopt;
    }
    return v ? std::optional<Eigen::Vector3d>(v->normalized()) : std::nullopt;
  }

  // [x0, y0, z0, x1, y1, z1] with x0 < x1 etc.
  std::optional<Aabb> box(const TreeNode& n, const std::string& path) {
    const auto v = numbers(n, path, 6);
    if (!v)
      return std::nullopt;
    Aabb b;
    b.min = Eigen::Vector3d((*v)[0], (*v)[1], (*v)[2]);
    b.max = Eigen::Vector3d((*v)[3], (*v)[4], (*v)[5]);
    if (!(b.min.array() < b.max.array()).all()) {
      error(n, path + " must be [x0, y0, z0, x1, y1, z1] with x0 < x1, y0 < y1, z0 < z1, got [" +
                   fmt(b.min.x()) + ", " + fmt(b.min.y()) + ", " + fmt(b.min.z()) + ", " +
                   fmt(b.max.x()) + ", " + fmt(b.max.y()) + ", " + fmt(b.max.z()) + "]");
      return std::nullopt;
    }
    return b;
  }

  // Optional typed fields of a map: leave @p out unchanged when the key is absent or bad.
  template <class T>
  void num(const TreeNode& map, const std::string& key, const std::string& path, T& out,
           const Range& range = kAny) {
    if (const TreeNode* n = map.find(key))
      if (auto v = number(*n, join(path, key), range))
        out = static_cast<T>(*v);
  }
  template <class T>
  void whole(const TreeNode& map, const std::string& key, const std::string& path, T& out,
             const Range& range = kAny) {
    if (const TreeNode* n = map.find(key))
      if (auto v = integer(*n, join(path, key), range))
        out = static_cast<T>(*v);
  }
  void flag(const TreeNode& map, const std::string& key, const std::string& path, bool& out) {
    if (const TreeNode* n = map.find(key))
      if (auto v = boolean(*n, join(path, key)))
        out = *v;
  }
  void vector3(const TreeNode& map, const std::string& key, const std::string& path,
               Eigen::Vector3d& out, const Range& range = kAny) {
    if (const TreeNode* n = map.find(key))
      if (auto v = vec3(*n, join(path, key), range))
        out = *v;
  }

  // Reports a missing required key at the map's position.
  const TreeNode* required(const TreeNode& map, const std::string& key, const std::string& path,
                           const std::string& hint) {
    const TreeNode* n = map.find(key);
    if (!n)
      error(map, join(path, key) + " is missing; " + hint);
    return n;
  }

  // Reports two mutually exclusive keys given together (at the second one).
  bool exclusive(const TreeNode& map, const std::string& a, const std::string& b, const std::string& path) {
    const TreeNode* na = map.find(a);
    const TreeNode* nb = map.find(b);
    if (na && nb) {
      error(*nb, join(path, b) + " cannot be given together with " + join(path, a) + "; keep one");
      return false;
    }
    return true;
  }
};

// Parsing context shared by the section readers.
struct Context {
  Checker& c;
  Scenario& s;
  const TreeNode* cropNode = nullptr; // where an explicit crop box came from
};

// ---------------------------------------------------------------------------------------------

void readVolume(Context& ctx, const TreeNode& n) {
  Checker& c = ctx.c;
  VolumeDef& v = ctx.s.volume;
  if (!c.isMap(n, "volume"))
    return;
  c.checkKeys(n, "volume", {"source", "crop", "margin_mm", "max_voxels"});
  if (const TreeNode* src = c.required(n, "source", "volume", "give a volume file or a phantom:NAME spec")) {
    if (auto text = c.string(*src, "volume.source")) {
      v.sourceAsWritten = *text;
      if (text->rfind("phantom:", 0) == 0) {
        v.source = *text;
      } else if (text->empty()) {
        c.error(*src, "volume.source must not be empty; give a volume file or a phantom:NAME spec");
      } else {
        namespace fs = std::filesystem;
        fs::path p(*text);
        if (p.is_relative())
          p = fs::path(ctx.s.baseDir) / p;
        p = p.lexically_normal();
        v.source = p.string();
        std::error_code ec;
        if (!fs::exists(p, ec))
          c.error(*src, "volume.source '" + *text + "' does not exist (looked for " + v.source +
                            "); give a path relative to the scenario file, an absolute path or phantom:NAME");
      }
    }
  }
  if (const TreeNode* crop = n.find("crop")) {
    if (crop->kind == Kind::Scalar) {
      if (auto k = c.choice(*crop, "volume.crop", {"auto", "none"}))
        v.crop = *k == 0 ? VolumeDef::Crop::Auto : VolumeDef::Crop::None;
    } else if (crop->kind == Kind::Sequence) {
      if (auto b = c.box(*crop, "volume.crop")) {
        v.crop = VolumeDef::Crop::Box;
        v.box = *b;
        ctx.cropNode = crop;
      }
    } else {
      c.error(*crop, "volume.crop: expected auto, none or [x0, y0, z0, x1, y1, z1], got " + describe(*crop));
    }
  }
  c.num(n, "margin_mm", "volume", v.marginMm, atLeast(0));
  if (n.find("margin_mm") && v.crop != VolumeDef::Crop::Auto)
    c.warn(*n.find("margin_mm"), "volume.margin_mm has no effect unless volume.crop is auto");
  c.whole(n, "max_voxels", "volume", v.maxVoxels, atLeast(1));
}

// Keys of earlier versions, with what replaced them.
void refuseOldMaterialKeys(Checker& c, const TreeNode& n, const std::string& path) {
  const std::pair<const char*, const char*> old[] = {
      {"stiffness", "youngs_modulus_kpa (Young's modulus, kPa; skin about 100) and poisson_ratio"},
      {"damping", "viscosity_pa_s (Kelvin-Voigt shear viscosity, Pa s; soft tissue about 2..10)"},
      {"density", "density_kg_m3 (kg/m^3; soft tissue about 1000..1100)"},
      {"edge_stiffness", "youngs_modulus_kpa (the tissue's modulus sets every stiffness)"}};
  for (const auto& [key, instead] : old)
    if (const TreeNode* e = n.find(key))
      c.error(*e, join(path, key) + " is no longer a material key: materials are physical; use " +
                      std::string(instead));
}

void readPrestrain(Checker& c, const TreeNode& n, const std::string& path, engine::Material& m) {
  const TreeNode* p = n.find("prestrain");
  if (!p)
    return;
  const Range range{0, 0.5, false, true};
  const std::string pp = join(path, "prestrain");
  if (p->kind == Kind::Sequence) {
    if (auto v = c.vec3(*p, pp, range))
      m.prestrain = *v;
  } else if (auto v = c.number(*p, pp, range)) {
    m.prestrain = Eigen::Vector3d::Constant(*v);
  }
}

void readPrestrainAlongSurface(Checker& c, const TreeNode& n, const std::string& path, engine::Material& m) {
  const TreeNode* p = n.find("prestrain_along_surface");
  if (!p)
    return;
  const std::string pp = join(path, "prestrain_along_surface");
  if (auto v = c.number(*p, pp, Range{0, 0.5, false, true})) {
    m.prestrainAlongSurface = *v;
    if (*v + m.prestrain.maxCoeff() >= 0.5)
      c.error(*p, pp + " plus the largest prestrain must stay below 0.5, got " + incise::fmt(*v) + " + " +
                      incise::fmt(m.prestrain.maxCoeff()) + "; lower one of them");
  }
}

void readMaterial(Checker& c, const TreeNode& n, const std::string& path, engine::Material& m) {
  if (n.kind == Kind::Scalar) { // a preset's name
    if (auto k = c.choice(n, path, scenarios::materialPresetNames()))
      m = scenarios::materialPreset(scenarios::materialPresetNames()[*k], m.name);
    return;
  }
  if (!c.isMap(n, path))
    return;
  c.checkKeys(n, path, {"preset", "density_kg_m3", "youngs_modulus_kpa", "poisson_ratio", "viscosity_pa_s",
                        "prestrain", "prestrain_along_surface", "plasticity", "stiffness", "damping", "density",
                        "edge_stiffness"});
  refuseOldMaterialKeys(c, n, path);
  if (const TreeNode* pr = n.find("preset"))
    if (auto k = c.choice(*pr, join(path, "preset"), scenarios::materialPresetNames()))
      m = scenarios::materialPreset(scenarios::materialPresetNames()[*k], m.name);
  double density = m.density * 1e6, modulus = m.youngsModulus * 1e-3;
  c.num(n, "density_kg_m3", path, density, Range{1, 1e5, false, false});
  c.num(n, "youngs_modulus_kpa", path, modulus, Range{0, 1e5, true, false});
  m.density = density * 1e-6;      // kg/m^3 to g/mm^3
  m.youngsModulus = modulus * 1e3; // kPa to Pa (= g/(mm s^2))
  c.num(n, "poisson_ratio", path, m.poissonRatio, closed(0, 0.49));
  c.num(n, "viscosity_pa_s", path, m.viscosity, closed(0, 1e5));
  readPrestrain(c, n, path, m);
  readPrestrainAlongSurface(c, n, path, m);
  if (const TreeNode* p = n.find("plasticity")) {
    const std::string pp = join(path, "plasticity");
    if (c.isMap(*p, pp)) {
      c.checkKeys(*p, pp, {"yield", "creep", "hardening", "max", "recluster_condition"});
      c.num(*p, "yield", pp, m.yield, atLeast(0));
      c.num(*p, "creep", pp, m.creep, atLeast(0));
      c.num(*p, "hardening", pp, m.hardening, atLeast(0));
      c.num(*p, "max", pp, m.maxPlastic, atLeast(0));
      c.num(*p, "recluster_condition", pp, m.reclusterCondition, above(1));
    }
  }
}

void readTissues(Context& ctx, const TreeNode& n) {
  Checker& c = ctx.c;
  std::vector<Tissue>& tissues = ctx.s.tissues;
  if (!c.isList(n, "tissues", "a list of tissues"))
    return;
  if (n.items.empty()) {
    c.error(n, "tissues must list at least one tissue (the one whose surface is meshed)");
    return;
  }
  if (n.items.size() > 254) {
    c.error(n, "tissues: at most 254 tissues are supported, got " + std::to_string(n.items.size()));
    return;
  }
  std::vector<const TreeNode*> where; // the range or iso node of each tissue
  int isoIndex = -1;
  for (std::size_t i = 0; i < n.items.size(); ++i) {
    const TreeNode& t = n.items[i];
    const std::string path = at("tissues", i);
    Tissue tissue;
    tissue.name = "tissue" + std::to_string(i);
    where.push_back(&t);
    if (!c.isMap(t, path)) {
      tissues.push_back(tissue);
      continue;
    }
    c.checkKeys(t, path, {"name", "range", "iso", "material", "no_go", "rigid"});
    if (const TreeNode* name = c.required(t, "name", path, "give each tissue a name")) {
      if (auto s = c.string(*name, join(path, "name"))) {
        if (s->empty())
          c.error(*name, join(path, "name") + " must not be empty");
        for (std::size_t j = 0; j < tissues.size(); ++j)
          if (tissues[j].name == *s)
            c.error(*name, join(path, "name") + " '" + *s + "' is already used by " + at("tissues", j) +
                               "; tissue names must be unique");
        tissue.name = *s;
      }
    }
    const TreeNode* range = t.find("range");
    const TreeNode* iso = t.find("iso");
    if (range && iso) {
      c.error(*iso, join(path, "iso") + " cannot be given together with " + join(path, "range") +
                        "; a tissue is a range [min, max] or everything >= iso");
    } else if (range) {
      where.back() = range;
      if (auto r = c.numbers(*range, join(path, "range"), 2)) {
        if ((*r)[0] > (*r)[1])
          c.error(*range, join(path, "range") + " must be [min, max] with min <= max, got [" + fmt((*r)[0]) +
                              ", " + fmt((*r)[1]) + "]");
        tissue.minValue = static_cast<float>((*r)[0]);
        tissue.maxValue = static_cast<float>((*r)[1]);
      }
    } else if (iso) {
      where.back() = iso;
      if (isoIndex >= 0)
        c.error(*iso, join(path, "iso") + ": only one tissue may use iso (" + at("tissues", isoIndex) +
                          " does); give this one a range");
      else
        isoIndex = static_cast<int>(i);
      tissue.isIso = true;
      if (auto v = c.number(*iso, join(path, "iso"))) {
        tissue.minValue = static_cast<float>(*v);
        tissue.maxValue = FLT_MAX;
      }
    } else {
      c.error(t, path + " needs range: [min, max] or iso: value (volume units)");
    }
    tissue.material.name = tissue.name;
    // A tissue named like a preset starts from it; its material section overrides.
    for (const std::string& preset : scenarios::materialPresetNames())
      if (preset == tissue.name)
        tissue.material = scenarios::materialPreset(preset, tissue.name);
    if (const TreeNode* m = t.find("material"))
      readMaterial(c, *m, join(path, "material"), tissue.material);
    c.flag(t, "no_go", path, tissue.noGo);
    c.flag(t, "rigid", path, tissue.rigid);
    tissues.push_back(tissue);
  }

  // The outer surface: the iso tissue, else the tissue with the smallest range minimum.
  if (isoIndex >= 0) {
    ctx.s.outerTissue = static_cast<std::size_t>(isoIndex);
  } else {
    std::size_t best = 0;
    for (std::size_t i = 1; i < tissues.size(); ++i)
      if (tissues[i].minValue < tissues[best].minValue)
        best = i;
    for (std::size_t i = 0; i < tissues.size(); ++i)
      if (i != best && tissues[i].minValue == tissues[best].minValue)
        c.error(*where[i], at("tissues", i) + " shares the smallest range minimum " +
                               fmt(tissues[best].minValue) + " with " + at("tissues", best) +
                               ", so the outer surface is ambiguous; lower one minimum or give one tissue iso");
    ctx.s.outerTissue = best;
  }
  // The first listed range wins where ranges overlap; say so unless it is the iso catch-all
  // listed after the specific ranges, which is the intended use.
  for (std::size_t j = 1; j < tissues.size(); ++j)
    for (std::size_t i = 0; i < j; ++i) {
      if (static_cast<int>(j) == isoIndex)
        continue;
      if (tissues[i].minValue <= tissues[j].maxValue && tissues[j].minValue <= tissues[i].maxValue) {
        c.warn(*where[j], at("tissues", j) + " (" + tissues[j].name + ") overlaps " + at("tissues", i) + " (" +
                              tissues[i].name + "); values in both are classified as " + tissues[i].name +
                              ", the first listed");
        break;
      }
    }
}

// Keyframes of a pin's motion: {interpolation, keyframes: [{t, offset}]}.
void readMotion(Checker& c, const TreeNode& n, const std::string& path, PinRegion& pin) {
  if (!c.isMap(n, path))
    return;
  c.checkKeys(n, path, {"interpolation", "keyframes"});
  if (const TreeNode* i = n.find("interpolation"))
    if (auto k = c.choice(*i, join(path, "interpolation"), {"linear", "smooth"}))
      pin.motionInterpolation = *k == 0 ? Interpolation::Linear : Interpolation::Smooth;
  const TreeNode* keys = c.required(n, "keyframes", path, "give a list of {t, offset}");
  const std::string kp = join(path, "keyframes");
  if (!keys || !c.isList(*keys, kp))
    return;
  if (keys->items.empty())
    c.error(*keys, kp + " must have at least one keyframe");
  for (std::size_t k = 0; k < keys->items.size(); ++k) {
    const TreeNode& key = keys->items[k];
    const std::string p = at(kp, k);
    if (!c.isMap(key, p))
      continue;
    c.checkKeys(key, p, {"t", "offset"});
    double t = 0;
    if (const TreeNode* tn = c.required(key, "t", p, "give the time in s")) {
      if (auto v = c.number(*tn, join(p, "t"), atLeast(0))) {
        t = *v;
        if (!pin.motionTimes.empty() && !(t > pin.motionTimes.back()))
          c.error(*tn, join(p, "t") + " must be greater than the previous keyframe's t (" +
                           fmt(pin.motionTimes.back()) + "), got " + tn->scalar);
      }
    }
    Eigen::Vector3d offset(0, 0, 0);
    if (const TreeNode* on = c.required(key, "offset", p, "give the displacement [x, y, z] in mm"))
      if (auto v = c.vec3(*on, join(p, "offset")))
        offset = *v;
    pin.motionTimes.push_back(t);
    pin.motionOffsets.push_back(offset);
  }
}

/// A plane given as {point, normal} (mm; the normal made unit).
void readPlane(Checker& c, const TreeNode& pl, const std::string& plp, Eigen::Vector3d& point, Eigen::Vector3d& normal) {
  if (!c.isMap(pl, plp, "a map {point, normal}"))
    return;
  c.checkKeys(pl, plp, {"point", "normal"});
  if (const TreeNode* pt = c.required(pl, "point", plp, "give a point [x, y, z] on the plane in mm"))
    if (auto v = c.vec3(*pt, join(plp, "point")))
      point = *v;
  if (const TreeNode* nn = c.required(pl, "normal", plp, "give the plane normal [x, y, z]"))
    if (auto v = c.direction(*nn, join(plp, "normal")))
      normal = *v;
}

void readPhysics(Context& ctx, const TreeNode& n) {
  Checker& c = ctx.c;
  const std::string path = "simulation.physics";
  PhysicsDef physics;
  physics.clusterRadiusMm = 3.0 * ctx.s.simulation.spacingMm;
  if (n.kind == Kind::Null) { // "physics:" with nothing: the defaults
    ctx.s.simulation.physics = physics;
    return;
  }
  if (!c.isMap(n, path))
    return;
  c.checkKeys(n, path, {"clusters", "cluster_radius_mm", "pins", "boundary", "support", "crop_hold_mm",
                       "bone_gap_mm", "wall_contact"});
  if (const TreeNode* w = n.find("wall_contact"))
    if (auto b = c.boolean(*w, join(path, "wall_contact")))
      physics.wallContact = *b;
  c.num(n, "crop_hold_mm", path, physics.cropHoldMm, above(0));
  c.num(n, "bone_gap_mm", path, physics.boneGapMm, closed(0, 100));
  if (const TreeNode* b = n.find("boundary"))
    if (auto k = c.choice(*b, join(path, "boundary"), {"anatomical", "none"}))
      physics.anatomicalBoundary = *k == 0;
  if (const TreeNode* sp = n.find("support")) {
    const std::string spp = join(path, "support");
    PhysicsDef::Support support;
    readPlane(c, *sp, spp, support.point, support.normal);
    physics.support = support;
  }
  if (c.exclusive(n, "clusters", "cluster_radius_mm", path)) {
    c.whole(n, "clusters", path, physics.clusters, closed(1, 1e7));
    if (physics.clusters > 0)
      physics.clusterRadiusMm = 0.0;
    c.num(n, "cluster_radius_mm", path, physics.clusterRadiusMm, above(0));
  }
  if (const TreeNode* pins = n.find("pins")) {
    const std::string pp = join(path, "pins");
    if (c.isList(*pins, pp, "a list of pin regions")) {
      for (std::size_t i = 0; i < pins->items.size(); ++i) {
        const TreeNode& r = pins->items[i];
        const std::string p = at(pp, i);
        if (!c.isMap(r, p, "a map with box, plane or tissue"))
          continue;
        c.checkKeys(r, p, {"box", "plane", "side", "tissue", "motion"});
        PinRegion pin;
        const int kinds = (r.find("box") ? 1 : 0) + (r.find("plane") ? 1 : 0) + (r.find("tissue") ? 1 : 0);
        if (kinds != 1) {
          c.error(r, p + (kinds == 0 ? " needs one of box, plane or tissue" : " must give only one of box, plane or tissue"));
          continue;
        }
        if (const TreeNode* b = r.find("box")) {
          pin.kind = PinRegion::Kind::Box;
          if (auto v = c.box(*b, join(p, "box")))
            pin.box = *v;
        } else if (const TreeNode* pl = r.find("plane")) {
          pin.kind = PinRegion::Kind::Plane;
          readPlane(c, *pl, join(p, "plane"), pin.point, pin.normal);
        } else if (const TreeNode* tn = r.find("tissue")) {
          pin.kind = PinRegion::Kind::Tissue;
          if (auto name = c.string(*tn, join(p, "tissue"))) {
            pin.tissue = *name;
            std::vector<std::string> names;
            for (const Tissue& t : ctx.s.tissues)
              names.push_back(t.name);
            const auto it = std::find(names.begin(), names.end(), *name);
            if (it == names.end()) {
              const std::string near = detail::nearest(*name, names);
              c.error(*tn, join(p, "tissue") + " '" + *name + "' is not a tissue of this scenario; " +
                               (near.empty() ? "tissues are " + listText(names) : "did you mean " + near + "?"));
            } else {
              pin.tissueIndex = static_cast<std::size_t>(it - names.begin());
            }
          }
        }
        if (const TreeNode* side = r.find("side")) {
          if (pin.kind != PinRegion::Kind::Plane)
            c.error(*side, join(p, "side") + " applies only to a plane region");
          else if (auto k = c.choice(*side, join(p, "side"), {"negative", "positive"}))
            pin.positiveSide = *k == 1;
        }
        if (const TreeNode* m = r.find("motion"))
          readMotion(c, *m, join(p, "motion"), pin);
        physics.pins.push_back(pin);
      }
    }
  }
  ctx.s.simulation.physics = physics;
}

void readSimulation(Context& ctx, const TreeNode* n) {
  Checker& c = ctx.c;
  SimulationDef& sim = ctx.s.simulation;
  const std::string path = "simulation";
  if (!n || n->kind == Kind::Null) { // no section, or "simulation:" with nothing: the defaults
    sim.steps = static_cast<int>(std::llround(sim.duration / sim.dt));
    return;
  }
  if (!c.isMap(*n, path))
    return;
  c.checkKeys(*n, path, {"spacing_mm", "dt", "steps", "duration", "substeps", "iterations", "cg_iterations", "gravity",
                         "threads", "physics"});
  c.num(*n, "spacing_mm", path, sim.spacingMm, above(0));
  c.num(*n, "dt", path, sim.dt, closed(1e-6, 0.1));
  if (c.exclusive(*n, "steps", "duration", path)) {
    if (const TreeNode* st = n->find("steps")) {
      if (auto v = c.integer(*st, join(path, "steps"), closed(1, 1e8)))
        sim.steps = static_cast<int>(*v);
      sim.duration = sim.steps * sim.dt;
    } else {
      c.num(*n, "duration", path, sim.duration, Range{0, 1e6, true, false});
      const double exact = sim.duration / sim.dt;
      sim.steps = static_cast<int>(std::max<long long>(1, std::llround(exact)));
      if (std::abs(exact - std::llround(exact)) > 1e-6 && n->find("duration"))
        c.warn(*n->find("duration"), "simulation.duration " + fmt(sim.duration) +
                                         " s is not a whole number of steps of dt; running " +
                                         std::to_string(sim.steps) + " steps (" + fmt(sim.steps * sim.dt) + " s)");
      sim.duration = sim.steps * sim.dt;
    }
  }
  c.whole(*n, "substeps", path, sim.substeps, closed(1, 1000));
  c.whole(*n, "iterations", path, sim.iterations, closed(1, 1000));
  c.whole(*n, "cg_iterations", path, sim.cgIterations, closed(1, 1000));
  c.vector3(*n, "gravity", path, sim.gravity);
  c.whole(*n, "threads", path, sim.threads, closed(0, 4096));
  if (const TreeNode* p = n->find("physics"))
    readPhysics(ctx, *p);
}

// The blade orientation of one keyframe; false if the keyframe gives none.
bool readOrientation(Checker& c, const TreeNode& key, const std::string& p, Keyframe& frame, bool& ok) {
  const TreeNode* dir = key.find("direction");
  const TreeNode* nor = key.find("normal");
  const TreeNode* rot = key.find("rotation");
  if (rot && (dir || nor)) {
    c.error(*rot, join(p, "rotation") + " cannot be given together with direction/normal; keep one form");
    ok = false;
    return true;
  }
  if (rot) {
    if (auto v = c.vec3(*rot, join(p, "rotation")))
      rotationToBlade(*v, frame.direction, frame.normal);
    else
      ok = false;
    return true;
  }
  if (!dir && !nor)
    return false;
  if (!dir || !nor) {
    c.error(key, p + " gives " + (dir ? "direction" : "normal") + " without " + (dir ? "normal" : "direction") +
                     "; give both, or rotation: [rx, ry, rz]");
    ok = false;
    return true;
  }
  const auto d = c.direction(*dir, join(p, "direction"));
  const auto nrm = c.direction(*nor, join(p, "normal"));
  if (!d || !nrm) {
    ok = false;
    return true;
  }
  const double cosAngle = std::abs(d->dot(*nrm));
  if (cosAngle > 1.0 - 1e-9) {
    c.error(*nor, join(p, "normal") + " must not be parallel to " + join(p, "direction") +
                      "; the normal is perpendicular to the blade plane");
    ok = false;
    return true;
  }
  if (cosAngle > std::sin(kPi / 180.0))
    c.warn(*nor, join(p, "normal") + " is " + fmt(std::acos(cosAngle) * 180.0 / kPi) +
                     " degrees from direction, not 90; its component along direction is removed");
  frame.direction = *d;
  frame.normal = *nrm;
  return true;
}

/// Two blade-local points [[a, b], [a, b]] at @p path (@p shape names them in messages).
std::optional<std::array<Eigen::Vector2d, 2>> readPointPair(Checker& c, const TreeNode& n, const std::string& path,
                                                            const std::string& shape) {
  if (!c.isList(n, path, shape + ", each [a, b] in blade-local mm"))
    return std::nullopt;
  if (n.items.size() != 2) {
    c.error(n, path + ": expected " + shape + ", got " + std::to_string(n.items.size()) + " items");
    return std::nullopt;
  }
  const auto first = c.numbers(n.items[0], at(path, 0), 2);
  const auto second = c.numbers(n.items[1], at(path, 1), 2);
  if (!first || !second)
    return std::nullopt;
  return std::array<Eigen::Vector2d, 2>{Eigen::Vector2d((*first)[0], (*first)[1]),
                                        Eigen::Vector2d((*second)[0], (*second)[1])};
}

/// A blade-local rectangle [[a_lo, b_lo], [a_hi, b_hi]] at @p n, its high corner above the low
/// one on both axes; false (with the error given) otherwise.
bool readRectangle(Checker& c, const TreeNode& n, const std::string& path, Eigen::Vector2d& lo, Eigen::Vector2d& hi) {
  const auto corners = readPointPair(c, n, path, "[[a_low, b_low], [a_high, b_high]]");
  if (!corners)
    return false;
  lo = (*corners)[0];
  hi = (*corners)[1];
  if (hi.x() > lo.x() && hi.y() > lo.y())
    return true;
  c.error(n, path + ": the high corner must be above the low one on both axes, got [" + fmt(lo.x()) + ", " +
                 fmt(lo.y()) + "] and [" + fmt(hi.x()) + ", " + fmt(hi.y()) + "]");
  return false;
}

/// instruments[i].contact: {body: [[a, b], [a, b]], thickness_mm, friction}.
std::optional<ContactBody> readContact(Checker& c, const TreeNode& n, const std::string& path) {
  if (!c.isMap(n, path))
    return std::nullopt;
  c.checkKeys(n, path, {"body", "thickness_mm", "friction"});
  ContactBody body;
  bool ok = true;
  if (const TreeNode* b = c.required(n, "body", path, "give body: [[a_low, b_low], [a_high, b_high]] in blade-local mm"))
    ok = readRectangle(c, *b, join(path, "body"), body.lo, body.hi);
  else
    ok = false;
  if (const TreeNode* t = n.find("thickness_mm")) {
    if (auto v = c.number(*t, join(path, "thickness_mm"), above(0)))
      body.thicknessMm = *v;
    else
      ok = false;
  }
  if (const TreeNode* f = n.find("friction")) {
    if (auto v = c.number(*f, join(path, "friction"), atLeast(0)))
      body.friction = *v;
    else
      ok = false;
  }
  return ok ? std::optional<ContactBody>(body) : std::nullopt;
}

/// instruments[i].grasp: {jaws: [[a, b], [a, b]], depth_mm, close_s, open_s}.
std::optional<GraspDef> readGrasp(Checker& c, const TreeNode& n, const std::string& path) {
  if (!c.isMap(n, path))
    return std::nullopt;
  c.checkKeys(n, path, {"jaws", "depth_mm", "close_s", "open_s"});
  GraspDef g;
  bool ok = true;
  if (const TreeNode* j = n.find("jaws"))
    ok = readRectangle(c, *j, join(path, "jaws"), g.lo, g.hi);
  if (const TreeNode* d = n.find("depth_mm")) {
    if (auto v = c.number(*d, join(path, "depth_mm"), above(0))) g.depthMm = *v;
    else ok = false;
  }
  if (const TreeNode* t = c.required(n, "close_s", path, "give close_s: the time in s at which the jaws close")) {
    if (auto v = c.number(*t, join(path, "close_s"), atLeast(0))) g.closeS = *v;
    else ok = false;
  } else {
    ok = false;
  }
  if (const TreeNode* t = n.find("open_s")) {
    if (auto v = c.number(*t, join(path, "open_s"), atLeast(0))) {
      g.openS = *v;
      if (ok && !(*v > g.closeS)) {
        c.error(*t, join(path, "open_s") + " (" + fmt(*v) + ") must be after close_s (" + fmt(g.closeS) + ")");
        ok = false;
      }
    } else {
      ok = false;
    }
  }
  return ok ? std::optional<GraspDef>(g) : std::nullopt;
}

/// instruments[i].type, .contact and .grasp: what the instrument does to the tissue.
void readHandling(Checker& c, const TreeNode& n, const std::string& path, Instrument& inst) {
  if (const TreeNode* type = n.find("type"))
    if (auto k = c.choice(*type, join(path, "type"), {"scalpel", "retractor", "forceps"}))
      inst.type = std::array<const char*, 3>{"scalpel", "retractor", "forceps"}[*k];
  if (const TreeNode* contact = n.find("contact"))
    inst.contact = readContact(c, *contact, join(path, "contact"));
  else if (inst.type == "retractor")
    c.error(n, path + " is a retractor, which only pushes: give contact: {body: [[a_low, b_low], [a_high, b_high]], "
                      "thickness_mm: 1}");
  if (const TreeNode* grasp = n.find("grasp")) {
    if (inst.type != "forceps")
      c.error(*grasp, join(path, "grasp") + " is for forceps; set " + join(path, "type") + ": forceps or remove it");
    else
      inst.grasp = readGrasp(c, *grasp, join(path, "grasp"));
  } else if (inst.type == "forceps") {
    c.error(n, path + " is forceps, which grasp: give grasp: {jaws: [[a_low, b_low], [a_high, b_high]], "
                      "depth_mm: 2, close_s: 1}");
  }
}

void readInstrument(Context& ctx, const TreeNode& n, std::size_t index) {
  Checker& c = ctx.c;
  const std::string path = at("instruments", index);
  Instrument inst;
  if (!c.isMap(n, path))
    return;
  c.checkKeys(n, path, {"name", "type", "blade", "trajectory", "contact", "grasp"});
  if (const TreeNode* name = n.find("name")) {
    if (auto s = c.string(*name, join(path, "name"))) {
      inst.name = *s;
      if (s->empty())
        c.error(*name, join(path, "name") + " must not be empty");
    }
  } else if (index > 0) {
    inst.name = "scalpel" + std::to_string(index);
  }
  for (std::size_t j = 0; j < ctx.s.instruments.size(); ++j)
    if (ctx.s.instruments[j].name == inst.name)
      c.error(n.find("name") ? *n.find("name") : n, join(path, "name") + " '" + inst.name + "' is already used by " +
                                                         at("instruments", j) + "; instrument names must be unique");
  readHandling(c, n, path, inst);

  BladeEdge edge = BladeEdge::fromLength(inst.bladeLengthMm);
  bool ok = true;
  if (const TreeNode* blade = n.find("blade")) {
    const std::string bp = join(path, "blade");
    if (c.isMap(*blade, bp)) {
      c.checkKeys(*blade, bp, {"length_mm", "edge"});
      if (c.exclusive(*blade, "length_mm", "edge", bp)) {
        if (const TreeNode* len = blade->find("length_mm")) {
          if (auto v = c.number(*len, join(bp, "length_mm"), above(0))) {
            inst.bladeLengthMm = *v;
            edge = BladeEdge::fromLength(*v);
          } else {
            ok = false;
          }
        }
        if (const TreeNode* e = blade->find("edge")) {
          const std::string ep = join(bp, "edge");
          if (const auto ends = readPointPair(c, *e, ep, "[heel, tip]")) {
            edge.heel = (*ends)[0];
            edge.tip = (*ends)[1];
            inst.bladeLengthMm = edge.length();
            if (!(edge.length() > 0)) {
              c.error(*e, ep + " must have heel and tip apart (length > 0), got length 0");
              ok = false;
            }
          } else {
            ok = false;
          }
        }
      } else {
        ok = false;
      }
    }
  }

  const TreeNode* traj = c.required(n, "trajectory", path, "give trajectory: {keyframes: [{t, tip, direction, normal}]} or {file: recording.csv}");
  const std::string tp = join(path, "trajectory");
  Interpolation mode = Interpolation::Linear;
  std::vector<Keyframe> frames;
  const bool recorded = traj && traj->kind == Kind::Map && traj->find("file");
  if (recorded) {
    c.checkKeys(*traj, tp, detail::recordedTrajectoryKeys());
    ok = ok && detail::readRecordedSection(*traj, tp, ctx.s.baseDir, edge, inst, c.errors, c.warnings);
  } else if (traj && c.isMap(*traj, tp)) {
    c.checkKeys(*traj, tp, {"interpolation", "keyframes", "file"});
    if (const TreeNode* i = traj->find("interpolation"))
      if (auto k = c.choice(*i, join(tp, "interpolation"), {"linear", "smooth"}))
        mode = *k == 0 ? Interpolation::Linear : Interpolation::Smooth;
    const TreeNode* keys = c.required(*traj, "keyframes", tp, "give a list of {t, tip, direction, normal}");
    const std::string kp = join(tp, "keyframes");
    if (keys && c.isList(*keys, kp)) {
      if (keys->items.empty()) {
        c.error(*keys, kp + " must have at least one keyframe");
        ok = false;
      }
      for (std::size_t k = 0; k < keys->items.size(); ++k) {
        const TreeNode& key = keys->items[k];
        const std::string p = at(kp, k);
        if (!c.isMap(key, p)) {
          ok = false;
          continue;
        }
        c.checkKeys(key, p, {"t", "tip", "direction", "normal", "rotation"});
        Keyframe frame;
        if (!frames.empty()) { // orientation carries over from the previous keyframe
          frame.direction = frames.back().direction;
          frame.normal = frames.back().normal;
        }
        if (const TreeNode* tn = c.required(key, "t", p, "give the time in s")) {
          if (auto v = c.number(*tn, join(p, "t"), atLeast(0))) {
            frame.t = *v;
            if (!frames.empty() && !(frame.t > frames.back().t)) {
              c.error(*tn, join(p, "t") + " must be greater than the previous keyframe's t (" +
                               fmt(frames.back().t) + "), got " + tn->scalar);
              ok = false;
            }
          } else {
            ok = false;
          }
        } else {
          ok = false;
        }
        if (const TreeNode* tip = c.required(key, "tip", p, "give the blade tip position [x, y, z] in mm")) {
          if (auto v = c.vec3(*tip, join(p, "tip")))
            frame.tip = *v;
          else
            ok = false;
        } else {
          ok = false;
        }
        if (!readOrientation(c, key, p, frame, ok) && frames.empty() && k == 0) {
          c.error(key, p + " needs the blade orientation: direction and normal, or rotation: [rx, ry, rz]");
          ok = false;
        }
        frames.push_back(frame);
      }
    } else {
      ok = false;
    }
  } else {
    ok = false;
  }
  if (ok && recorded) {
    if (inst.trajectory.endTime() > ctx.s.simulation.duration + 1e-9)
      c.warn(*traj->find("file"), tp + " ends at " + fmt(inst.trajectory.endTime()) + " s, after the simulation's " +
                                      fmt(ctx.s.simulation.duration) + " s; the rest is not run (raise simulation.duration)");
  } else if (ok && !frames.empty()) {
    try {
      inst.trajectory = Trajectory(frames, mode, edge);
    } catch (const std::invalid_argument& e) {
      c.error(*traj, tp + ": " + e.what()); // every case is caught above; kept as a safety net
    }
    const double end = inst.trajectory.endTime();
    if (end > ctx.s.simulation.duration + 1e-9)
      c.warn(traj->find("keyframes")->items.back(),
             tp + " ends at " + fmt(end) + " s, after the simulation's " + fmt(ctx.s.simulation.duration) +
                 " s; the rest is not run (raise simulation.duration)");
  }
  ctx.s.instruments.push_back(inst);
}

void readTarget(Context& ctx, const TreeNode& n) {
  Checker& c = ctx.c;
  const std::string path = "target";
  if (!c.isMap(n, path))
    return;
  c.checkKeys(n, path, {"path", "depth_mm", "depth_profile", "depth_direction", "tolerance_mm"});
  Target target;
  bool ok = true;
  const TreeNode* pn = c.required(n, "path", path, "give the planned incision as a list of [x, y, z] points in mm");
  if (pn && c.isList(*pn, "target.path", "a list of [x, y, z] points")) {
    if (pn->items.size() < 2) {
      c.error(*pn, "target.path needs at least 2 points, got " + std::to_string(pn->items.size()));
      ok = false;
    }
    for (std::size_t i = 0; i < pn->items.size(); ++i) {
      if (auto v = c.vec3(pn->items[i], at("target.path", i))) {
        if (!target.path.empty() && (*v - target.path.back()).norm() < 1e-9)
          c.warn(pn->items[i], at("target.path", i) + " repeats the previous point");
        target.path.push_back(*v);
        target.pointWhere.push_back(pn->items[i].where);
      } else {
        ok = false;
      }
    }
  } else {
    ok = false;
  }
  const TreeNode* dm = n.find("depth_mm");
  const TreeNode* dp = n.find("depth_profile");
  if (!dm && !dp) {
    c.error(n, "target needs depth_mm (one depth) or depth_profile (a depth per path point)");
    ok = false;
  } else if (c.exclusive(n, "depth_mm", "depth_profile", path)) {
    if (dm) {
      if (auto v = c.number(*dm, "target.depth_mm", above(0)))
        target.depthMm.assign(target.path.size(), *v);
      else
        ok = false;
    } else if (c.isList(*dp, "target.depth_profile", "a list of depths in mm")) {
      if (pn && pn->kind == Kind::Sequence && dp->items.size() != pn->items.size()) {
        c.error(*dp, "target.depth_profile must have one depth per path point (" +
                         std::to_string(pn->items.size()) + "), got " + std::to_string(dp->items.size()));
        ok = false;
      }
      for (std::size_t i = 0; i < dp->items.size(); ++i) {
        if (auto v = c.number(dp->items[i], at("target.depth_profile", i), above(0)))
          target.depthMm.push_back(*v);
        else
          ok = false;
      }
    } else {
      ok = false;
    }
  } else {
    ok = false;
  }
  if (const TreeNode* dd = n.find("depth_direction")) {
    if (auto v = c.direction(*dd, "target.depth_direction"))
      target.depthDirection = *v;
  }
  c.num(n, "tolerance_mm", path, target.toleranceMm, above(0));
  if (!ok)
    return;
  // Depth is measured along depth_direction, so every segment must cross it clearly.
  for (std::size_t i = 0; i + 1 < target.path.size(); ++i) {
    const Eigen::Vector3d seg = target.path[i + 1] - target.path[i];
    if (seg.norm() > 0.0 && !depthDirectionCrosses(seg, target.depthDirection))
      c.error(pn->items[i + 1], at("target.path", i + 1) + ": the segment from the previous point runs "
                                "within 10 degrees of target.depth_direction; depth along it is "
                                "not defined there, so give a depth_direction across the path");
  }
  // An explicit crop box must hold the whole plan: the scorer compares in rest space.
  if (ctx.s.volume.crop == VolumeDef::Crop::Box) {
    for (std::size_t i = 0; i < target.path.size(); ++i) {
      const bool top = ctx.s.volume.box.contains(target.path[i]);
      if (!top || !ctx.s.volume.box.contains(target.bottom(i)))
        c.error(pn->items[i], at("target.path", i) + (top ? " (its planned bottom)" : "") +
                                  " lies outside volume.crop (" + ctx.cropNode->where +
                                  "); enlarge the crop box or move the point");
    }
  }
  ctx.s.target = target;
}

void readCut(Context& ctx, const TreeNode& n) {
  Checker& c = ctx.c;
  if (!c.isMap(n, "cut"))
    return;
  c.checkKeys(n, "cut", {"mode", "excise", "follow_tissue"});
  if (const TreeNode* m = n.find("mode"))
    if (auto k = c.choice(*m, "cut.mode", {"split", "snap"}))
      ctx.s.cut.mode = *k == 0 ? CutDef::Mode::Split : CutDef::Mode::Snap;
  if (const TreeNode* f = n.find("follow_tissue"))
    if (auto b = c.boolean(*f, "cut.follow_tissue"))
      ctx.s.cut.followTissue = *b;
  const TreeNode* e = n.find("excise");
  if (!e)
    return;
  if (!c.isMap(*e, "cut.excise", "a map with box, or loop and depth_mm"))
    return;
  c.checkKeys(*e, "cut.excise", {"box", "loop", "depth_mm"});
  ExciseDef ex;
  const TreeNode* box = e->find("box");
  const TreeNode* loop = e->find("loop");
  if (box && loop) {
    c.error(*loop, "cut.excise.loop cannot be given together with cut.excise.box; keep one");
    return;
  }
  if (box) {
    ex.kind = ExciseDef::Kind::Box;
    if (e->find("depth_mm"))
      c.error(*e->find("depth_mm"), "cut.excise.depth_mm applies only to a loop; a box has its own depth");
    if (auto b = c.box(*box, "cut.excise.box"))
      ex.box = *b;
    else
      return;
  } else if (loop) {
    ex.kind = ExciseDef::Kind::Loop;
    if (!c.isList(*loop, "cut.excise.loop", "a list of [x, y, z] points"))
      return;
    if (loop->items.size() < 3) {
      c.error(*loop, "cut.excise.loop needs at least 3 points (it is closed implicitly), got " +
                         std::to_string(loop->items.size()));
      return;
    }
    for (std::size_t i = 0; i < loop->items.size(); ++i)
      if (auto v = c.vec3(loop->items[i], at("cut.excise.loop", i)))
        ex.loop.push_back(*v);
    const TreeNode* d = c.required(*e, "depth_mm", "cut.excise", "give the depth of the removed prism in mm");
    if (!d)
      return;
    if (auto v = c.number(*d, "cut.excise.depth_mm", above(0)))
      ex.depthMm = *v;
    else
      return;
    if (ex.loop.size() != loop->items.size())
      return;
  } else {
    c.error(*e, "cut.excise needs box: [x0, y0, z0, x1, y1, z1] or loop: [[x, y, z], ...] with depth_mm");
    return;
  }
  ctx.s.cut.excise = ex;
}

void readCamera(Checker& c, const TreeNode& n, CameraDef& cam) {
  const std::string path = "render.camera";
  if (!c.isMap(n, path))
    return;
  c.checkKeys(n, path, {"eye", "target", "up", "fov_deg", "orbit"});
  c.num(n, "fov_deg", path, cam.fovDeg, Range{0, 180, true, true});
  if (const TreeNode* o = n.find("orbit")) {
    for (const char* k : {"eye", "target", "up"})
      if (const TreeNode* x = n.find(k))
        c.error(*x, join(path, k) + " cannot be given together with render.camera.orbit; keep one form");
    const std::string op = join(path, "orbit");
    cam.kind = CameraDef::Kind::Orbit;
    if (!c.isMap(*o, op))
      return;
    c.checkKeys(*o, op, {"center", "radius", "elevation_deg", "turns"});
    c.vector3(*o, "center", op, cam.center);
    c.num(*o, "radius", op, cam.radiusMm, above(0));
    c.num(*o, "elevation_deg", op, cam.elevationDeg, closed(-90, 90));
    c.num(*o, "turns", op, cam.turns);
    return;
  }
  if (n.find("eye") || n.find("target") || n.find("up")) {
    cam.kind = CameraDef::Kind::LookAt;
    c.vector3(n, "eye", path, cam.eye);
    c.vector3(n, "target", path, cam.target);
    if (const TreeNode* up = n.find("up"))
      if (auto v = c.direction(*up, join(path, "up")))
        cam.up = *v;
    const Eigen::Vector3d view = cam.target - cam.eye;
    if (!(view.norm() > 1e-9))
      c.error(n, path + ": eye and target must differ");
    else if (view.normalized().cross(cam.up).norm() < 1e-6)
      c.error(n, path + ".up must not be parallel to the view direction (target - eye)");
  }
}

void readRender(Context& ctx, const TreeNode& n) {
  Checker& c = ctx.c;
  const std::string path = "render";
  RenderDef r;
  if (n.kind != Kind::Null) { // "render:" with nothing renders with the defaults
    if (!c.isMap(n, path))
      return;
    c.checkKeys(n, path, {"width", "height", "every_steps", "fps", "camera", "lights", "background", "samples",
                          "color_mode"});
    c.whole(n, "width", path, r.width, closed(1, 16384));
    c.whole(n, "height", path, r.height, closed(1, 16384));
    if (c.exclusive(n, "every_steps", "fps", path)) {
      c.whole(n, "every_steps", path, r.everySteps, closed(1, 1e8));
      if (const TreeNode* f = n.find("fps")) {
        if (auto fps = c.number(*f, "render.fps", above(0))) {
          const double dt = ctx.s.simulation.dt;
          r.everySteps = static_cast<int>(std::max<long long>(1, std::llround(1.0 / (*fps * dt))));
          const double actual = 1.0 / (r.everySteps * dt);
          if (std::abs(actual - *fps) > 0.01 * *fps)
            c.warn(*f, "render.fps " + f->scalar + " is not a whole number of steps of dt; a frame every " +
                           std::to_string(r.everySteps) + " steps gives " + fmt(actual) + " fps");
        }
      }
    }
    if (const TreeNode* cam = n.find("camera"))
      readCamera(c, *cam, r.camera);
    if (const TreeNode* lights = n.find("lights")) {
      if (c.isList(*lights, "render.lights", "a list of lights")) {
        for (std::size_t i = 0; i < lights->items.size(); ++i) {
          const TreeNode& l = lights->items[i];
          const std::string lp = at("render.lights", i);
          if (!c.isMap(l, lp))
            continue;
          c.checkKeys(l, lp, {"direction", "color", "intensity"});
          LightDef light;
          if (const TreeNode* d = l.find("direction"))
            if (auto v = c.direction(*d, join(lp, "direction")))
              light.direction = *v;
          c.vector3(l, "color", lp, light.color, closed(0, 1));
          c.num(l, "intensity", lp, light.intensity, atLeast(0));
          r.lights.push_back(light);
        }
      }
    }
    c.vector3(n, "background", path, r.background, closed(0, 1));
    c.whole(n, "samples", path, r.samples, closed(1, 16));
    if (const TreeNode* m = n.find("color_mode"))
      if (auto k = c.choice(*m, "render.color_mode", {"tissue", "strain"}))
        r.colorMode = *k == 0 ? RenderDef::ColorMode::Tissue : RenderDef::ColorMode::Strain;
  }
  if (r.lights.empty()) {
    r.lightsDefault = true;
    r.lights.push_back(LightDef{});
    r.lights.back().direction.normalize();
  }
  ctx.s.render = r;
}

void readReport(Context& ctx, const TreeNode& n) {
  Checker& c = ctx.c;
  if (n.kind == Kind::Null)
    return;
  if (!c.isMap(n, "report"))
    return;
  c.checkKeys(n, "report", {"html", "key_frames"});
  c.flag(n, "html", "report", ctx.s.report.html);
  c.flag(n, "key_frames", "report", ctx.s.report.keyFrames);
  if (const TreeNode* k = n.find("key_frames"))
    if (ctx.s.report.keyFrames && !ctx.s.render)
      c.warn(*k, "report.key_frames needs a render section; the report will have no key frames");
}

Scenario validate(const TreeNode& root, const std::string& displayName, const std::string& baseDir,
                  std::vector<std::string> errors) {
  Checker c;
  c.errors = std::move(errors);
  Scenario s;
  s.sourceName = displayName;
  s.baseDir = baseDir;
  s.name = std::filesystem::path(displayName).stem().string();
  Context ctx{c, s};

  if (root.kind == Kind::Null) {
    c.error(root, "the scenario is empty; expected a map with volume, tissues and instruments");
  } else if (c.isMap(root, "the scenario", "a map with volume, tissues and instruments")) {
    c.checkKeys(root, "", {"name", "description", "volume", "tissues", "simulation", "instruments", "target",
                           "cut", "render", "report", "criteria"});
    if (const TreeNode* n = root.find("name"))
      if (auto v = c.string(*n, "name"))
        s.name = *v;
    if (const TreeNode* n = root.find("description"))
      if (auto v = c.string(*n, "description"))
        s.description = *v;
    // Order matters: later sections refer to tissues (pins), dt (fps) and the crop (target).
    if (const TreeNode* n = c.required(root, "volume", "", "add volume: {source: FILE or phantom:NAME}"))
      readVolume(ctx, *n);
    if (const TreeNode* n = c.required(root, "tissues", "", "add tissues: [{name, iso or range}]"))
      readTissues(ctx, *n);
    readSimulation(ctx, root.find("simulation"));
    // No instruments is a scene that is only meshed (and simulated): a meshing sweep.
    const TreeNode* instruments = root.find("instruments");
    if (instruments && instruments->kind != TreeNode::Kind::Null) {
      if (c.isList(*instruments, "instruments", "a list of instruments"))
        for (std::size_t i = 0; i < instruments->items.size(); ++i)
          readInstrument(ctx, instruments->items[i], i);
    }
    if (!instruments || instruments->kind == TreeNode::Kind::Null || instruments->items.empty())
      c.warn(instruments ? *instruments : root, "no instruments: nothing is cut; the run meshes the scene (and simulates it "
                                                "with a physics section)");
    if (const TreeNode* n = root.find("target"))
      readTarget(ctx, *n);
    else
      c.warn(root, "no target section: the report measures the cut against the blade's sweep only (no accuracy score)");
    if (const TreeNode* n = root.find("cut"))
      readCut(ctx, *n);
    if (const TreeNode* n = root.find("render"))
      readRender(ctx, *n);
    if (const TreeNode* n = root.find("report"))
      readReport(ctx, *n);
    if (const TreeNode* n = root.find("criteria"))
      detail::readCriteriaSection(*n, s.criteria, c.errors);
  }

  if (!c.errors.empty())
    throw InputError(detail::problemsText(c.errors));
  s.warnings = std::move(c.warnings);
  return s;
}

} // namespace

Eigen::Vector3d PinRegion::offsetAt(double t) const {
  if (motionTimes.empty())
    return Eigen::Vector3d::Zero();
  return interpolateTrack(motionTimes, motionOffsets, motionInterpolation, t);
}

bool Scenario::hasPlasticity() const {
  for (const Tissue& t : tissues)
    if (t.material.plastic())
      return true;
  return false;
}

std::vector<engine::Material> Scenario::materials() const {
  std::vector<engine::Material> out;
  for (const Tissue& t : tissues)
    out.push_back(t.material);
  return out;
}

Scenario parseScenarioString(const std::string& yaml, const std::string& displayName,
                             const std::string& baseDir, const ParseOptions& options) {
  std::vector<std::string> errors;
  TreeNode root;
  if (!detail::loadTree(yaml, displayName, root, errors))
    throw InputError(detail::problemsText(errors));
  for (const std::string& o : options.overrides)
    detail::applyOverride(root, o, errors);
  return validate(root, displayName, baseDir, std::move(errors));
}

Scenario parseScenarioFile(const std::string& path, const ParseOptions& options) {
  std::ifstream in(path, std::ios::binary);
  if (!in)
    throw InputError(path + ": cannot open the scenario file; check the path (built-in scenarios are in " +
                     builtinScenarioDir() + ")");
  std::ostringstream text;
  text << in.rdbuf();
  std::string base = std::filesystem::path(path).parent_path().string();
  if (base.empty())
    base = ".";
  return parseScenarioString(text.str(), path, std::filesystem::absolute(base).lexically_normal().string(), options);
}

std::string builtinScenarioDir() { return std::string(INCISE_ASSETS_DIR) + "/scenarios"; }

std::optional<Aabb> cropRegion(const Scenario& s) {
  switch (s.volume.crop) {
  case VolumeDef::Crop::None:
    return std::nullopt;
  case VolumeDef::Crop::Box:
    return s.volume.box;
  case VolumeDef::Crop::Auto:
    break;
  }
  Aabb box = Aabb::empty();
  for (const Instrument& inst : s.instruments)
    box.extend(inst.trajectory.reachBox());
  if (s.target)
    for (std::size_t i = 0; i < s.target->path.size(); ++i) {
      box.extend(s.target->path[i]);
      box.extend(s.target->bottom(i));
    }
  if (s.cut.excise) {
    const ExciseDef& e = *s.cut.excise;
    if (e.kind == ExciseDef::Kind::Box)
      box.extend(e.box);
    const Eigen::Vector3d down = s.target ? s.target->depthDirection : Eigen::Vector3d(0, 0, -1);
    for (const Eigen::Vector3d& p : e.loop) {
      box.extend(p);
      box.extend(p + e.depthMm * down);
    }
  }
  if (box.isEmpty())
    return std::nullopt;
  return box.inflated(s.volume.marginMm);
}

} // namespace incise::scenarios
