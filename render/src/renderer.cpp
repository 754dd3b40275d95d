// The GL renderer: one program for lit triangle meshes, one for flat-coloured screen-space
// geometry (thick polylines, the colour bar). Meshes are split at creases and colour changes
// on the CPU, so colour is a vertex attribute and the shaders stay GLSL 3.30 / ES 3.00.
#include <algorithm>
#include <cmath>
#include <cstring>
#include <stdexcept>

#include "gl_context.h"
#include "incise/base/error.h"
#include "incise/render/camera_check.h"
#include "incise/render/normals.h"
#include "incise/render/renderer.h"

namespace incise::render {
namespace {

using detail::Gl;

// Attribute locations shared by both programs' setup code.
enum : GLuint { kPos = 0, kNormal = 1, kColor = 2, kScalar = 3 };

const char* const kMeshVs = R"(
in vec3 aPos;
in vec3 aNormal;
in vec3 aColor;
in float aScalar;
uniform mat4 uViewProj;
out vec3 vPos;
out vec3 vNormal;
out vec3 vColor;
out float vScalar;
void main() {
  vPos = aPos;
  vNormal = aNormal;
  vColor = aColor;
  vScalar = aScalar;
  gl_Position = uViewProj * vec4(aPos, 1.0);
}
)";

// Keep heatColor() below in step with heatColorCpu().
const char* const kMeshFs = R"(
in vec3 vPos;
in vec3 vNormal;
in vec3 vColor;
in float vScalar;
uniform vec3 uEye;
uniform vec3 uLightDir;
uniform int uHeat;
uniform vec2 uHeatRange;
out vec4 fragColor;
const vec3 kStops[5] = vec3[5](vec3(0.05, 0.20, 0.85), vec3(0.00, 0.75, 0.90),
                               vec3(0.25, 0.85, 0.25), vec3(1.00, 0.85, 0.00),
                               vec3(0.90, 0.10, 0.05));
vec3 heatColor(float t) {
  float s = clamp(t, 0.0, 1.0) * 4.0;
  int i = int(min(floor(s), 3.0));
  return mix(kStops[i], kStops[i + 1], s - float(i));
}
void main() {
  float len = length(vNormal);
  vec3 n = len > 0.0 ? vNormal / len : vec3(0.0, 0.0, 1.0);
  // Two-sided: cut walls and open surfaces are seen from either side.
  if (!gl_FrontFacing) n = -n;
  vec3 v = normalize(uEye - vPos);
  float diffuse = max(dot(n, uLightDir), 0.0);
  vec3 h = normalize(uLightDir + v);
  float specular = diffuse > 0.0 ? 0.2 * pow(max(dot(n, h), 0.0), 40.0) : 0.0;
  vec3 base = uHeat == 1
      ? heatColor((vScalar - uHeatRange.x) / (uHeatRange.y - uHeatRange.x)) : vColor;
  fragColor = vec4(min(base * (0.25 + 0.75 * diffuse) + vec3(specular), vec3(1.0)), 1.0);
}
)";

const char* const kFlatVs = R"(
in vec4 aPos;
in vec3 aColor;
out vec3 vColor;
void main() {
  vColor = aColor;
  gl_Position = aPos;
}
)";

const char* const kFlatFs = R"(
in vec3 vColor;
out vec4 fragColor;
void main() { fragColor = vec4(vColor, 1.0); }
)";

std::array<float, 3> heatColorCpu(float t) {
  static const float stops[5][3] = {{0.05f, 0.20f, 0.85f},
                                    {0.00f, 0.75f, 0.90f},
                                    {0.25f, 0.85f, 0.25f},
                                    {1.00f, 0.85f, 0.00f},
                                    {0.90f, 0.10f, 0.05f}};
  const float s = std::clamp(t, 0.f, 1.f) * 4.f;
  const int i = std::min(int(std::floor(s)), 3);
  const float f = s - float(i);
  return {stops[i][0] + f * (stops[i + 1][0] - stops[i][0]),
          stops[i][1] + f * (stops[i + 1][1] - stops[i][1]),
          stops[i][2] + f * (stops[i + 1][2] - stops[i][2])};
}

// The palette used until setPalette: skin, cut wall, blade steel, handle.
const std::vector<std::array<float, 3>> kDefaultPalette = {
    {0.93f, 0.76f, 0.66f}, {0.78f, 0.22f, 0.22f}, {0.78f, 0.80f, 0.84f}, {0.14f, 0.15f, 0.18f}};

