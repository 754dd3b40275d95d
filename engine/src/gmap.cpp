// The tissue map: marching cubes into a CGAL 3-G-map, and the queries over it.
// This is one of the few translation units that include CGAL.

#include <algorithm>
#include <functional>
#include <chrono>
#include <cmath>
#include <map>
#include <sstream>
#include <stdexcept>
#include <unordered_map>

#include <Eigen/Dense>
#include <tbb/parallel_for.h>

#include "cube_polygons.h"
#include "incise/base/stopwatch.h"
#include "incise/base/error.h"
#include "tissue_map_impl.h"

namespace incise::engine {
namespace {

using Clock = std::chrono::steady_clock;

/// The darts of one polygon on a lattice face, kept until the neighbouring cube sews to it.
struct FacePolygon {
  std::uint8_t count = 0;
  std::array<gm::VertexAttr, 6> vertices{};
  std::array<gm::Dart, 12> darts{};
};
struct FaceRecord {
  std::uint8_t count = 0;
  std::array<FacePolygon, 2> polygons;
};

/// Affine index -> world map.
struct Affine {
  Eigen::Matrix3d linear;
  Eigen::Vector3d offset;
  explicit Affine(const std::array<double, 12>& m) {
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c)
        linear(r, c) = m[r * 4 + c];
      offset[r] = m[r * 4 + 3];
    }
  }
  Eigen::Vector3d operator()(const Eigen::Vector3d& p) const { return linear * p + offset; }
};

/// Builds the map cube by cube, z slowest. Vertices live in two rolling planes of attribute
/// handles; the faces a later cube sews to live in rolling records (one for -x, a row for -y,
/// a slab for -z), so memory beyond the map itself is O(nx * ny).
class Mesher {
public:
  Mesher(const LatticeFieldView& field, const MeshOptions& options, TissueMap::Impl& map)
      : f_(field), opt_(options), m_(map), lcc_(map.lcc), toWorld_(field.indexToWorld) {
    nx_ = field.dims[0];
    ny_ = field.dims[1];
    nz_ = field.dims[2];
    planeSize_ = std::size_t(nx_) * ny_ * 4;
    cubeVolume_ = std::abs(toWorld_.linear.determinant());
    volumeSign_ = toWorld_.linear.determinant() < 0 ? -1.0 : 1.0;
  }

  void run(MeshTimings* timings) {
    auto t0 = Clock::now();
    mc::cubeTemplate(0, 0); // builds the table once
    if (timings)
      timings->templatesMs = msSince(t0);
    t0 = Clock::now();
    computeMasks();
    reserve();
    std::vector<gm::VertexAttr> planeLow(planeSize_), planeHigh(planeSize_);
    low_ = &planeLow;
    high_ = &planeHigh;
    yFaces_.assign(nx_ - 1, FaceRecord{});
    zFaces_.assign(std::size_t(nx_ - 1) * (ny_ - 1), FaceRecord{});
    for (int z = 0; z + 1 < nz_; ++z) {
      for (int y = 0; y + 1 < ny_; ++y) {
        xFace_ = FaceRecord{};
        for (int x = 0; x + 1 < nx_; ++x)
          buildCube(x, y, z);
      }
      std::swap(low_, high_);
      std::fill(high_->begin(), high_->end(), gm::VertexAttr{});
    }
    if (timings)
      timings->buildMs = msSince(t0);
  }

private:
  bool inside(std::size_t i) const { return f_.values[i] > opt_.iso; } // NaN is outside

  void computeMasks() {
    const std::size_t cx = nx_ - 1, cy = ny_ - 1, cz = nz_ - 1;
    masks_.assign(cx * cy * cz, 0);
    tbb::parallel_for(std::size_t(0), cz, [&](std::size_t z) {
      for (std::size_t y = 0; y < cy; ++y)
        for (std::size_t x = 0; x < cx; ++x) {
          std::uint8_t mask = 0;
          for (int b = 0; b < 8; ++b)
            if (inside(f_.index(int(x) + (b & 1), int(y) + (b >> 1 & 1), int(z) + (b >> 2 & 1))))
              mask |= std::uint8_t(1u << b);
          masks_[x + cx * (y + cy * z)] = mask;
        }
    });
  }

  void reserve() {
    std::size_t darts = 0, full = 0, crossed = 0;
    for (std::uint8_t m : masks_) {
      if (m == 0xff)
        ++full;
      else if (m != 0)
        ++crossed;
    }
    darts = 48 * full + 40 * crossed;
    lcc_.darts().reserve(darts);
    lcc_.attributes<0>().reserve(full + 2 * crossed + 16);
    lcc_.attributes<3>().reserve(full + crossed + 16);
  }

