#include "test_meshes.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <map>
#include <utility>

namespace incise::render::test {

MeshView TestMesh::view() const {
  MeshView v;
  v.positions = positions.data();
  v.vertexCount = positions.size() / 3;
  v.triangles = triangles.data();
  v.triangleCount = triangles.size() / 3;
  v.triangleColorId = colorIds.empty() ? nullptr : colorIds.data();
  v.scalar = scalar.empty() ? nullptr : scalar.data();
  return v;
}

TestMesh cube(float side) {
  TestMesh m;
  const float h = side / 2;
  for (int i = 0; i < 8; ++i)
    m.positions.insert(m.positions.end(), {(i & 1) ? h : -h, (i & 2) ? h : -h, (i & 4) ? h : -h});
  // Quads as (a, b, c, d), counter-clockwise seen from outside.
  const std::uint32_t quads[6][4] = {{0, 4, 6, 2}, {1, 3, 7, 5}, {0, 1, 5, 4},
                                     {2, 6, 7, 3}, {0, 2, 3, 1}, {4, 5, 7, 6}};
  for (int f = 0; f < 6; ++f) {
    const auto* q = quads[f];
    m.triangles.insert(m.triangles.end(), {q[0], q[1], q[2], q[0], q[2], q[3]});
    m.colorIds.insert(m.colorIds.end(), 2, f == 5 ? 1 : 0);
  }
  return m;
}

TestMesh icosphere(float radius, int levels) {
  const float t = (1.f + std::sqrt(5.f)) / 2.f;
  std::vector<float> p = {-1, t,  0,  1, t, 0,  -1, -t, 0,  1, -t, 0, 0,  -1, t,  0,  1, t,
                          0,  -1, -t, 0, 1, -t, t,  0,  -1, t, 0,  1, -t, 0,  -1, -t, 0, 1};
  std::vector<std::uint32_t> tri = {0, 11, 5, 0, 5,  1,  0,  1,  7,  0,  7, 10, 0, 10, 11,
                                    1, 5,  9, 5, 11, 4,  11, 10, 2,  10, 7, 6,  7, 1,  8,
                                    3, 9,  4, 3, 4,  2,  3,  2,  6,  3,  6, 8,  3, 8,  9,
                                    4, 9,  5, 2, 4,  11, 6,  2,  10, 8,  6, 7,  9, 8,  1};
  auto normalize = [&](std::uint32_t i) {
    float* v = &p[3 * i];
    const float l = std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
    for (int k = 0; k < 3; ++k)
      v[k] /= l;
  };
  for (std::uint32_t i = 0; i < 12; ++i)
    normalize(i);
  for (int level = 0; level < levels; ++level) {
    std::map<std::pair<std::uint32_t, std::uint32_t>, std::uint32_t> mid;
    auto midpoint = [&](std::uint32_t a, std::uint32_t b) {
      const std::pair<std::uint32_t, std::uint32_t> key(std::min(a, b), std::max(a, b));
      auto it = mid.find(key);
      if (it != mid.end())
        return it->second;
      const std::uint32_t i = std::uint32_t(p.size() / 3);
      for (int k = 0; k < 3; ++k)
        p.push_back((p[3 * a + k] + p[3 * b + k]) / 2);
      normalize(i);
      mid.emplace(key, i);
      return i;
    };
    std::vector<std::uint32_t> next;
    for (std::size_t f = 0; f < tri.size(); f += 3) {
      const std::uint32_t a = tri[f], b = tri[f + 1], c = tri[f + 2];
      const std::uint32_t ab = midpoint(a, b), bc = midpoint(b, c), ca = midpoint(c, a);
      next.insert(next.end(), {a, ab, ca, b, bc, ab, c, ca, bc, ab, bc, ca});
    }
    tri.swap(next);
  }
  TestMesh m;
  m.positions.resize(p.size());
  for (std::size_t i = 0; i < p.size(); ++i)
    m.positions[i] = p[i] * radius;
  for (std::size_t i = 0; i < p.size() / 3; ++i)
    m.scalar.push_back(p[3 * i + 2]);
  m.triangles = tri;
  m.colorIds.assign(tri.size() / 3, 0);
  return m;
}

std::string tmpPath(const std::string& name) {
  std::filesystem::create_directories(INCISE_TEST_TMP);
  return std::string(INCISE_TEST_TMP) + "/" + name;
}

void removeTriangle(TestMesh& mesh, std::size_t t) {
  mesh.triangles.erase(mesh.triangles.begin() + long(3 * t),
                       mesh.triangles.begin() + long(3 * t + 3));
  mesh.colorIds.erase(mesh.colorIds.begin() + long(t));
}

} // namespace incise::render::test
