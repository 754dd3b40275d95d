#include "incise/engine/mesh_io.h"

#include <cstring>
#include <filesystem>
#include <ostream>

#include "incise/base/atomic_file.h"
#include "incise/base/base64.h"
#include "incise/base/error.h"

namespace incise::engine {
namespace {

/// One VTK DataArray in inline binary form: a UInt64 byte count, then the data, base64.
template <class T>
void dataArray(std::ostream& out, const char* type, const std::string& name, int components,
               const std::vector<T>& values) {
  std::vector<std::uint8_t> block(8 + values.size() * sizeof(T));
  const std::uint64_t bytes = values.size() * sizeof(T);
  std::memcpy(block.data(), &bytes, 8);
  if (!values.empty())
    std::memcpy(block.data() + 8, values.data(), bytes);
  out << "        <DataArray type=\"" << type << "\" Name=\"" << name
      << "\" NumberOfComponents=\"" << components << "\" format=\"binary\">\n          "
      << base64(block.data(), block.size()) << "\n        </DataArray>\n";
}

void writeVtp(std::ostream& out, const SurfaceMesh& m, const std::vector<PointScalars>& scalars) {
  std::vector<float> points;
  points.reserve(m.positions.size() * 3);
  for (const auto& p : m.positions)
    for (int k = 0; k < 3; ++k)
      points.push_back(float(p[k]));
  std::vector<std::int64_t> connectivity, offsets;
  for (std::size_t t = 0; t < m.triangles.size(); ++t) {
    for (int k = 0; k < 3; ++k)
      connectivity.push_back(m.triangles[t][k]);
    offsets.push_back(std::int64_t(3 * (t + 1)));
  }
  std::vector<std::int32_t> tissue(m.triangleTissue.begin(), m.triangleTissue.end());
  std::vector<std::int32_t> tag(m.triangleTag.begin(), m.triangleTag.end());
  std::vector<std::int64_t> particle(m.vertexParticle.begin(), m.vertexParticle.end());
  out << "<?xml version=\"1.0\"?>\n"
         "<VTKFile type=\"PolyData\" version=\"1.0\" byte_order=\"LittleEndian\" "
         "header_type=\"UInt64\">\n  <PolyData>\n"
      << "    <Piece NumberOfPoints=\"" << m.positions.size() << "\" NumberOfVerts=\"0\" "
      << "NumberOfLines=\"0\" NumberOfStrips=\"0\" NumberOfPolys=\"" << m.triangles.size()
      << "\">\n      <PointData>\n";
  dataArray(out, "Int64", "particle", 1, particle);
  for (const auto& s : scalars) {
    if (s.values.size() != m.positions.size())
      throw std::logic_error("writeSurfaceMesh: point array " + s.name + " has the wrong size");
    dataArray(out, "Float32", s.name, 1, s.values);
  }
  out << "      </PointData>\n      <CellData>\n";
  dataArray(out, "Int32", "tissue", 1, tissue);
  dataArray(out, "Int32", "face_tag", 1, tag);
  out << "      </CellData>\n      <Points>\n";
  dataArray(out, "Float32", "Points", 3, points);
  out << "      </Points>\n      <Polys>\n";
  dataArray(out, "Int64", "connectivity", 1, connectivity);
  dataArray(out, "Int64", "offsets", 1, offsets);
  out << "      </Polys>\n    </Piece>\n  </PolyData>\n</VTKFile>\n";
}

void writePly(std::ostream& out, const SurfaceMesh& m) {
  out << "ply\nformat binary_little_endian 1.0\ncomment incise boundary mesh, mm\n"
      << "element vertex " << m.positions.size()
      << "\nproperty float x\nproperty float y\nproperty float z\n"
      << "element face " << m.triangles.size()
      << "\nproperty list uchar int vertex_indices\nproperty uchar tissue\nproperty uchar "
         "face_tag\nend_header\n";
  for (const auto& p : m.positions) {
    const float v[3] = {float(p.x()), float(p.y()), float(p.z())};
    out.write(reinterpret_cast<const char*>(v), sizeof v);
  }
  for (std::size_t t = 0; t < m.triangles.size(); ++t) {
    const std::uint8_t n = 3;
    out.write(reinterpret_cast<const char*>(&n), 1);
    const std::int32_t idx[3] = {std::int32_t(m.triangles[t][0]), std::int32_t(m.triangles[t][1]),
                                 std::int32_t(m.triangles[t][2])};
    out.write(reinterpret_cast<const char*>(idx), sizeof idx);
    out.write(reinterpret_cast<const char*>(&m.triangleTissue[t]), 1);
    out.write(reinterpret_cast<const char*>(&m.triangleTag[t]), 1);
  }
}

void writeObj(std::ostream& out, const SurfaceMesh& m) {
  out << "# incise boundary mesh, mm\n";
  out.precision(9);
  for (const auto& p : m.positions)
    out << "v " << p.x() << ' ' << p.y() << ' ' << p.z() << '\n';
  for (const auto& t : m.triangles)
    out << "f " << t[0] + 1 << ' ' << t[1] + 1 << ' ' << t[2] + 1 << '\n';
}

} // namespace

void writeSurfaceMesh(const SurfaceMesh& mesh, const std::string& path,
                      const std::vector<PointScalars>& scalars) {
  const std::string ext = std::filesystem::path(path).extension().string();
  if (ext == ".vtp")
    writeFileAtomically(path, [&](std::ostream& o) { writeVtp(o, mesh, scalars); });
  else if (ext == ".ply")
    writeFileAtomically(path, [&](std::ostream& o) { writePly(o, mesh); }, true);
  else if (ext == ".obj")
    writeFileAtomically(path, [&](std::ostream& o) { writeObj(o, mesh); });
  else
    throw InputError(path + ": unknown mesh format '" + ext +
                     "'; use a .vtp, .ply or .obj file name");
}

} // namespace incise::engine