  /// Vertex handle slot of a local reference of cube (x, y, z); creates the vertex if new.
  gm::VertexAttr vertexFor(int x, int y, int z, int ref) {
    int cx = x, cy = y, cz = z, slot = 3;
    if (ref < 8) {
      cx += ref & 1;
      cy += ref >> 1 & 1;
      cz += ref >> 2 & 1;
    } else {
      const int e = ref - 8;
      const int low = mc::edgeCorners(e)[0];
      cx += low & 1;
      cy += low >> 1 & 1;
      cz += low >> 2 & 1;
      slot = e / 4;
    }
    std::vector<gm::VertexAttr>& plane = cz == z ? *low_ : *high_;
    gm::VertexAttr& h = plane[(std::size_t(cx) + std::size_t(nx_) * cy) * 4 + slot];
    if (h != gm::VertexAttr{})
      return h;
    Eigen::Vector3d p(cx, cy, cz);
    if (slot < 3) {
      Eigen::Vector3i q(cx, cy, cz);
      q[slot] += 1;
      const double f0 = f_.values[f_.index(cx, cy, cz)];
      const double f1 = f_.values[f_.index(q[0], q[1], q[2])];
      double t = (double(opt_.iso) - f0) / (f1 - f0);
      if (!std::isfinite(t))
        t = 0.5;
      t = std::clamp(t, opt_.minEdgeFraction, 1.0 - opt_.minEdgeFraction);
      p[slot] += t;
    }
    h = newVertex(toWorld_(p));
    return h;
  }

  gm::VertexAttr newVertex(const Eigen::Vector3d& w) {
    gm::VertexAttr h = lcc_.create_vertex_attribute(gm::Point(w.x(), w.y(), w.z()));
    h->info() = std::uint32_t(m_.rest.size());
    m_.rest.push_back(w);
    m_.mass.push_back(0.0);
    m_.vertexAttr.push_back(h);
    m_.particleAlive.push_back(1);
    return h;
  }

  /// Asymptotic decider: an ambiguous face joins its inside corners when the product of the
  /// inside diagonal (values relative to iso) exceeds that of the outside diagonal, i.e. when
  /// the bilinear saddle lies inside. Products commute, so both cubes decide the same.
  std::uint8_t joinedFaces(int x, int y, int z, std::uint8_t mask) const {
    const std::uint8_t amb = mc::ambiguousFaces(mask);
    std::uint8_t joined = 0;
    for (int fc = 0; fc < 6; ++fc) {
      if (!(amb >> fc & 1))
        continue;
      const auto q = mc::faceCorners(fc);
      double g[4];
      for (int k = 0; k < 4; ++k)
        g[k] = double(f_.values[f_.index(x + (q[k] & 1), y + (q[k] >> 1 & 1), z + (q[k] >> 2 & 1))]) -
               double(opt_.iso);
      const bool in0 = mask >> q[0] & 1;
      const double inProduct = in0 ? g[0] * g[2] : g[1] * g[3];
      const double outProduct = in0 ? g[1] * g[3] : g[0] * g[2];
      if (inProduct > outProduct)
        joined |= std::uint8_t(1u << fc);
    }
    return joined;
  }

  std::uint8_t tissueOf(int x, int y, int z, std::uint8_t cornerMask) const {
    if (!f_.labels)
      return 0;
    int count[256] = {};
    int best = -1;
    for (int b = 0; b < 8; ++b) {
      if (!(cornerMask >> b & 1))
        continue;
      const std::uint8_t l = f_.labels[f_.index(x + (b & 1), y + (b >> 1 & 1), z + (b >> 2 & 1))];
      if (l == 255)
        continue;
      ++count[l];
      if (best < 0 || count[l] > count[best] || (count[l] == count[best] && l < best))
        best = l;
    }
    if (best < 0 || std::size_t(best) >= m_.materials.size())
      return 0;
    return std::uint8_t(best);
  }