void checkMesh(const MeshView& m, const char* what) {
  if ((m.vertexCount > 0 && !m.positions) || (m.triangleCount > 0 && !m.triangles))
    throw std::invalid_argument(std::string(what) + ": positions or triangles pointer is null");
  if (m.vertexCount >= 0xffffffffu)
    throw std::invalid_argument(std::string(what) + ": too many vertices for 32-bit indices");
  for (std::size_t i = 0; i < 3 * m.triangleCount; ++i)
    if (m.triangles[i] >= m.vertexCount)
      throw std::invalid_argument(std::string(what) + ": triangle " + std::to_string(i / 3) +
                                  " uses vertex " + std::to_string(m.triangles[i]) + " of " +
                                  std::to_string(m.vertexCount));
}

GLuint compile(const Gl& gl, GLenum type, const std::string& source) {
  GLuint shader = gl.glCreateShader(type);
  const char* text = source.c_str();
  gl.glShaderSource(shader, 1, &text, nullptr);
  gl.glCompileShader(shader);
  GLint ok = 0;
  gl.glGetShaderiv(shader, GL_COMPILE_STATUS, &ok);
  if (!ok) {
    char log[2048] = {0};
    gl.glGetShaderInfoLog(shader, sizeof log, nullptr, log);
    gl.glDeleteShader(shader);
    throw std::runtime_error(std::string("GL shader compilation failed: ") + log);
  }
  return shader;
}

GLuint link(const Gl& gl, const std::string& prefix, const char* vs, const char* fs,
            const std::vector<std::pair<GLuint, const char*>>& attributes) {
  const GLuint v = compile(gl, GL_VERTEX_SHADER, prefix + vs);
  const GLuint f = compile(gl, GL_FRAGMENT_SHADER, prefix + fs);
  const GLuint program = gl.glCreateProgram();
  gl.glAttachShader(program, v);
  gl.glAttachShader(program, f);
  for (const auto& [location, name] : attributes)
    gl.glBindAttribLocation(program, location, name);
  gl.glLinkProgram(program);
  gl.glDeleteShader(v);
  gl.glDeleteShader(f);
  GLint ok = 0;
  gl.glGetProgramiv(program, GL_LINK_STATUS, &ok);
  if (!ok) {
    char log[2048] = {0};
    gl.glGetProgramInfoLog(program, sizeof log, nullptr, log);
    gl.glDeleteProgram(program);
    throw std::runtime_error(std::string("GL program link failed: ") + log);
  }
  return program;
}

// Appends the two triangles of one thick segment, in clip space, to out (7 floats a vertex:
// clip xyzw, rgb).
void appendSegment(const std::array<float, 16>& m, const float* a, const float* b,
                   const std::array<float, 3>& eye, const Polyline& line, int width, int height,
                   std::vector<float>& out) {
  float c[2][4];
  const float* p[2] = {a, b};
  for (int e = 0; e < 2; ++e) {
    // Pull the point slightly towards the eye so a line lying on the surface wins the depth
    // test against it, whatever the depth range.
    float q[3];
    for (int k = 0; k < 3; ++k)
      q[k] = p[e][k] + (eye[k] - p[e][k]) * 0.003f;
    for (int r = 0; r < 4; ++r)
      c[e][r] = m[r] * q[0] + m[4 + r] * q[1] + m[8 + r] * q[2] + m[12 + r];
  }
  // Clip against the near plane (z + w >= 0), so the divide below is always by w > 0.
  const float d0 = c[0][2] + c[0][3], d1 = c[1][2] + c[1][3];
  if (d0 < 0 && d1 < 0)
    return;
  if (d0 < 0 || d1 < 0) {
    const float t = d0 / (d0 - d1);
    float* moved = d0 < 0 ? c[0] : c[1];
    float hit[4];
    for (int r = 0; r < 4; ++r)
      hit[r] = c[0][r] + t * (c[1][r] - c[0][r]);
    std::memcpy(moved, hit, sizeof hit);
  }
  if (c[0][3] <= 0 || c[1][3] <= 0)
    return;
  const float n0[2] = {c[0][0] / c[0][3], c[0][1] / c[0][3]};
  const float n1[2] = {c[1][0] / c[1][3], c[1][1] / c[1][3]};
  float dx = (n1[0] - n0[0]) * 0.5f * float(width), dy = (n1[1] - n0[1]) * 0.5f * float(height);
  const float len = std::sqrt(dx * dx + dy * dy);
  if (len > 1e-6f)
    dx /= len, dy /= len;
  else
    dx = 1, dy = 0;
  const float half = 0.5f * std::max(line.widthPx, 1.f);
  // Offsets in pixels -> NDC: across the segment, and along it for square caps.
  const float ax = dx * half * 2.f / float(width), ay = dy * half * 2.f / float(height);
  const float px = -dy * half * 2.f / float(width), py = dx * half * 2.f / float(height);
  auto emit = [&](int e, float sAlong, float sAcross) {
    const float* n = e == 0 ? n0 : n1;
    const float w = c[e][3];
    out.insert(out.end(),
               {(n[0] + sAlong * ax + sAcross * px) * w, (n[1] + sAlong * ay + sAcross * py) * w,
                c[e][2], w, line.color[0], line.color[1], line.color[2]});
  };
  emit(0, -1, -1), emit(1, 1, -1), emit(1, 1, 1);
  emit(0, -1, -1), emit(1, 1, 1), emit(0, -1, 1);
}

