#include "incise/scenarios/materials.h"

#include <stdexcept>

namespace incise::scenarios {

namespace {

struct Preset {
  const char* name;
  double densityKgM3, modulusKpa, poisson, viscosityPaS;
};

// Young's moduli at small strain: skin within the 1e1..1e3 kPa range of in vivo tests
// (Joodaki and Panzer 2018), fat 3 kPa (Samani et al. 2007: 3.25 +- 0.91 kPa), relaxed
// skeletal muscle and arterial wall from Fung 1993. Viscosities are Kelvin-Voigt values of
// the order that shear-wave and MR elastography report for soft tissue (a few Pa s).
constexpr Preset kPresets[] = {
    {"soft", 1050.0, 30.0, 0.45, 5.0},
    {"skin", 1100.0, 100.0, 0.45, 10.0},
    {"fat", 920.0, 3.0, 0.45, 2.0},
    {"muscle", 1060.0, 20.0, 0.45, 5.0},
    {"vessel", 1060.0, 500.0, 0.45, 10.0},
};

} // namespace

const std::vector<std::string>& materialPresetNames() {
  static const std::vector<std::string> names = [] {
    std::vector<std::string> out;
    for (const Preset& p : kPresets) out.emplace_back(p.name);
    return out;
  }();
  return names;
}

engine::Material materialPreset(const std::string& preset, const std::string& name) {
  for (const Preset& p : kPresets) {
    if (preset != p.name) continue;
    engine::Material m;
    m.name = name;
    m.density = p.densityKgM3 * 1e-6;   // kg/m^3 to g/mm^3
    m.youngsModulus = p.modulusKpa * 1e3; // kPa to Pa = g/(mm s^2)
    m.poissonRatio = p.poisson;
    m.viscosity = p.viscosityPaS;
    return m;
  }
  throw std::out_of_range("unknown material preset '" + preset + "'");
}

} // namespace incise::scenarios