  void sewToRecord(const mc::CubeTemplate& t, const mc::Polygon& p, const FaceRecord& rec,
                   const std::array<gm::VertexAttr, mc::kRefCount>& verts) {
    const gm::VertexAttr first = verts[p.refs[0]];
    for (int qi = 0; qi < rec.count; ++qi) {
      const FacePolygon& q = rec.polygons[qi];
      int m = -1;
      for (int j = 0; j < q.count; ++j)
        if (q.vertices[j] == first)
          m = j;
      if (m < 0)
        continue;
      if (q.count != p.count)
        throw std::logic_error("mesher: face polygons of neighbouring cubes differ");
      // The neighbour walks the shared polygon the other way round: our edge (k, k+1) is its
      // edge (j-1, j) where j holds our vertex k.
      for (int k = 0; k < p.count; ++k) {
        const gm::VertexAttr vk = verts[p.refs[k]];
        int j = -1;
        for (int i = 0; i < q.count; ++i)
          if (q.vertices[i] == vk)
            j = i;
        const int jm = (j + q.count - 1) % q.count;
        if (j < 0 || q.vertices[jm] != verts[p.refs[(k + 1) % p.count]])
          throw std::logic_error("mesher: face polygons of neighbouring cubes do not match");
        const gm::Dart mine0 = dart(p.firstDart + 2 * k), mine1 = dart(p.firstDart + 2 * k + 1);
        lcc_.basic_link_alpha<3>(mine0, q.darts[2 * jm + 1]);
        lcc_.basic_link_alpha<3>(mine1, q.darts[2 * jm]);
      }
      return;
    }
    throw std::logic_error("mesher: no matching face polygon in the neighbouring cube");
  }

  gm::Dart dart(int i) const { return darts_[i]; }

  void buildCube(int x, int y, int z) {
    const std::size_t cx = nx_ - 1, cy = ny_ - 1;
    const std::size_t cubeIndex = x + cx * (y + cy * z);
    const std::uint8_t mask = masks_[cubeIndex];
    FaceRecord& yRec = yFaces_[x];
    FaceRecord& zRec = zFaces_[x + cx * y];
    if (mask == 0) {
      xFace_.count = 0;
      yRec.count = 0;
      zRec.count = 0;
      return;
    }
    const mc::CubeTemplate& t = mc::cubeTemplate(mask, joinedFaces(x, y, z, mask));

    std::array<gm::VertexAttr, mc::kRefCount> verts{};
    for (const mc::Polygon& p : t.polygons)
      for (int k = 0; k < p.count; ++k)
        if (p.refs[k] < mc::kCapCentreRef && verts[p.refs[k]] == gm::VertexAttr{})
          verts[p.refs[k]] = vertexFor(x, y, z, p.refs[k]);
    for (std::size_t i = 0; i < t.capCentres.size(); ++i) {
      Eigen::Vector3d c = Eigen::Vector3d::Zero();
      for (std::uint8_t r : t.capCentres[i])
        c += m_.rest[verts[r]->info()];
      verts[mc::kCapCentreRef + i] = newVertex(c / double(t.capCentres[i].size()));
    }

    darts_.resize(t.dartCount);
    for (int i = 0; i < t.dartCount; ++i) {
      darts_[i] = lcc_.create_dart();
      lcc_.set_dart_attribute<0>(darts_[i], verts[t.dartRef[i]]);
      if (i % 2 == 0)
        lcc_.mark(darts_[i], m_.forwardMark);
    }
    for (const mc::Polygon& p : t.polygons)
      if (p.count > 3)
        lcc_.mark(dart(p.firstDart + 2 * p.apex), m_.apexMark);
    for (const mc::Polygon& p : t.polygons)
      for (int k = 0; k < p.count; ++k) {
        lcc_.basic_link_alpha<0>(dart(p.firstDart + 2 * k), dart(p.firstDart + 2 * k + 1));
        lcc_.basic_link_alpha<1>(dart(p.firstDart + 2 * k + 1),
                                 dart(p.firstDart + 2 * ((k + 1) % p.count)));
      }
    for (int i = 0; i < t.dartCount; ++i)
      if (i < t.alpha2[i])
        lcc_.basic_link_alpha<2>(dart(i), dart(t.alpha2[i]));

    // Sew to the cubes already built at -x, -y, -z.
    for (const mc::Polygon& p : t.polygons) {
      if (p.face < 0 || (p.face & 1))
        continue;
      const int axis = p.face >> 1;
      if (axis == 0 && x > 0)
        sewToRecord(t, p, xFace_, verts);
      else if (axis == 1 && y > 0)
        sewToRecord(t, p, yRec, verts);
      else if (axis == 2 && z > 0)
        sewToRecord(t, p, zRec, verts);
    }
    // Keep the +x, +y, +z faces for the cubes built next.
    xFace_.count = yRec.count = zRec.count = 0;
    for (const mc::Polygon& p : t.polygons) {
      if (p.face < 0 || !(p.face & 1))
        continue;
      const int axis = p.face >> 1;
      FaceRecord& rec = axis == 0 ? xFace_ : axis == 1 ? yRec : zRec;
      FacePolygon& fp = rec.polygons[rec.count++];
      fp.count = p.count;
      for (int k = 0; k < p.count; ++k) {
        fp.vertices[k] = verts[p.refs[k]];
        fp.darts[2 * k] = dart(p.firstDart + 2 * k);
        fp.darts[2 * k + 1] = dart(p.firstDart + 2 * k + 1);
      }
    }

    for (const mc::Cell& c : t.cells)
      embedCell(t, c, x, y, z, verts);
  }