// Adds an axis-aligned rectangle in pixels (origin bottom-left) with per-edge colours.
void appendRect(float x0, float y0, float x1, float y1, const std::array<float, 3>& bottom,
                const std::array<float, 3>& top, int width, int height, std::vector<float>& out) {
  auto v = [&](float x, float y, const std::array<float, 3>& col) {
    out.insert(out.end(), {2.f * x / float(width) - 1.f, 2.f * y / float(height) - 1.f, 0.f, 1.f,
                           col[0], col[1], col[2]});
  };
  v(x0, y0, bottom), v(x1, y0, bottom), v(x1, y1, top);
  v(x0, y0, bottom), v(x1, y1, top), v(x0, y1, top);
}

} // namespace

struct Renderer::Impl {
  RenderSettings settings;
  detail::EglContext context;
  const Gl& gl;
  int samples = 0;

  GLuint meshProgram = 0, flatProgram = 0;
  GLint uViewProj = -1, uEye = -1, uLightDir = -1, uHeat = -1, uHeatRange = -1;

  GLuint fbo = 0, colorRb = 0, depthRb = 0;       // single-sampled target (read back)
  GLuint msFbo = 0, msColorRb = 0, msDepthRb = 0; // multisampled target, resolved into fbo

  // The main mesh: interleaved position+normal (per frame), colour, scalar, indices.
  GLuint meshVao = 0, posNormalVbo = 0, colorVbo = 0, scalarVbo = 0, meshEbo = 0;
  CreaseSplit split;
  std::vector<std::uint8_t> renderColorId; // per render vertex
  std::size_t sourceVertexCount = 0;
  bool hasMesh = false, hasScalar = false;
  std::vector<float> normals, interleaved; // scratch, kept to avoid reallocation

  // Streaming buffers for the extra meshes and for flat geometry.
  GLuint extraVao = 0, extraVbo = 0, extraEbo = 0;
  GLuint flatVao = 0, flatVbo = 0;

  std::vector<std::array<float, 3>> palette = kDefaultPalette;

  explicit Impl(const RenderSettings& s)
      : settings(s), context(s.platform, s.preferGles), gl(context.gl()) {}

  std::array<float, 3> colorOf(std::uint8_t id) const {
    return id < palette.size() ? palette[id] : std::array<float, 3>{0.8f, 0.8f, 0.8f};
  }

