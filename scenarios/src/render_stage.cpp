#include "render_stage.h"

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <optional>

#include <cerrno>
#include <fcntl.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include "incise/base/error.h"
#include "target_view.h"

#ifdef INCISE_WITH_RENDER
#include "incise/render/camera_check.h"
#include "incise/render/instrument.h"
#include "incise/render/png_queue.h"
#include "incise/render/renderer.h"
#endif

namespace incise::scenarios {

#ifdef INCISE_WITH_RENDER
namespace {

using Clock = std::chrono::steady_clock;

/// The full path of @p program found on PATH, or "" when it is not there.
std::string findOnPath(const std::string& program) {
  const char* path = std::getenv("PATH");
  if (!path)
    return "";
  std::string dirs = path;
  for (std::size_t a = 0; a <= dirs.size();) {
    const std::size_t b = std::min(dirs.find(':', a), dirs.size());
    const std::filesystem::path candidate = std::filesystem::path(dirs.substr(a, b - a)) / program;
    if (b > a && ::access(candidate.c_str(), X_OK) == 0)
      return candidate.string();
    a = b + 1;
  }
  return "";
}

/// Runs @p args (args[0] is the program's path) without a shell, standard input closed;
/// returns its exit status, or -1 when it could not start or did not exit normally.
int runProgram(const std::vector<std::string>& args) {
  std::vector<char*> argv;
  for (const std::string& a : args)
    argv.push_back(const_cast<char*>(a.c_str()));
  argv.push_back(nullptr);
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, 0, "/dev/null", O_RDONLY, 0);
  pid_t pid = 0;
  const int rc = posix_spawn(&pid, argv[0], &actions, nullptr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  if (rc != 0)
    return -1;
  int status = 0;
  while (::waitpid(pid, &status, 0) < 0)
    if (errno != EINTR)
      return -1;
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

std::array<float, 3> f3(const Eigen::Vector3d& v) { return {float(v.x()), float(v.y()), float(v.z())}; }

/// A box as 12 outward-facing triangles of colour @p colour (each face its own 4 corners, so
/// the faces are shaded flat).
render::OwnedMesh boxMesh(const InstrumentBox& b, std::uint8_t colour) {
  render::OwnedMesh m;
  for (int a = 0; a < 3; ++a)
    for (double side : {-1.0, 1.0}) {
      const int u = (a + 1) % 3, v = (a + 2) % 3;
      const auto base = std::uint32_t(m.positions.size() / 3);
      for (auto [su, sv] : {std::pair{-1.0, -1.0}, {1.0, -1.0}, {1.0, 1.0}, {-1.0, 1.0}}) {
        Eigen::Vector3d local;
        local[a] = side * b.halfExtents[a];
        local[u] = su * b.halfExtents[u];
        local[v] = sv * b.halfExtents[v];
        for (float c : f3(b.centre + b.axes * local))
          m.positions.push_back(c);
      }
      // (u, v, a) is right-handed: corners in this order face +a; reversed, -a.
      const std::array<std::uint32_t, 6> quad = side > 0 ? std::array<std::uint32_t, 6>{0, 1, 2, 0, 2, 3}
                                                         : std::array<std::uint32_t, 6>{0, 2, 1, 0, 3, 2};
      for (std::uint32_t k : quad)
        m.triangles.push_back(base + k);
      m.triangleColorId.insert(m.triangleColorId.end(), 2, colour);
    }
  return m;
}

/// A colour for a tissue, by its name where it names a familiar one.
std::array<float, 3> tissueColour(const std::string& name, std::size_t i) {
  auto has = [&](const char* s) { return name.find(s) != std::string::npos; };
  if (has("skin") || has("derm") || has("scalp"))
    return {0.86f, 0.67f, 0.57f};
  if (has("fat"))
    return {0.93f, 0.83f, 0.47f};
  if (has("muscle"))
    return {0.68f, 0.27f, 0.26f};
  if (has("vessel") || has("artery") || has("vein"))
    return {0.45f, 0.12f, 0.55f};
  if (has("bone"))
    return {0.92f, 0.9f, 0.84f};
  static const std::array<std::array<float, 3>, 4> others{{{0.6f, 0.7f, 0.8f}, {0.6f, 0.8f, 0.6f}, {0.8f, 0.6f, 0.8f}, {0.7f, 0.7f, 0.5f}}};
  return others[i % others.size()];
}

class GlRenderStage final : public RenderStage {
public:
  GlRenderStage(const Scenario& sc, const std::string& framesDir) : sc_(sc), dir_(framesDir) {
    const RenderDef& r = *sc.render;
    render::RenderSettings rs;
    rs.width = r.width;
    rs.height = r.height;
    rs.samples = r.samples;
    rs.background = f3(r.background);
    if (r.lightsDefault && r.camera.kind == CameraDef::Kind::Auto && sc.target) {
      // The default view looks at the skin along its normal: light it from about there.
      const Eigen::Vector3d out = -sc.target->depthDirection;
      rs.lightDir = f3((out + 0.35 * out.unitOrthogonal()).normalized());
    } else if (!r.lights.empty()) {
      rs.lightDir = f3(-r.lights.front().direction);
    }
    // Strain colours need the solver's MLS strain; without physics there is none to show.
    strain_ = r.colorMode == RenderDef::ColorMode::Strain && sc.hasPhysics();
    rs.heatMap = strain_;
    rs.heatMin = 0.0f;
    rs.heatMax = 0.1f; // Green strain; 10 % and above is the top of the scale
    try {
      renderer_ = std::make_unique<render::Renderer>(rs);
    } catch (const InputError&) {
      throw;
    } catch (const std::exception& e) {
      throw InputError(sc.sourceName + ": render: " + e.what() +
                       " (or remove the render section to run without frames)");
    }
    std::vector<std::array<float, 3>> palette;
    for (std::size_t i = 0; i < sc.tissues.size(); ++i)
      palette.push_back(tissueColour(sc.tissues[i].name, i));
    woundId_ = std::uint8_t(palette.size());
    palette.push_back({0.62f, 0.05f, 0.08f}); // cut walls: the wound
    steelId_ = std::uint8_t(palette.size());
    palette.push_back({0.78f, 0.8f, 0.84f});
    palette.push_back({0.15f, 0.25f, 0.45f}); // handle
    renderer_->setPalette(palette);
    const char* assets = INCISE_ASSETS_DIR;
    try {
      blade_ = render::readObj(render::scalpelModelPath(assets));
      for (auto& id : blade_.triangleColorId)
        id = std::uint8_t(id == 3 ? steelId_ + 1 : steelId_);
    } catch (const std::exception& e) {
      bladeMissing_ = e.what();
    }
    if (sc.target) {
      render::Polyline line;
      for (const auto& p : sc.target->path)
        for (int a = 0; a < 3; ++a)
          line.points.push_back(float(p[a]));
      line.color = {0.1f, 0.75f, 1.0f};
      line.widthPx = 1.5f;
      lines_.push_back(line);
    }
  }

  void setPlanLine(const std::vector<Eigen::Vector3d>& points) override {
    if (lines_.empty() || points.size() < 2)
      return;
    lines_.front().points.clear();
    for (const Eigen::Vector3d& p : points)
      for (int a = 0; a < 3; ++a)
        lines_.front().points.push_back(float(p[a]));
  }

  void setTopology(const engine::SurfaceMesh& s) override {
    triangles_.clear();
    colours_.clear();
    for (std::size_t t = 0; t < s.triangles.size(); ++t) {
      for (int k = 0; k < 3; ++k)
        triangles_.push_back(s.triangles[t][k]);
      colours_.push_back(engine::isCutWall(s.triangleTag[t]) ? woundId_ : s.triangleTissue[t]);
    }
    // The wound's lips: edges between a cut wall and the tissue surface. Drawn as lines so a
    // cut shows even where the tissue does not deform (no physics) and the walls touch.
    lips_.clear();
    std::map<std::pair<std::uint32_t, std::uint32_t>, int> edgeKind; // bit 1 surface, bit 2 wall
    for (std::size_t t = 0; t < s.triangles.size(); ++t) {
      const int kind = engine::isCutWall(s.triangleTag[t]) ? 2 : 1;
      for (int k = 0; k < 3; ++k) {
        std::uint32_t a = s.triangles[t][k], b = s.triangles[t][(k + 1) % 3];
        if (a > b)
          std::swap(a, b);
        edgeKind[{a, b}] |= kind;
      }
    }
    for (const auto& [e, kind] : edgeKind)
      if (kind == 3)
        lips_.push_back(e);
    vertexCount_ = s.positions.size();
    positions_.resize(vertexCount_ * 3);
    for (std::size_t i = 0; i < vertexCount_; ++i)
      for (int a = 0; a < 3; ++a)
        positions_[3 * i + a] = float(s.positions[i][a]);
    topologyDirty_ = true;
    if (!boxSet_) {
      render::boundingBox(positions_.data(), vertexCount_, boxMin_, boxMax_);
      boxSet_ = true;
      if (sc_.render->camera.kind == CameraDef::Kind::Auto)
        targetView_ = targetView(sc_, s, sc_.render->camera.fovDeg,
                                 double(sc_.render->width) / double(sc_.render->height));
    }
  }

  bool wantsStrain() const override { return strain_; }

  void frame(int index, double t, const std::vector<float>& positions, const std::vector<BladePose>& blades,
             const std::vector<InstrumentBox>& boxes, const std::vector<float>& strain) override {
    const auto t0 = Clock::now();
    render::MeshView mesh;
    mesh.positions = positions.data();
    mesh.vertexCount = vertexCount_;
    mesh.triangles = triangles_.data();
    mesh.triangleCount = colours_.size();
    mesh.triangleColorId = colours_.data();
    const bool withStrain = strain_ && strain.size() == vertexCount_;
    if (withStrain)
      mesh.scalar = strain.data();
    if (topologyDirty_) {
      renderer_->setMesh(mesh);
      topologyDirty_ = false;
      ++uploads_;
    } else {
      renderer_->updatePositions(positions.data());
      if (withStrain)
        renderer_->updateScalar(strain.data());
    }
    std::vector<render::OwnedMesh> placed;
    std::vector<render::MeshView> extra;
    if (bladeMissing_.empty())
      for (const BladePose& b : blades) {
        const Eigen::Vector3d edge = b.tip - b.heel;
        Eigen::Vector3d spine = b.normal.cross(edge).normalized();
        if (spine.z() < 0)
          spine = -spine; // the spine is the side away from the tissue, roughly up
        placed.push_back(render::placeBlade(blade_, f3(b.heel), f3(b.tip), f3(spine)));
      }
    for (const InstrumentBox& b : boxes)
      placed.push_back(boxMesh(b, steelId_));
    for (const auto& p : placed)
      extra.push_back(p.view());
    const render::Camera cam = cameraAt(t);
    if (index == 0)
      for (const auto& w : render::cameraWarnings(cam, boxMin_, boxMax_, float(sc_.render->width) / float(sc_.render->height)))
        warnings_.push_back(w);
    std::vector<render::Polyline> lines = lines_;
    // The lips a little further out than the plan line (0.2 mm), so that the cut hides the plan.
    const Eigen::Vector3d lift = sc_.target ? Eigen::Vector3d(-0.3 * sc_.target->depthDirection) : Eigen::Vector3d::Zero();
    for (const auto& [a, b] : lips_) {
      render::Polyline l;
      l.points = {positions[3 * a] + float(lift.x()), positions[3 * a + 1] + float(lift.y()),
                  positions[3 * a + 2] + float(lift.z()), positions[3 * b] + float(lift.x()),
                  positions[3 * b + 1] + float(lift.y()), positions[3 * b + 2] + float(lift.z())};
      l.color = {0.62f, 0.05f, 0.08f};
      l.widthPx = 2.0f;
      lines.push_back(std::move(l));
    }
    render::Image img = renderer_->draw(cam, extra, lines);
    char name[32];
    std::snprintf(name, sizeof name, "frame_%05d.png", index);
    queue_.push(std::move(img), (std::filesystem::path(dir_) / name).string());
    ++frames_;
    ms_ += std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
  }

  RenderSection finish(TimingSection& ioTiming) override {
    const auto t0 = Clock::now();
    queue_.flush();
    ioTiming.pngFlushMs = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
    ioTiming.renderFrameMsMean = frames_ ? ms_ / frames_ : 0.0;
    RenderSection r;
    r.frames = frames_;
    r.width = sc_.render->width;
    r.height = sc_.render->height;
    r.topologyUploads = uploads_;
    r.gl = renderer_->glInfo();
    r.colorMode = strain_ ? "strain" : "tissue";
    r.warnings = warnings_;
    if (!bladeMissing_.empty())
      r.warnings.push_back("scalpel model not drawn: " + bladeMissing_);
    // A video when ffmpeg is installed, started with an argument vector (no shell).
    const double fps = 1.0 / (sc_.simulation.dt * sc_.render->everySteps);
    const std::string ffmpeg = findOnPath("ffmpeg");
    if (!ffmpeg.empty()) {
      const std::vector<std::string> args = {
          ffmpeg, "-loglevel", "error", "-nostdin", "-y", "-framerate", std::to_string(fps),
          "-i", dir_ + "/frame_%05d.png", "-pix_fmt", "yuv420p", "-vf",
          "scale=trunc(iw/2)*2:trunc(ih/2)*2", dir_ + "/video.mp4"};
      if (runProgram(args) == 0)
        r.video = "frames/video.mp4";
      else
        r.videoNote = "ffmpeg failed: no video, frames only";
    } else {
      r.videoNote = "ffmpeg is not installed (Debian package ffmpeg): no video, frames only";
    }
    return r;
  }

private:
  render::Camera cameraAt(double t) const {
    const CameraDef& c = sc_.render->camera;
    render::Camera cam;
    cam.fovYDeg = float(c.fovDeg);
    const Eigen::Vector3d lo(boxMin_[0], boxMin_[1], boxMin_[2]), hi(boxMax_[0], boxMax_[1], boxMax_[2]);
    const Eigen::Vector3d centre = 0.5 * (lo + hi);
    const double radius = 0.5 * (hi - lo).norm();
    if (c.kind == CameraDef::Kind::LookAt) {
      cam.eye = f3(c.eye);
      cam.target = f3(c.target);
      cam.up = f3(c.up);
    } else if (c.kind == CameraDef::Kind::Orbit) {
      const double a = 2 * M_PI * c.turns * (sc_.simulation.duration > 0 ? t / sc_.simulation.duration : 0);
      const double el = c.elevationDeg * M_PI / 180;
      cam.eye = f3(c.center + c.radiusMm * Eigen::Vector3d(std::cos(el) * std::sin(a), -std::cos(el) * std::cos(a), std::sin(el)));
      cam.target = f3(c.center);
    } else if (targetView_) {
      cam.eye = f3(targetView_->eye);
      cam.target = f3(targetView_->target);
      cam.up = f3(targetView_->up);
    } else {
      const double d = radius / std::tan(0.5 * c.fovDeg * M_PI / 180) * 1.1;
      cam.eye = f3(centre + d * Eigen::Vector3d(0, -0.8, 0.6));
      cam.target = f3(centre);
    }
    const Eigen::Vector3d eye(cam.eye[0], cam.eye[1], cam.eye[2]);
    const double far = (eye - centre).norm() + 2 * radius + 10;
    cam.farMm = float(far);
    cam.nearMm = float(std::max(0.5, far / 5000));
    return cam;
  }

  const Scenario& sc_;
  std::string dir_;
  std::unique_ptr<render::Renderer> renderer_;
  render::PngWriterQueue queue_{4, 1};
  render::OwnedMesh blade_;
  std::string bladeMissing_;
  std::vector<render::Polyline> lines_; ///< the plan line first
  std::optional<TargetView> targetView_;  ///< the default camera of a run with a target
  std::vector<std::pair<std::uint32_t, std::uint32_t>> lips_;
  std::vector<std::uint32_t> triangles_;
  std::vector<std::uint8_t> colours_;
  std::vector<float> positions_;
  std::size_t vertexCount_ = 0;
  bool topologyDirty_ = true, boxSet_ = false, strain_ = false;
  std::array<float, 3> boxMin_{}, boxMax_{};
  std::uint8_t woundId_ = 1, steelId_ = 2;
  int frames_ = 0, uploads_ = 0;
  double ms_ = 0;
  std::vector<std::string> warnings_;
};

} // namespace

std::unique_ptr<RenderStage> makeRenderStage(const Scenario& sc, const std::string& framesDir) {
  return std::make_unique<GlRenderStage>(sc, framesDir);
}

#else

std::unique_ptr<RenderStage> makeRenderStage(const Scenario& sc, const std::string&) {
  throw InputError(sc.sourceName + ": render: this incise was built without rendering "
                   "(INCISE_WITH_RENDER=OFF); rebuild with it or remove the render section");
}

#endif

} // namespace incise::scenarios