  /// Volume attribute, edge attributes, mass and stiffness of one new cell.
  void embedCell(const mc::CubeTemplate& t, const mc::Cell& c, int x, int y, int z,
                 const std::array<gm::VertexAttr, mc::kRefCount>& verts) {
    const std::uint32_t cellId = std::uint32_t(m_.cellVolume.size());
    gm::VolumeAttr va = lcc_.create_attribute<3>();
    va->info() = cellId;
    for (int i = c.firstDart; i < c.firstDart + c.dartCount; ++i)
      lcc_.set_dart_attribute<3>(dart(i), va);

    // Volume by the divergence theorem over fan triangles of the outward polygons.
    double volume = 0;
    for (int pi = c.firstPolygon; pi < c.firstPolygon + c.polygonCount; ++pi) {
      const mc::Polygon& p = t.polygons[pi];
      const Eigen::Vector3d& a = m_.rest[verts[p.refs[0]]->info()];
      for (int k = 1; k + 1 < p.count; ++k) {
        const Eigen::Vector3d& b = m_.rest[verts[p.refs[k]]->info()];
        const Eigen::Vector3d& d = m_.rest[verts[p.refs[k + 1]]->info()];
        volume += a.dot(b.cross(d));
      }
    }
    volume *= volumeSign_ / 6.0;
    const std::uint8_t tissue = tissueOf(x, y, z, c.cornerMask);
    const Material& mat = m_.materials[tissue];
    m_.cellVolume.push_back(volume);
    m_.cellTissue.push_back(tissue);
    m_.cellAttr.push_back(va);
    m_.cellAlive.push_back(1);

    // Lumped mass: the cell's mass shared equally by its distinct vertices.
    std::array<bool, mc::kRefCount> seen{};
    int vertexCount = 0;
    for (int i = c.firstDart; i < c.firstDart + c.dartCount; ++i)
      if (!seen[t.dartRef[i]]) {
        seen[t.dartRef[i]] = true;
        ++vertexCount;
      }
    const double share = mat.density * volume / vertexCount;
    for (int r = 0; r < mc::kRefCount; ++r)
      if (seen[r])
        m_.mass[verts[r]->info()] += share;

    // Edges: each edge of the cell has four darts here (two faces, two ends). An edge that
    // an earlier cube already holds is reached through alpha3; otherwise it is new. An
    // interior lattice edge of full cubes sums to the material's edge stiffness.
    const double k = mat.edgeStiffness * (volume / cubeVolume_) / 4.0;
    for (int i = c.firstDart; i < c.firstDart + c.dartCount; ++i) {
      const gm::Dart d = dart(i);
      if (lcc_.attribute<1>(d) != gm::EdgeAttr{})
        continue;
      const gm::Dart ring[4] = {d, lcc_.alpha<0>(d), lcc_.alpha<2>(d), lcc_.alpha<2, 0>(d)};
      gm::EdgeAttr ea{};
      for (const gm::Dart r : ring)
        if (!lcc_.is_free<3>(r) && lcc_.attribute<1>(lcc_.alpha<3>(r)) != gm::EdgeAttr{}) {
          ea = lcc_.attribute<1>(lcc_.alpha<3>(r));
          break;
        }
      if (ea == gm::EdgeAttr{}) {
        ea = lcc_.create_attribute<1>();
        ea->info() = std::uint32_t(m_.edgeStiffness.size());
        m_.edgeStiffness.push_back(0.0);
        m_.edgeAttr.push_back(ea);
        m_.edgeAlive.push_back(1);
      }
      for (const gm::Dart r : ring)
        lcc_.set_dart_attribute<1>(r, ea);
      m_.edgeStiffness[ea->info()] += k;
    }
  }