  void setup() {
    GLint maxSize = 0, maxSamples = 0;
    gl.glGetIntegerv(GL_MAX_RENDERBUFFER_SIZE, &maxSize);
    gl.glGetIntegerv(GL_MAX_SAMPLES, &maxSamples);
    if (settings.width > maxSize || settings.height > maxSize)
      throw InputError("render.width x height = " + std::to_string(settings.width) + "x" +
                       std::to_string(settings.height) + " exceeds this GL's renderbuffer limit " +
                       std::to_string(maxSize) + "; choose a smaller image");
    samples = settings.samples > 1 ? std::min(settings.samples, int(maxSamples)) : 0;
    if (samples <= 1)
      samples = 0;

    const std::string prefix =
        context.isGles() ? "#version 300 es\nprecision highp float;\nprecision highp int;\n"
                         : "#version 330 core\n";
    meshProgram =
        link(gl, prefix, kMeshVs, kMeshFs,
             {{kPos, "aPos"}, {kNormal, "aNormal"}, {kColor, "aColor"}, {kScalar, "aScalar"}});
    uViewProj = gl.glGetUniformLocation(meshProgram, "uViewProj");
    uEye = gl.glGetUniformLocation(meshProgram, "uEye");
    uLightDir = gl.glGetUniformLocation(meshProgram, "uLightDir");
    uHeat = gl.glGetUniformLocation(meshProgram, "uHeat");
    uHeatRange = gl.glGetUniformLocation(meshProgram, "uHeatRange");
    flatProgram = link(gl, prefix, kFlatVs, kFlatFs, {{kPos, "aPos"}, {kColor, "aColor"}});

    auto makeTarget = [&](GLuint& f, GLuint& color, GLuint& depth, int n) {
      gl.glGenFramebuffers(1, &f);
      gl.glBindFramebuffer(GL_FRAMEBUFFER, f);
      gl.glGenRenderbuffers(1, &color);
      gl.glBindRenderbuffer(GL_RENDERBUFFER, color);
      if (n > 0)
        gl.glRenderbufferStorageMultisample(GL_RENDERBUFFER, n, GL_RGBA8, settings.width,
                                            settings.height);
      else
        gl.glRenderbufferStorage(GL_RENDERBUFFER, GL_RGBA8, settings.width, settings.height);
      gl.glFramebufferRenderbuffer(GL_FRAMEBUFFER, GL_COLOR_ATTACHMENT0, GL_RENDERBUFFER, color);
      gl.glGenRenderbuffers(1, &depth);
      gl.glBindRenderbuffer(GL_RENDERBUFFER, depth);
      if (n > 0)
        gl.glRenderbufferStorageMultisample(GL_RENDERBUFFER, n, GL_DEPTH_COMPONENT24,
                                            settings.width, settings.height);
      else
        gl.glRenderbufferStorage(GL_RENDERBUFFER, GL_DEPTH_COMPONENT24, settings.width,
                                 settings.height);
      gl.glFramebufferRenderbuffer(GL_FRAMEBUFFER, GL_DEPTH_ATTACHMENT, GL_RENDERBUFFER, depth);
      const GLenum status = gl.glCheckFramebufferStatus(GL_FRAMEBUFFER);
      if (status != GL_FRAMEBUFFER_COMPLETE)
        throw std::runtime_error("GL framebuffer incomplete (status 0x" + std::to_string(status) +
                                 ") for " + std::to_string(settings.width) + "x" +
                                 std::to_string(settings.height) + ", " + std::to_string(n) +
                                 " samples");
    };
    makeTarget(fbo, colorRb, depthRb, 0);
    if (samples > 0)
      makeTarget(msFbo, msColorRb, msDepthRb, samples);

    gl.glGenVertexArrays(1, &meshVao);
    gl.glGenBuffers(1, &posNormalVbo);
    gl.glGenBuffers(1, &colorVbo);
    gl.glGenBuffers(1, &scalarVbo);
    gl.glGenBuffers(1, &meshEbo);
    gl.glBindVertexArray(meshVao);
    gl.glBindBuffer(GL_ARRAY_BUFFER, posNormalVbo);
    gl.glVertexAttribPointer(kPos, 3, GL_FLOAT, GL_FALSE, 6 * sizeof(float), nullptr);
    gl.glVertexAttribPointer(kNormal, 3, GL_FLOAT, GL_FALSE, 6 * sizeof(float),
                             reinterpret_cast<void*>(3 * sizeof(float)));
    gl.glEnableVertexAttribArray(kPos);
    gl.glEnableVertexAttribArray(kNormal);
    gl.glBindBuffer(GL_ARRAY_BUFFER, colorVbo);
    gl.glVertexAttribPointer(kColor, 3, GL_FLOAT, GL_FALSE, 3 * sizeof(float), nullptr);
    gl.glEnableVertexAttribArray(kColor);
    gl.glBindBuffer(GL_ARRAY_BUFFER, scalarVbo);
    gl.glVertexAttribPointer(kScalar, 1, GL_FLOAT, GL_FALSE, sizeof(float), nullptr);
    gl.glBindBuffer(GL_ELEMENT_ARRAY_BUFFER, meshEbo);

    gl.glGenVertexArrays(1, &extraVao);
    gl.glGenBuffers(1, &extraVbo);
    gl.glGenBuffers(1, &extraEbo);
    gl.glBindVertexArray(extraVao);
    gl.glBindBuffer(GL_ARRAY_BUFFER, extraVbo);
    const GLsizei stride = 9 * sizeof(float);
    gl.glVertexAttribPointer(kPos, 3, GL_FLOAT, GL_FALSE, stride, nullptr);
    gl.glVertexAttribPointer(kNormal, 3, GL_FLOAT, GL_FALSE, stride,
                             reinterpret_cast<void*>(3 * sizeof(float)));
    gl.glVertexAttribPointer(kColor, 3, GL_FLOAT, GL_FALSE, stride,
                             reinterpret_cast<void*>(6 * sizeof(float)));
    gl.glEnableVertexAttribArray(kPos);
    gl.glEnableVertexAttribArray(kNormal);
    gl.glEnableVertexAttribArray(kColor);
    gl.glBindBuffer(GL_ELEMENT_ARRAY_BUFFER, extraEbo);

    gl.glGenVertexArrays(1, &flatVao);
    gl.glGenBuffers(1, &flatVbo);
    gl.glBindVertexArray(flatVao);
    gl.glBindBuffer(GL_ARRAY_BUFFER, flatVbo);
    gl.glVertexAttribPointer(kPos, 4, GL_FLOAT, GL_FALSE, 7 * sizeof(float), nullptr);
    gl.glVertexAttribPointer(kColor, 3, GL_FLOAT, GL_FALSE, 7 * sizeof(float),
                             reinterpret_cast<void*>(4 * sizeof(float)));
    gl.glEnableVertexAttribArray(kPos);
    gl.glEnableVertexAttribArray(kColor);
    gl.glBindVertexArray(0);
    checkError("renderer setup");
  }

