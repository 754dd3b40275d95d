// Crease-aware normals: corners are merged across smooth edges with a union-find, so a render
// vertex is one "smooth fan" of corners around a source vertex.
#include "incise/render/normals.h"

#include <algorithm>
#include <cmath>
#include <numeric>

namespace incise::render {
namespace {

struct EdgeUse {
  std::uint64_t key; // (min vertex << 32) | max vertex
  std::uint32_t tri;
  std::uint8_t local; // edge from corner local to corner (local + 1) % 3
};

std::uint32_t findRoot(std::vector<std::uint32_t>& parent, std::uint32_t c) {
  while (parent[c] != c) {
    parent[c] = parent[parent[c]]; // path halving keeps the trees flat
    c = parent[c];
  }
  return c;
}

void unite(std::vector<std::uint32_t>& parent, std::uint32_t a, std::uint32_t b) {
  a = findRoot(parent, a);
  b = findRoot(parent, b);
  // The smaller corner becomes the root, so the grouping does not depend on edge order.
  if (a < b)
    parent[b] = a;
  else if (b < a)
    parent[a] = b;
}

} // namespace

CreaseSplit computeCreaseSplit(const float* positions, std::size_t vertexCount,
                               const std::uint32_t* triangles, std::size_t triangleCount,
                               const std::uint8_t* triangleColorId, float creaseAngleDeg) {
  (void)vertexCount;
  // Unit face normals (zero for degenerate triangles, which then never join a smooth fan).
  std::vector<float> faceNormal(3 * triangleCount, 0.f);
  for (std::size_t t = 0; t < triangleCount; ++t) {
    const float* a = positions + 3 * std::size_t(triangles[3 * t]);
    const float* b = positions + 3 * std::size_t(triangles[3 * t + 1]);
    const float* c = positions + 3 * std::size_t(triangles[3 * t + 2]);
    const float u[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]};
    const float v[3] = {c[0] - a[0], c[1] - a[1], c[2] - a[2]};
    float n[3] = {u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]};
    const float len = std::sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
    if (len > 0) {
      for (int k = 0; k < 3; ++k)
        faceNormal[3 * t + k] = n[k] / len;
    }
  }

  std::vector<EdgeUse> edges;
  edges.reserve(3 * triangleCount);
  for (std::size_t t = 0; t < triangleCount; ++t) {
    for (std::uint8_t k = 0; k < 3; ++k) {
      const std::uint64_t a = triangles[3 * t + k], b = triangles[3 * t + (k + 1) % 3];
      edges.push_back({(std::min(a, b) << 32) | std::max(a, b), std::uint32_t(t), k});
    }
  }
  std::sort(edges.begin(), edges.end(), [](const EdgeUse& x, const EdgeUse& y) {
    return x.key != y.key ? x.key < y.key : (x.tri != y.tri ? x.tri < y.tri : x.local < y.local);
  });

  const float cosCrease = std::cos(creaseAngleDeg * 3.14159265358979f / 180.f);
  std::vector<std::uint32_t> parent(3 * triangleCount);
  std::iota(parent.begin(), parent.end(), 0u);
  for (std::size_t i = 0; i < edges.size();) {
    std::size_t j = i;
    while (j < edges.size() && edges[j].key == edges[i].key)
      ++j;
    if (j - i == 2) { // manifold edge; boundary and non-manifold edges are creases
      const EdgeUse& e1 = edges[i];
      const EdgeUse& e2 = edges[i + 1];
      const std::uint32_t* t1 = triangles + 3 * std::size_t(e1.tri);
      const std::uint32_t* t2 = triangles + 3 * std::size_t(e2.tri);
      // Consistent orientation means the edge runs a->b in one triangle and b->a in the other.
      const bool opposite = t1[e1.local] == t2[(e2.local + 1) % 3];
      const float* n1 = &faceNormal[3 * std::size_t(e1.tri)];
      const float* n2 = &faceNormal[3 * std::size_t(e2.tri)];
      const float dot = n1[0] * n2[0] + n1[1] * n2[1] + n1[2] * n2[2];
      const bool sameColor = !triangleColorId || triangleColorId[e1.tri] == triangleColorId[e2.tri];
      if (opposite && sameColor && dot >= cosCrease && e1.tri != e2.tri) {
        // Corners at the edge's start in triangle 1 pair with the edge's end in triangle 2.
        const std::uint32_t c1a = 3 * e1.tri + e1.local, c1b = 3 * e1.tri + (e1.local + 1) % 3;
        const std::uint32_t c2a = 3 * e2.tri + e2.local, c2b = 3 * e2.tri + (e2.local + 1) % 3;
        unite(parent, c1a, c2b);
        unite(parent, c1b, c2a);
      }
    }
    i = j;
  }

  CreaseSplit split;
  split.renderTriangles.resize(3 * triangleCount);
  std::vector<std::uint32_t> rootToRender(3 * triangleCount, UINT32_MAX);
  for (std::uint32_t c = 0; c < 3 * triangleCount; ++c) {
    const std::uint32_t root = findRoot(parent, c);
    if (rootToRender[root] == UINT32_MAX) {
      rootToRender[root] = std::uint32_t(split.renderToSource.size());
      split.renderToSource.push_back(triangles[c]);
    }
    split.renderTriangles[c] = rootToRender[root];
  }
  return split;
}

void computeSplitNormals(const float* positions, const CreaseSplit& split,
                         std::vector<float>& outNormals) {
  const std::size_t renderCount = split.renderToSource.size();
  outNormals.assign(3 * renderCount, 0.f);
  const std::size_t triangleCount = split.renderTriangles.size() / 3;
  for (std::size_t t = 0; t < triangleCount; ++t) {
    const std::uint32_t* r = &split.renderTriangles[3 * t];
    const float* a = positions + 3 * std::size_t(split.renderToSource[r[0]]);
    const float* b = positions + 3 * std::size_t(split.renderToSource[r[1]]);
    const float* c = positions + 3 * std::size_t(split.renderToSource[r[2]]);
    const float u[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]};
    const float v[3] = {c[0] - a[0], c[1] - a[1], c[2] - a[2]};
    // The cross product's length is twice the area: area weighting comes for free.
    const float n[3] = {u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2],
                        u[0] * v[1] - u[1] * v[0]};
    for (int k = 0; k < 3; ++k) {
      float* o = &outNormals[3 * std::size_t(r[k])];
      o[0] += n[0];
      o[1] += n[1];
      o[2] += n[2];
    }
  }
  for (std::size_t i = 0; i < renderCount; ++i) {
    float* o = &outNormals[3 * i];
    const float len = std::sqrt(o[0] * o[0] + o[1] * o[1] + o[2] * o[2]);
    if (len > 0) {
      o[0] /= len;
      o[1] /= len;
      o[2] /= len;
    } else {
      o[0] = 0;
      o[1] = 0;
      o[2] = 1;
    }
  }
}

} // namespace incise::render