  const LatticeFieldView& f_;
  const MeshOptions& opt_;
  TissueMap::Impl& m_;
  gm::LCC& lcc_;
  Affine toWorld_;
  int nx_ = 0, ny_ = 0, nz_ = 0;
  std::size_t planeSize_ = 0;
  double cubeVolume_ = 1, volumeSign_ = 1;
  std::vector<std::uint8_t> masks_;
  std::vector<gm::VertexAttr>* low_ = nullptr;
  std::vector<gm::VertexAttr>* high_ = nullptr;
  FaceRecord xFace_;
  std::vector<FaceRecord> yFaces_, zFaces_;
  std::vector<gm::Dart> darts_;
};

/// Walks the counter-clockwise vertex cycle of the face of forward dart @p d.
template <class F>
void forEachFaceDart(const gm::LCC& lcc, gm::LCC::Dart_const_handle d, F&& f) {
  auto cur = d;
  do {
    f(cur);
    cur = lcc.alpha<0, 1>(cur);
  } while (cur != d);
}

} // namespace

double SurfaceMesh::area() const {
  double a = 0;
  for (const auto& t : triangles)
    a += 0.5 * (positions[t[1]] - positions[t[0]]).cross(positions[t[2]] - positions[t[0]]).norm();
  return a;
}

double SurfaceMesh::enclosedVolume() const {
  double v = 0;
  for (const auto& t : triangles)
    v += positions[t[0]].dot(positions[t[1]].cross(positions[t[2]]));
  return v / 6.0;
}

TissueMap::TissueMap() : impl_(std::make_unique<Impl>()) {}
TissueMap::~TissueMap() = default;
TissueMap::TissueMap(TissueMap&&) noexcept = default;
TissueMap& TissueMap::operator=(TissueMap&&) noexcept = default;

TissueMap TissueMap::fromLattice(const LatticeFieldView& field, const MeshOptions& options,
                                 MeshTimings* timings) {
  for (int a = 0; a < 3; ++a)
    if (field.dims[a] < 2)
      throw InputError("mesh: the field has " + std::to_string(field.dims[0]) + "x" +
                       std::to_string(field.dims[1]) + "x" + std::to_string(field.dims[2]) +
                       " samples; at least 2 along each axis are needed (enlarge the region "
                       "of interest or use a finer spacing)");
  if (!field.values)
    throw InputError("mesh: the field has no values");
  Eigen::Matrix3d lin;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c)
      lin(r, c) = field.indexToWorld[r * 4 + c];
  if (!std::isfinite(lin.determinant()) || std::abs(lin.determinant()) < 1e-12)
    throw InputError("mesh: the lattice's index-to-world matrix is singular");

  TissueMap map;
  Impl& m = *map.impl_;
  m.materials = options.materials.empty() ? std::vector<Material>{Material{}} : options.materials;
  m.cellSize = (lin.col(0).norm() + lin.col(1).norm() + lin.col(2).norm()) / 3.0;
  m.mirrored = lin.determinant() < 0;
  Mesher mesher(field, options, m);
  mesher.run(timings);
  m.rebuildBodyTopology();
  if (m.cellVolume.empty())
    throw InputError("mesh: no cell is inside the iso-surface (no sample above the iso value " +
                     std::to_string(options.iso) + "); lower the iso value or check the region "
                     "of interest");
  return map;
}

MapCounts TissueMap::counts() const {
  const Impl& m = *impl_;
  MapCounts c;
  c.darts = m.lcc.number_of_darts();
  c.vertices = std::size_t(std::count(m.particleAlive.begin(), m.particleAlive.end(), 1));
  c.edges = std::size_t(std::count(m.edgeAlive.begin(), m.edgeAlive.end(), 1));
  c.cells = std::size_t(std::count(m.cellAlive.begin(), m.cellAlive.end(), 1));
  // Faces as polygons: each side of a face is one forward cycle; a sewn face has two sides.
  std::size_t faceSides = 0, boundaryFaces = 0;
  auto mark = m.lcc.get_new_mark();
  for (auto d = m.lcc.darts().begin(); d != m.lcc.darts().end(); ++d) {
    if (!m.lcc.is_marked(d, m.forwardMark) || m.lcc.is_marked(d, mark))
      continue;
    forEachFaceDart(m.lcc, d, [&](gm::LCC::Dart_const_handle e) { m.lcc.mark(e, mark); });
    ++faceSides;
    if (m.lcc.is_free<3>(d))
      ++boundaryFaces;
  }
  m.lcc.unmark_all(mark);
  m.lcc.free_mark(mark);
  c.boundaryFaces = boundaryFaces;
  c.faces = (faceSides + boundaryFaces) / 2;
  return c;
}