  void release() {
    // The context is current (constructor thread or the last draw); deleting is best effort.
    const GLuint buffers[] = {posNormalVbo, colorVbo, scalarVbo, meshEbo,
                              extraVbo,     extraEbo, flatVbo};
    gl.glDeleteBuffers(GLsizei(std::size(buffers)), buffers);
    const GLuint arrays[] = {meshVao, extraVao, flatVao};
    gl.glDeleteVertexArrays(3, arrays);
    const GLuint rbs[] = {colorRb, depthRb, msColorRb, msDepthRb};
    gl.glDeleteRenderbuffers(4, rbs);
    const GLuint fbos[] = {fbo, msFbo};
    gl.glDeleteFramebuffers(2, fbos);
    if (meshProgram)
      gl.glDeleteProgram(meshProgram);
    if (flatProgram)
      gl.glDeleteProgram(flatProgram);
  }

  void checkError(const char* where) const {
    const GLenum error = gl.glGetError();
    if (error != GL_NO_ERROR) {
      char buf[16];
      std::snprintf(buf, sizeof buf, "0x%04x", unsigned(error));
      throw std::runtime_error(std::string("GL error ") + buf + " in " + where);
    }
  }

  void uploadColors() {
    std::vector<float> colors(3 * renderColorId.size());
    for (std::size_t r = 0; r < renderColorId.size(); ++r) {
      const auto c = colorOf(renderColorId[r]);
      std::memcpy(&colors[3 * r], c.data(), sizeof c);
    }
    gl.glBindBuffer(GL_ARRAY_BUFFER, colorVbo);
    gl.glBufferData(GL_ARRAY_BUFFER, GLsizeiptr(colors.size() * sizeof(float)), colors.data(),
                    GL_STATIC_DRAW);
  }

  void uploadScalar(const float* scalar) {
    std::vector<float> values(split.renderToSource.size());
    for (std::size_t r = 0; r < values.size(); ++r)
      values[r] = scalar[split.renderToSource[r]];
    gl.glBindBuffer(GL_ARRAY_BUFFER, scalarVbo);
    gl.glBufferData(GL_ARRAY_BUFFER, GLsizeiptr(values.size() * sizeof(float)), values.data(),
                    GL_STATIC_DRAW);
    gl.glBindVertexArray(meshVao);
    gl.glEnableVertexAttribArray(kScalar);
    gl.glBindVertexArray(0);
    hasScalar = true;
  }

  // Fills interleaved (position, normal) per render vertex.
  void interleave(const float* positions, const float* sourceNormals, const CreaseSplit& s) {
    const std::size_t n = s.renderToSource.size();
    if (!sourceNormals)
      computeSplitNormals(positions, s, normals);
    interleaved.resize(6 * n);
    for (std::size_t r = 0; r < n; ++r) {
      const std::size_t src = s.renderToSource[r];
      std::memcpy(&interleaved[6 * r], positions + 3 * src, 3 * sizeof(float));
      std::memcpy(&interleaved[6 * r + 3],
                  sourceNormals ? sourceNormals + 3 * src : &normals[3 * r], 3 * sizeof(float));
    }
  }

