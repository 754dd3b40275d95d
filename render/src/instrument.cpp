// OBJ reading and blade placement for instrument meshes.
#include "incise/render/instrument.h"

#include <cctype>
#include <cmath>
#include <fstream>
#include <sstream>

#include "incise/base/error.h"

namespace incise::render {

MeshView OwnedMesh::view() const {
  MeshView v;
  v.positions = positions.data();
  v.vertexCount = positions.size() / 3;
  v.triangles = triangles.data();
  v.triangleCount = triangles.size() / 3;
  v.triangleColorId = triangleColorId.empty() ? nullptr : triangleColorId.data();
  return v;
}

OwnedMesh readObj(const std::string& path) {
  std::ifstream in(path);
  if (!in)
    throw InputError(path + ": cannot open OBJ file; check the path");
  OwnedMesh mesh;
  std::uint8_t color = 0;
  std::string line;
  for (int lineNo = 1; std::getline(in, line); ++lineNo) {
    std::istringstream ls(line);
    std::string tag;
    ls >> tag;
    const std::string where = path + ":" + std::to_string(lineNo) + ": ";
    if (tag == "v") {
      float x, y, z;
      if (!(ls >> x >> y >> z))
        throw InputError(where + "vertex needs three numbers (v x y z)");
      mesh.positions.insert(mesh.positions.end(), {x, y, z});
    } else if (tag == "f") {
      std::vector<std::uint32_t> face;
      std::string token;
      const long count = long(mesh.positions.size() / 3);
      while (ls >> token) {
        long index = 0;
        try {
          index = std::stol(token.substr(0, token.find('/')));
        } catch (const std::exception&) {
          throw InputError(where + "bad face index '" + token + "'");
        }
        if (index < 0)
          index += count + 1; // relative to the end
        if (index < 1 || index > count)
          throw InputError(where + "face index " + token + " outside 1.." + std::to_string(count));
        face.push_back(std::uint32_t(index - 1));
      }
      if (face.size() < 3)
        throw InputError(where + "a face needs at least three vertices");
      for (std::size_t k = 1; k + 1 < face.size(); ++k) {
        mesh.triangles.insert(mesh.triangles.end(), {face[0], face[k], face[k + 1]});
        mesh.triangleColorId.push_back(color);
      }
    } else if (tag == "usemtl") {
      std::string name;
      ls >> name;
      std::size_t digits = name.size();
      while (digits > 0 && std::isdigit(static_cast<unsigned char>(name[digits - 1])))
        --digits;
      color = digits < name.size() ? std::uint8_t(std::stoi(name.substr(digits)) & 0xff) : 0;
    }
  }
  if (mesh.triangles.empty())
    throw InputError(path + ": OBJ file has no faces");
  return mesh;
}

OwnedMesh placeBlade(const OwnedMesh& model, const std::array<float, 3>& heel,
                     const std::array<float, 3>& tip, const std::array<float, 3>& spineDir) {
  const float e[3] = {tip[0] - heel[0], tip[1] - heel[1], tip[2] - heel[2]};
  const float length = std::sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2]);
  if (!(length > 0))
    throw InputError("blade: heel and tip are the same point; the blade needs a length");
  const float x[3] = {e[0] / length, e[1] / length, e[2] / length};
  const float along = spineDir[0] * x[0] + spineDir[1] * x[1] + spineDir[2] * x[2];
  float z[3] = {spineDir[0] - along * x[0], spineDir[1] - along * x[1], spineDir[2] - along * x[2]};
  const float zl = std::sqrt(z[0] * z[0] + z[1] * z[1] + z[2] * z[2]);
  if (!(zl > 1e-6f))
    throw InputError("blade: the spine direction is parallel to the cutting edge; give a "
                     "direction across the edge");
  for (float& c : z)
    c /= zl;
  // y = z cross x keeps the model frame right-handed.
  const float y[3] = {z[1] * x[2] - z[2] * x[1], z[2] * x[0] - z[0] * x[2],
                      z[0] * x[1] - z[1] * x[0]};
  OwnedMesh out = model;
  for (std::size_t i = 0; i + 2 < out.positions.size(); i += 3) {
    const float* p = &model.positions[i];
    for (int k = 0; k < 3; ++k)
      out.positions[i + k] = heel[k] + length * (p[0] * x[k] + p[1] * y[k] + p[2] * z[k]);
  }
  return out;
}

std::string scalpelModelPath(const std::string& assetsDir) {
  return assetsDir + "/instruments/scalpel.obj";
}

} // namespace incise::render