bool TissueMap::cgalValid() const { return impl_->lcc.is_valid(); }

std::size_t TissueMap::particleCount() const { return impl_->rest.size(); }
std::size_t TissueMap::cellCount() const { return impl_->cellVolume.size(); }
const std::vector<Material>& TissueMap::materials() const { return impl_->materials; }
const std::vector<std::uint8_t>& TissueMap::cellTissues() const { return impl_->cellTissue; }
const std::vector<double>& TissueMap::cellVolumes() const { return impl_->cellVolume; }

double TissueMap::totalMass() const {
  double s = 0;
  for (double v : impl_->mass)
    s += v;
  return s;
}

double TissueMap::totalCellVolume() const {
  double s = 0;
  for (double v : impl_->cellVolume)
    s += v;
  return s;
}

double TissueMap::totalEdgeStiffness() const {
  double s = 0;
  for (double v : impl_->edgeStiffness)
    s += v;
  return s;
}

namespace {

/// Triangulates the boundary face of forward dart @p d (marking its darts with @p mark):
/// emit(particles, tag) once per triangle, counter-clockwise seen from outside.
template <class Emit>
void triangulateBoundaryFace(const TissueMap::Impl& m, gm::LCC::Dart_const_handle d,
                             gm::LCC::size_type mark, std::vector<std::uint32_t>& poly, Emit&& emit) {
  poly.clear();
  // The fan starts at the marked apex, else at the lowest particle id, so the triangles do
  // not depend on the dart a walk starts from.
  std::size_t apex = 0;
  bool marked = false;
  forEachFaceDart(m.lcc, d, [&](gm::LCC::Dart_const_handle e) {
    m.lcc.mark(e, mark);
    const std::uint32_t p = m.lcc.attribute<0>(e)->info();
    if (m.lcc.is_marked(e, m.apexMark)) {
      apex = poly.size();
      marked = true;
    } else if (!marked && !poly.empty() && p < poly[apex]) {
      apex = poly.size();
    }
    poly.push_back(p);
  });
  std::rotate(poly.begin(), poly.begin() + std::ptrdiff_t(apex), poly.end());
  const std::uint8_t tag = std::uint8_t(!m.lcc.is_marked(d, m.cutMark) ? FaceTag::Surface
                                        : m.lcc.is_marked(d, m.backMark) ? FaceTag::CutWallBack
                                                                         : FaceTag::CutWall);
  // The darts' order is outward in lattice index space; a mirroring matrix reverses it.
  for (std::size_t k = 1; k + 1 < poly.size(); ++k)
    emit(m.mirrored ? std::array<std::uint32_t, 3>{poly[0], poly[k + 1], poly[k]}
                    : std::array<std::uint32_t, 3>{poly[0], poly[k], poly[k + 1]},
         tag);
}

bool startsBoundaryFace(const TissueMap::Impl& m, gm::LCC::Dart_const_handle d, gm::LCC::size_type mark) {
  return m.lcc.is_free<3>(d) && m.lcc.is_marked(d, m.forwardMark) && !m.lcc.is_marked(d, mark);
}

} // namespace

SurfaceMesh TissueMap::boundary() const {
  const Impl& m = *impl_;
  SurfaceMesh out;
  std::vector<std::int64_t> compact(m.rest.size(), -1);
  auto vertexIndex = [&](std::uint32_t particle) {
    if (compact[particle] < 0) {
      compact[particle] = std::int64_t(out.positions.size());
      out.positions.push_back(m.rest[particle]);
      out.vertexParticle.push_back(particle);
    }
    return std::uint32_t(compact[particle]);
  };
  auto mark = m.lcc.get_new_mark();
  std::vector<std::uint32_t> poly;
  for (auto d = m.lcc.darts().begin(); d != m.lcc.darts().end(); ++d) {
    if (!startsBoundaryFace(m, d, mark))
      continue;
    const std::uint8_t tissue = m.cellTissue[m.lcc.attribute<3>(d)->info()];
    triangulateBoundaryFace(m, d, mark, poly, [&](const std::array<std::uint32_t, 3>& t, std::uint8_t tag) {
      out.triangles.push_back({vertexIndex(t[0]), vertexIndex(t[1]), vertexIndex(t[2])});
      out.triangleTissue.push_back(tissue);
      out.triangleTag.push_back(tag);
    });
  }
  m.lcc.unmark_all(mark);
  m.lcc.free_mark(mark);
  return out;
}