  void uploadPositions(const float* positions, const float* sourceNormals) {
    interleave(positions, sourceNormals, split);
    gl.glBindBuffer(GL_ARRAY_BUFFER, posNormalVbo);
    // Re-specifying the whole store lets the driver hand out fresh memory instead of waiting
    // for the previous frame to finish reading it.
    gl.glBufferData(GL_ARRAY_BUFFER, GLsizeiptr(interleaved.size() * sizeof(float)),
                    interleaved.data(), GL_DYNAMIC_DRAW);
  }

  void drawExtra(const MeshView& m) {
    checkMesh(m, "Renderer::draw extra mesh");
    if (m.triangleCount == 0)
      return;
    const CreaseSplit s =
        computeCreaseSplit(m.positions, m.vertexCount, m.triangles, m.triangleCount,
                           m.triangleColorId, settings.creaseAngleDeg);
    interleave(m.positions, m.normals, s);
    const std::size_t n = s.renderToSource.size();
    std::vector<float> vertices(9 * n);
    std::vector<std::uint8_t> ids(n, 0);
    if (m.triangleColorId)
      for (std::size_t c = 0; c < s.renderTriangles.size(); ++c)
        ids[s.renderTriangles[c]] = m.triangleColorId[c / 3];
    for (std::size_t r = 0; r < n; ++r) {
      std::memcpy(&vertices[9 * r], &interleaved[6 * r], 6 * sizeof(float));
      const auto col = colorOf(ids[r]);
      std::memcpy(&vertices[9 * r + 6], col.data(), sizeof col);
    }
    gl.glBindVertexArray(extraVao);
    gl.glBindBuffer(GL_ARRAY_BUFFER, extraVbo);
    gl.glBufferData(GL_ARRAY_BUFFER, GLsizeiptr(vertices.size() * sizeof(float)), vertices.data(),
                    GL_STREAM_DRAW);
    gl.glBufferData(GL_ELEMENT_ARRAY_BUFFER,
                    GLsizeiptr(s.renderTriangles.size() * sizeof(std::uint32_t)),
                    s.renderTriangles.data(), GL_STREAM_DRAW);
    gl.glVertexAttrib1f(kScalar, 0.f);
    gl.glDrawElements(GL_TRIANGLES, GLsizei(s.renderTriangles.size()), GL_UNSIGNED_INT, nullptr);
  }

  void drawFlat(const std::vector<float>& vertices) {
    if (vertices.empty())
      return;
    gl.glUseProgram(flatProgram);
    gl.glBindVertexArray(flatVao);
    gl.glBindBuffer(GL_ARRAY_BUFFER, flatVbo);
    gl.glBufferData(GL_ARRAY_BUFFER, GLsizeiptr(vertices.size() * sizeof(float)), vertices.data(),
                    GL_STREAM_DRAW);
    gl.glDrawArrays(GL_TRIANGLES, 0, GLsizei(vertices.size() / 7));
  }

  void colorBarGeometry(std::vector<float>& out) const {
    const int w = settings.width, h = settings.height;
    const float barW = std::max(8.f, float(w) / 48.f), barH = 0.4f * float(h);
    const float margin = std::max(6.f, float(w) / 64.f);
    const float x1 = float(w) - margin, x0 = x1 - barW, y0 = margin, y1 = y0 + barH;
    const float border = std::max(1.f, barW / 8.f);
    const std::array<float, 3> dark{0.f, 0.f, 0.f}, light{0.95f, 0.95f, 0.95f};
    appendRect(x0 - border, y0 - border, x1 + border, y1 + border, dark, dark, w, h, out);
    // 32 slices: the 4 linear pieces of the colour map land on slice boundaries, so the bar
    // shows exactly the map the shader uses.
    for (int i = 0; i < 32; ++i)
      appendRect(x0, y0 + barH * float(i) / 32.f, x1, y0 + barH * float(i + 1) / 32.f,
                 heatColorCpu(float(i) / 32.f), heatColorCpu(float(i + 1) / 32.f), w, h, out);
    // Ticks at 0, 1/4, 1/2, 3/4 and 1 of [heatMin, heatMax], on the bar's left.
    const float tickH = std::max(1.f, float(h) / 240.f);
    for (int i = 0; i <= 4; ++i) {
      const float y = y0 + barH * float(i) / 4.f;
      appendRect(x0 - barW * 0.6f, y - tickH, x0 - border, y + tickH, light, light, w, h, out);
    }
  }
};

Renderer::Renderer(const RenderSettings& settings) {
  validateSettings(settings);
  impl_ = std::make_unique<Impl>(settings);
  try {
    impl_->setup();
  } catch (...) {
    impl_->release();
    throw;
  }
}