std::vector<BoundaryTriangle> TissueMap::boundaryTriangles(const std::vector<std::uint32_t>& cells) const {
  const Impl& m = *impl_;
  std::vector<BoundaryTriangle> out;
  auto mark = m.lcc.get_new_mark();
  std::vector<std::uint32_t> poly;
  std::vector<gm::LCC::Dart_const_handle> marked;
  for (std::uint32_t c : cells) {
    if (c >= m.cellAlive.size() || !m.cellAlive[c])
      continue;
    for (auto d = m.lcc.darts_of_orbit<0, 1, 2>(m.cellAttr[c]->dart()).begin(); d.cont(); ++d) {
      if (!startsBoundaryFace(m, d, mark))
        continue;
      triangulateBoundaryFace(m, d, mark, poly, [&](const std::array<std::uint32_t, 3>& t, std::uint8_t tag) {
        out.push_back({t, c, tag});
      });
      forEachFaceDart(m.lcc, d, [&](gm::LCC::Dart_const_handle e) { marked.push_back(e); });
    }
  }
  for (auto d : marked)
    m.lcc.unmark(d, mark);
  m.lcc.free_mark(mark);
  return out;
}

const BodyDef& TissueMap::body() const { return impl_->body; }

namespace {

/// Whether @p s is a closed manifold: every directed edge once and its reverse once, and
/// every vertex's triangles one fan. Problems go to @p problem.
bool manifoldBoundary(const SurfaceMesh& s, const std::function<void(const std::string&)>& problem) {
  bool ok = true;
  std::unordered_map<std::uint64_t, std::uint32_t> directed;
  directed.reserve(s.triangles.size() * 3);
  auto key = [](std::uint32_t a, std::uint32_t b) { return (std::uint64_t(a) << 32) | b; };
  for (std::uint32_t t = 0; t < s.triangles.size(); ++t)
    for (int k = 0; k < 3; ++k)
      if (!directed.emplace(key(s.triangles[t][k], s.triangles[t][(k + 1) % 3]), t).second) {
        ok = false;
        problem("boundary edge used twice in the same direction");
      }
  for (const auto& [k, t] : directed)
    if (!directed.count((k << 32) | (k >> 32))) {
      ok = false;
      problem("boundary edge with one triangle only (open surface)");
      break;
    }
  if (ok) {
    // Around vertex a, triangle (a, b, c) leads from b to c; a single cycle means one fan.
    std::vector<std::vector<std::pair<std::uint32_t, std::uint32_t>>> fan(s.positions.size());
    for (const auto& t : s.triangles)
      for (int k = 0; k < 3; ++k)
        fan[t[k]].push_back({t[(k + 1) % 3], t[(k + 2) % 3]});
    for (std::size_t a = 0; a < fan.size() && ok; ++a) {
      auto& f = fan[a];
      std::sort(f.begin(), f.end());
      std::uint32_t cur = f.front().first;
      std::size_t steps = 0;
      do {
        auto it = std::lower_bound(f.begin(), f.end(), std::make_pair(cur, 0u));
        if (it == f.end() || it->first != cur) {
          ok = false;
          break;
        }
        cur = it->second;
        ++steps;
      } while (cur != f.front().first && steps <= f.size());
      if (steps != f.size()) {
        ok = false;
        problem("boundary vertex " + std::to_string(s.vertexParticle[a]) +
                " is not manifold (its triangles form more than one fan)");
      }
    }
  }

  return ok;
}

} // namespace