Renderer::~Renderer() {
  if (impl_) {
    try {
      impl_->context.makeCurrent();
      impl_->release();
    } catch (...) {
      // Another thread holds the context; its objects go with the context.
    }
  }
}

const RenderSettings& Renderer::settings() const { return impl_->settings; }

void Renderer::setPalette(const std::vector<std::array<float, 3>>& palette) {
  if (palette.size() > 256)
    throw std::invalid_argument("Renderer::setPalette: " + std::to_string(palette.size()) +
                                " colours; colour ids are 8-bit, so at most 256");
  impl_->palette = palette;
  if (impl_->hasMesh) {
    impl_->context.makeCurrent();
    impl_->uploadColors();
  }
}

void Renderer::setMesh(const MeshView& mesh) {
  checkMesh(mesh, "Renderer::setMesh");
  Impl& r = *impl_;
  r.context.makeCurrent();
  r.split = computeCreaseSplit(mesh.positions, mesh.vertexCount, mesh.triangles, mesh.triangleCount,
                               mesh.triangleColorId, r.settings.creaseAngleDeg);
  r.sourceVertexCount = mesh.vertexCount;
  r.renderColorId.assign(r.split.renderToSource.size(), 0);
  if (mesh.triangleColorId)
    for (std::size_t c = 0; c < r.split.renderTriangles.size(); ++c)
      r.renderColorId[r.split.renderTriangles[c]] = mesh.triangleColorId[c / 3];
  r.gl.glBindVertexArray(r.meshVao);
  r.gl.glBufferData(GL_ELEMENT_ARRAY_BUFFER,
                    GLsizeiptr(r.split.renderTriangles.size() * sizeof(std::uint32_t)),
                    r.split.renderTriangles.data(), GL_STATIC_DRAW);
  r.gl.glBindVertexArray(0);
  r.uploadColors();
  if (mesh.scalar) {
    r.uploadScalar(mesh.scalar);
  } else {
    r.gl.glBindVertexArray(r.meshVao);
    r.gl.glDisableVertexAttribArray(kScalar);
    r.gl.glBindVertexArray(0);
    r.hasScalar = false;
  }
  r.uploadPositions(mesh.positions, mesh.normals);
  r.hasMesh = true;
  r.checkError("Renderer::setMesh");
}

void Renderer::updatePositions(const float* positions, const float* normals) {
  Impl& r = *impl_;
  if (!r.hasMesh)
    throw std::logic_error("Renderer::updatePositions called before setMesh");
  if (!positions && r.sourceVertexCount > 0)
    throw std::invalid_argument("Renderer::updatePositions: positions is null");
  r.context.makeCurrent();
  r.uploadPositions(positions, normals);
}

void Renderer::updateScalar(const float* scalar) {
  Impl& r = *impl_;
  if (!r.hasMesh)
    throw std::logic_error("Renderer::updateScalar called before setMesh");
  if (!scalar)
    throw std::invalid_argument("Renderer::updateScalar: scalar is null");
  r.context.makeCurrent();
  r.uploadScalar(scalar);
}