MapValidation TissueMap::validate() const {
  const Impl& m = *impl_;
  MapValidation v;
  auto problem = [&](const std::string& s) {
    if (v.problems.size() < 20)
      v.problems.push_back(s);
  };
  v.cgalValid = m.lcc.is_valid();
  if (!v.cgalValid)
    problem("CGAL is_valid() failed");

  v.closed = true;
  for (auto d = m.lcc.darts().begin(); d != m.lcc.darts().end(); ++d)
    if (m.lcc.is_free<0>(d) || m.lcc.is_free<1>(d) || m.lcc.is_free<2>(d)) {
      v.closed = false;
      problem("a dart is 0-, 1- or 2-free: a cell is not closed");
      break;
    }

  const std::size_t vertexOrbits = m.lcc.one_dart_per_cell<0>().size();
  const std::size_t edgeOrbits = m.lcc.one_dart_per_cell<1>().size();
  const std::size_t cellOrbits = m.lcc.one_dart_per_cell<3>().size();
  auto alive = [](const std::vector<std::uint8_t>& a) {
    return std::size_t(std::count(a.begin(), a.end(), std::uint8_t(1)));
  };
  const std::size_t liveParticles = alive(m.particleAlive), liveEdges = alive(m.edgeAlive),
                    liveCells = alive(m.cellAlive);
  v.orbitCountsMatch = vertexOrbits == liveParticles && edgeOrbits == liveEdges &&
                       cellOrbits == liveCells && m.lcc.attributes<0>().size() == liveParticles &&
                       m.lcc.attributes<1>().size() == liveEdges &&
                       m.lcc.attributes<3>().size() == liveCells;
  if (!v.orbitCountsMatch) {
    std::ostringstream s;
    s << "orbit counts: vertices " << vertexOrbits << " vs " << liveParticles << ", edges "
      << edgeOrbits << " vs " << liveEdges << ", cells " << cellOrbits << " vs " << liveCells;
    problem(s.str());
  }

  // The body's arrays, kept up to date in place by every edit, must say what the darts say.
  v.bodyMatches = m.body.particleCount() == m.particleAlive.size() &&
                  m.body.masses.size() == m.particleAlive.size() &&
                  m.body.cellCount() == m.cellAlive.size() &&
                  m.body.edges.size() == m.edgeAlive.size() &&
                  m.body.edgeStiffness.size() == m.edgeAlive.size();
  if (v.bodyMatches) {
    const auto lists = m.cellParticleLists();
    for (std::uint32_t c = 0; c < lists.size() && v.bodyMatches; ++c)
      if (!std::equal(lists[c].begin(), lists[c].end(), m.cellBegin(c), m.cellEnd(c))) {
        v.bodyMatches = false;
        problem("body: the particle list of cell " + std::to_string(c) + " differs from its darts");
      }
    const auto ends = m.edgeEnds();
    for (std::size_t e = 0; e < ends.size() && v.bodyMatches; ++e)
      if (ends[e] != m.body.edges[e]) {
        v.bodyMatches = false;
        problem("body: the ends of edge " + std::to_string(e) + " differ from its darts");
      }
  } else {
    problem("body: array sizes differ from the map's particle, cell or edge counts");
  }

  v.positiveVolumes = true;
  double expectedMass = 0, cellsVolume = 0;
  for (std::size_t c = 0; c < m.cellVolume.size(); ++c) {
    if (!m.cellAlive[c])
      continue;
    if (!(m.cellVolume[c] > 0)) {
      v.positiveVolumes = false;
      problem("cell " + std::to_string(c) + " has volume " + std::to_string(m.cellVolume[c]));
    }
    expectedMass += m.materials[m.cellTissue[c]].density * m.cellVolume[c];
    cellsVolume += m.cellVolume[c];
  }
  v.massRelativeError = expectedMass > 0 ? std::abs(totalMass() - expectedMass) / expectedMass : 0;


  const SurfaceMesh s = boundary();
  v.manifold = manifoldBoundary(s, problem);
  // Orientation: wound outward, the boundary encloses the cells' total volume. Within 0.1 %:
  // a cut face that is not flat is a fan from its apex here but a fan from its centroid in
  // the cell volumes (measured differences up to 2.4e-5 on oblique cuts); inward winding
  // gives the opposite sign.
  const double enclosed = s.enclosedVolume();
  v.outward = enclosed > 0 && std::abs(enclosed - cellsVolume) <= 1e-3 * cellsVolume;
  if (!v.outward)
    problem("the boundary encloses " + std::to_string(enclosed) + " mm^3 but the cells hold " +
            std::to_string(cellsVolume) + " mm^3 (wound inward, or not closed around the cells)");

  std::vector<std::uint32_t> order(s.positions.size());
  for (std::uint32_t i = 0; i < order.size(); ++i)
    order[i] = i;
  auto less = [&](std::uint32_t a, std::uint32_t b) {
    const auto &p = s.positions[a], &q = s.positions[b];
    return std::tie(p.x(), p.y(), p.z()) < std::tie(q.x(), q.y(), q.z());
  };
  std::sort(order.begin(), order.end(), less);
  v.noDuplicateVertices = true;
  for (std::size_t i = 1; i < order.size(); ++i)
    if ((s.positions[order[i]] - s.positions[order[i - 1]]).norm() < 1e-9 * m.cellSize) {
      v.noDuplicateVertices = false;
      problem("two boundary vertices at the same position");
      break;
    }
  return v;
}

} // namespace incise::engine