void Renderer::render(const Camera& camera, const std::vector<MeshView>& extraMeshes,
                      const std::vector<Polyline>& lines) {
  validateCamera(camera);
  Impl& r = *impl_;
  const Gl& gl = r.gl;
  r.context.makeCurrent();
  const int w = r.settings.width, h = r.settings.height;
  const auto vp = viewProjection(camera, float(w) / float(h));

  gl.glBindFramebuffer(GL_FRAMEBUFFER, r.samples > 0 ? r.msFbo : r.fbo);
  gl.glViewport(0, 0, w, h);
  gl.glClearColor(r.settings.background[0], r.settings.background[1], r.settings.background[2],
                  1.f);
  gl.glDepthMask(GL_TRUE);
  gl.glClear(GL_COLOR_BUFFER_BIT | GL_DEPTH_BUFFER_BIT);
  gl.glEnable(GL_DEPTH_TEST);
  gl.glDepthFunc(GL_LESS);
  gl.glDisable(GL_CULL_FACE); // two-sided lighting needs the back faces too

  gl.glUseProgram(r.meshProgram);
  gl.glUniformMatrix4fv(r.uViewProj, 1, GL_FALSE, vp.data());
  gl.glUniform3f(r.uEye, camera.eye[0], camera.eye[1], camera.eye[2]);
  const auto& l = r.settings.lightDir;
  const float ll = std::sqrt(l[0] * l[0] + l[1] * l[1] + l[2] * l[2]);
  gl.glUniform3f(r.uLightDir, l[0] / ll, l[1] / ll, l[2] / ll);
  gl.glUniform2f(r.uHeatRange, r.settings.heatMin,
                 r.settings.heatMax > r.settings.heatMin ? r.settings.heatMax
                                                         : r.settings.heatMin + 1.f);
  const bool heat = r.settings.heatMap && r.hasScalar;
  gl.glUniform1i(r.uHeat, heat ? 1 : 0);
  if (r.hasMesh && !r.split.renderTriangles.empty()) {
    gl.glBindVertexArray(r.meshVao);
    if (!r.hasScalar)
      gl.glVertexAttrib1f(kScalar, 0.f);
    gl.glDrawElements(GL_TRIANGLES, GLsizei(r.split.renderTriangles.size()), GL_UNSIGNED_INT,
                      nullptr);
  }
  gl.glUniform1i(r.uHeat, 0); // instruments keep their palette colours
  for (const MeshView& m : extraMeshes)
    r.drawExtra(m);

  std::vector<float> flat;
  for (const Polyline& line : lines)
    for (std::size_t i = 0; i + 1 < line.points.size() / 3; ++i)
      appendSegment(vp, &line.points[3 * i], &line.points[3 * i + 3], camera.eye, line, w, h, flat);
  r.drawFlat(flat);

  if (heat && r.settings.colorBar) {
    flat.clear();
    r.colorBarGeometry(flat);
    gl.glDisable(GL_DEPTH_TEST);
    r.drawFlat(flat);
    gl.glEnable(GL_DEPTH_TEST);
  }
  gl.glBindVertexArray(0);
  r.checkError("Renderer::render");
}

Image Renderer::readBack() {
  Impl& r = *impl_;
  const Gl& gl = r.gl;
  r.context.makeCurrent();
  const int w = r.settings.width, h = r.settings.height;
  if (r.samples > 0) {
    gl.glBindFramebuffer(GL_READ_FRAMEBUFFER, r.msFbo);
    gl.glBindFramebuffer(GL_DRAW_FRAMEBUFFER, r.fbo);
    gl.glBlitFramebuffer(0, 0, w, h, 0, 0, w, h, GL_COLOR_BUFFER_BIT, GL_NEAREST);
  }
  gl.glBindFramebuffer(GL_READ_FRAMEBUFFER, r.fbo);
  gl.glReadBuffer(GL_COLOR_ATTACHMENT0);
  gl.glPixelStorei(GL_PACK_ALIGNMENT, 1);
  // RGBA/UNSIGNED_BYTE is the one format every GL and GLES implementation must read.
  std::vector<std::uint8_t> rgba(std::size_t(w) * std::size_t(h) * 4);
  gl.glReadPixels(0, 0, w, h, GL_RGBA, GL_UNSIGNED_BYTE, rgba.data());
  r.checkError("Renderer::readBack");
  Image image;
  image.width = w;
  image.height = h;
  image.rgb.resize(std::size_t(w) * std::size_t(h) * 3);
  // GL rows run bottom to top; images run top to bottom.
  for (int y = 0; y < h; ++y) {
    const std::uint8_t* src = &rgba[std::size_t(h - 1 - y) * std::size_t(w) * 4];
    std::uint8_t* dst = &image.rgb[std::size_t(y) * std::size_t(w) * 3];
    for (int x = 0; x < w; ++x) {
      dst[3 * x] = src[4 * x];
      dst[3 * x + 1] = src[4 * x + 1];
      dst[3 * x + 2] = src[4 * x + 2];
    }
  }
  return image;
}

Image Renderer::draw(const Camera& camera, const std::vector<MeshView>& extraMeshes,
                     const std::vector<Polyline>& lines) {
  render(camera, extraMeshes, lines);
  return readBack();
}

void Renderer::finish() {
  impl_->context.makeCurrent();
  impl_->gl.glFinish();
}

std::string Renderer::glInfo() const {
  const Gl& gl = impl_->gl;
  impl_->context.makeCurrent();
  auto str = [&](GLenum name) {
    const GLubyte* s = gl.glGetString(name);
    return s ? std::string(reinterpret_cast<const char*>(s)) : std::string("?");
  };
  return "GL_RENDERER: " + str(GL_RENDERER) + ", GL_VERSION: " + str(GL_VERSION) +
         (impl_->context.isGles() ? " (ES)" : "") +
         ", EGL platform: " + impl_->context.platformName() +
         ", samples: " + std::to_string(impl_->samples);
}

} // namespace incise::render
