// libEGL is opened with dlopen the first time a context is made, never at program start, so
// a run without rendering works on a machine without EGL and never maps the library.
#include "gl_context.h"

#include <dlfcn.h>

#include <cstdlib>
#include <cstring>
#include <map>
#include <mutex>
#include <stdexcept>
#include <vector>

namespace incise::render {
namespace detail {
namespace {

const char* const kEglLibrary = "libEGL.so.1";
const char* const kPackages =
    "install the Debian packages libegl1 (EGL loader), libegl-mesa0 (Mesa EGL driver) and "
    "libgl1-mesa-dri (llvmpipe software rasteriser), or a GPU vendor's EGL driver";

// Core EGL entry points, read from the library with dlsym.
struct Egl {
  void* handle = nullptr;
  PFNEGLGETPROCADDRESSPROC getProcAddress = nullptr;
  PFNEGLGETERRORPROC getError = nullptr;
  PFNEGLINITIALIZEPROC initialize = nullptr;
  PFNEGLTERMINATEPROC terminate = nullptr;
  PFNEGLQUERYSTRINGPROC queryString = nullptr;
  PFNEGLCHOOSECONFIGPROC chooseConfig = nullptr;
  PFNEGLBINDAPIPROC bindApi = nullptr;
  PFNEGLCREATECONTEXTPROC createContext = nullptr;
  PFNEGLDESTROYCONTEXTPROC destroyContext = nullptr;
  PFNEGLMAKECURRENTPROC makeCurrent = nullptr;
  PFNEGLGETCURRENTCONTEXTPROC getCurrentContext = nullptr;
  PFNEGLGETPLATFORMDISPLAYEXTPROC getPlatformDisplay = nullptr;
  PFNEGLQUERYDEVICESEXTPROC queryDevices = nullptr;
  PFNEGLQUERYDEVICESTRINGEXTPROC queryDeviceString = nullptr;
  std::string loadError;
};

std::mutex& eglMutex() {
  static std::mutex m;
  return m;
}

// Loads libEGL once per process and keeps it loaded: unloading GL drivers is unreliable.
// Call with eglMutex() held.
Egl& egl() {
  static Egl e;
  static bool tried = false;
  if (tried)
    return e;
  tried = true;
  // INCISE_EGL_LIBRARY names another EGL library (a vendor's, or a missing one in tests).
  const char* env = std::getenv("INCISE_EGL_LIBRARY");
  const std::string library = env && *env ? env : kEglLibrary;
  e.handle = dlopen(library.c_str(), RTLD_NOW | RTLD_LOCAL);
  if (!e.handle) {
    const char* why = dlerror();
    e.loadError = "cannot load " + library + " (" + (why ? why : "unknown") + "): " + kPackages;
    return e;
  }
  auto sym = [&](auto& fn, const char* name) {
    fn = reinterpret_cast<std::remove_reference_t<decltype(fn)>>(dlsym(e.handle, name));
    if (!fn && e.loadError.empty())
      e.loadError = std::string(kEglLibrary) + " lacks " + name + ": " + kPackages;
  };
  sym(e.getProcAddress, "eglGetProcAddress");
  sym(e.getError, "eglGetError");
  sym(e.initialize, "eglInitialize");
  sym(e.terminate, "eglTerminate");
  sym(e.queryString, "eglQueryString");
  sym(e.chooseConfig, "eglChooseConfig");
  sym(e.bindApi, "eglBindAPI");
  sym(e.createContext, "eglCreateContext");
  sym(e.destroyContext, "eglDestroyContext");
  sym(e.makeCurrent, "eglMakeCurrent");
  sym(e.getCurrentContext, "eglGetCurrentContext");
  if (e.getProcAddress) {
    e.getPlatformDisplay = reinterpret_cast<PFNEGLGETPLATFORMDISPLAYEXTPROC>(
        e.getProcAddress("eglGetPlatformDisplayEXT"));
    e.queryDevices =
        reinterpret_cast<PFNEGLQUERYDEVICESEXTPROC>(e.getProcAddress("eglQueryDevicesEXT"));
    e.queryDeviceString = reinterpret_cast<PFNEGLQUERYDEVICESTRINGEXTPROC>(
        e.getProcAddress("eglQueryDeviceStringEXT"));
  }
  return e;
}

// Displays are per process; several Renderers may share one, so terminate on the last close.
std::map<EGLDisplay, int>& displayUsers() {
  static std::map<EGLDisplay, int> users;
  return users;
}

bool hasExtension(const char* list, const char* name) {
  if (!list)
    return false;
  const std::size_t n = std::strlen(name);
  for (const char* p = list; (p = std::strstr(p, name)); p += n)
    if ((p == list || p[-1] == ' ') && (p[n] == ' ' || p[n] == '\0'))
      return true;
  return false;
}

std::string eglErrorText(const Egl& e) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "EGL error 0x%04x", unsigned(e.getError()));
  return buf;
}

// Initialises a display; returns EGL_NO_DISPLAY and appends to why on failure.
EGLDisplay openDisplay(Egl& e, EGLenum platform, void* native, const char* name,
                       std::string& why) {
  EGLDisplay display = e.getPlatformDisplay(platform, native, nullptr);
  if (display == EGL_NO_DISPLAY) {
    why += std::string(name) + ": no display (" + eglErrorText(e) + "); ";
    return EGL_NO_DISPLAY;
  }
  EGLint major = 0, minor = 0;
  if (!e.initialize(display, &major, &minor)) {
    why += std::string(name) + ": eglInitialize failed (" + eglErrorText(e) + "); ";
    return EGL_NO_DISPLAY;
  }
  ++displayUsers()[display];
  return display;
}

void closeDisplay(Egl& e, EGLDisplay display) {
  auto it = displayUsers().find(display);
  if (it != displayUsers().end() && --it->second == 0) {
    displayUsers().erase(it);
    e.terminate(display);
  }
}

bool isSoftwareDevice(const Egl& e, EGLDeviceEXT d) {
  const char* ext = e.queryDeviceString ? e.queryDeviceString(d, EGL_EXTENSIONS) : nullptr;
  return hasExtension(ext, "EGL_MESA_device_software");
}

std::vector<EGLDeviceEXT> listDevices(const Egl& e) {
  EGLint count = 0;
  if (!e.queryDevices || !e.queryDevices(0, nullptr, &count) || count <= 0)
    return {};
  std::vector<EGLDeviceEXT> devices(static_cast<std::size_t>(count));
  if (!e.queryDevices(count, devices.data(), &count))
    return {};
  devices.resize(static_cast<std::size_t>(count));
  return devices;
}

bool hasHardwareDevice(const Egl& e) {
  for (EGLDeviceEXT d : listDevices(e))
    if (!isSoftwareDevice(e, d))
      return true;
  return false;
}

// Picks a hardware device if there is one, else the first (software) device.
EGLDisplay openDeviceDisplay(Egl& e, std::string& why) {
  if (!e.queryDevices || !e.getPlatformDisplay) {
    why += "device: EGL_EXT_device_enumeration not available; ";
    return EGL_NO_DISPLAY;
  }
  const std::vector<EGLDeviceEXT> devices = listDevices(e);
  if (devices.empty()) {
    why += "device: no EGL devices; ";
    return EGL_NO_DISPLAY;
  }
  std::vector<EGLDeviceEXT> ordered;
  for (EGLDeviceEXT d : devices)
    if (!isSoftwareDevice(e, d))
      ordered.push_back(d);
  for (EGLDeviceEXT d : devices)
    if (isSoftwareDevice(e, d))
      ordered.push_back(d);
  for (EGLDeviceEXT d : ordered) {
    EGLDisplay display = openDisplay(e, EGL_PLATFORM_DEVICE_EXT, d, "device", why);
    if (display != EGL_NO_DISPLAY)
      return display;
  }
  return EGL_NO_DISPLAY;
}

// Creates an OpenGL 3.3 core context, else an OpenGL ES 3 one.
EGLContext createContext(Egl& e, EGLDisplay display, bool preferGles, bool& outGles,
                         std::string& why) {
  const char* displayExt = e.queryString(display, EGL_EXTENSIONS);
  const bool noConfig = hasExtension(displayExt, "EGL_KHR_no_config_context") ||
                        hasExtension(displayExt, "EGL_MESA_configless_context");
  for (int attempt = 0; attempt < 2; ++attempt) {
    const bool gles = (attempt == 1) != preferGles;
    if (!e.bindApi(gles ? EGL_OPENGL_ES_API : EGL_OPENGL_API)) {
      why += gles ? "OpenGL ES API not supported; " : "desktop OpenGL API not supported; ";
      continue;
    }
    const EGLint renderable = gles ? EGL_OPENGL_ES3_BIT : EGL_OPENGL_BIT;
    EGLConfig config = nullptr;
    EGLint found = 0;
    // Rendering goes to an FBO, so any surface type (even none) will do.
    for (EGLint surfaceType : {EGLint(EGL_PBUFFER_BIT), EGLint(EGL_DONT_CARE)}) {
      const EGLint attribs[] = {EGL_SURFACE_TYPE, surfaceType, EGL_RED_SIZE, 8,
                                EGL_GREEN_SIZE,   8,           EGL_BLUE_SIZE, 8,
                                EGL_RENDERABLE_TYPE, renderable, EGL_NONE};
      if (e.chooseConfig(display, attribs, &config, 1, &found) && found > 0)
        break;
      found = 0;
    }
    if (found == 0 && !noConfig) {
      why += std::string(gles ? "GLES3" : "GL") + ": no matching EGLConfig; ";
      continue;
    }
    if (found == 0)
      config = nullptr; // EGL_NO_CONFIG_KHR
    const EGLint glAttribs[] = {EGL_CONTEXT_MAJOR_VERSION, 3, EGL_CONTEXT_MINOR_VERSION, 3,
                                EGL_CONTEXT_OPENGL_PROFILE_MASK,
                                EGL_CONTEXT_OPENGL_CORE_PROFILE_BIT, EGL_NONE};
    const EGLint esAttribs[] = {EGL_CONTEXT_MAJOR_VERSION, 3, EGL_NONE};
    EGLContext context = e.createContext(display, config, EGL_NO_CONTEXT,
                                         gles ? esAttribs : glAttribs);
    if (context != EGL_NO_CONTEXT) {
      outGles = gles;
      return context;
    }
    why += std::string(gles ? "GLES 3.0" : "GL 3.3 core") + " context: " + eglErrorText(e) +
           "; ";
  }
  return EGL_NO_CONTEXT;
}

} // namespace

EglContext::EglContext(EglPlatform platform, bool preferGles) {
  std::lock_guard<std::mutex> lock(eglMutex());
  Egl& e = egl();
  if (!e.loadError.empty())
    throw std::runtime_error("EGL: " + e.loadError);
  if (!e.getPlatformDisplay)
    throw std::runtime_error(std::string("EGL: ") + kEglLibrary +
                             " has no eglGetPlatformDisplayEXT (EGL_EXT_platform_base): " +
                             kPackages);
  const char* clientExt = e.queryString(EGL_NO_DISPLAY, EGL_EXTENSIONS);
  std::string why;
  auto trySurfaceless = [&] {
    if (!hasExtension(clientExt, "EGL_MESA_platform_surfaceless")) {
      why += "surfaceless: EGL_MESA_platform_surfaceless not offered (libegl-mesa0 missing?); ";
      return;
    }
    display_ = openDisplay(e, EGL_PLATFORM_SURFACELESS_MESA, nullptr, "surfaceless", why);
    if (display_ != EGL_NO_DISPLAY)
      platformName_ = "surfaceless";
  };
  auto tryDevice = [&] {
    display_ = openDeviceDisplay(e, why);
    if (display_ != EGL_NO_DISPLAY)
      platformName_ = "device";
  };
  // Auto: Mesa's surfaceless platform first (llvmpipe without a GPU), then the device
  // platform; but a hardware device goes first, since surfaceless Mesa on a machine with a
  // vendor GPU driver (NVIDIA) would render on the CPU.
  if (platform == EglPlatform::Device) {
    tryDevice();
  } else if (platform == EglPlatform::Surfaceless) {
    trySurfaceless();
  } else if (hasHardwareDevice(e)) {
    tryDevice();
    if (display_ == EGL_NO_DISPLAY)
      trySurfaceless();
  } else {
    trySurfaceless();
    if (display_ == EGL_NO_DISPLAY)
      tryDevice();
  }
  if (display_ == EGL_NO_DISPLAY)
    throw std::runtime_error("EGL: no display could be opened (" + why + "): " + kPackages);

  context_ = createContext(e, display_, preferGles, gles_, why);
  if (context_ == EGL_NO_CONTEXT) {
    closeDisplay(e, display_);
    throw std::runtime_error("EGL: no OpenGL 3.3 core or OpenGL ES 3 context on the " +
                             platformName_ + " platform (" + why +
                             "): install libgl1-mesa-dri (Mesa 20 or later) or a GPU driver");
  }
  if (!e.makeCurrent(display_, EGL_NO_SURFACE, EGL_NO_SURFACE, context_)) {
    const std::string err = eglErrorText(e);
    e.destroyContext(display_, context_);
    closeDisplay(e, display_);
    throw std::runtime_error("EGL: cannot make the context current without a surface (" + err +
                             "; EGL_KHR_surfaceless_context needed)");
  }

  // GL entry points: eglGetProcAddress serves core functions too with Mesa and glvnd
  // (EGL_KHR_get_all_proc_addresses); the GL library itself is the fallback.
  void* glLibrary = nullptr;
  std::string missing;
#define INCISE_GL_LOAD(type, name)                                                               \
  gl_.name = reinterpret_cast<type>(e.getProcAddress(#name));                                    \
  if (!gl_.name) {                                                                               \
    if (!glLibrary)                                                                              \
      glLibrary = dlopen(gles_ ? "libGLESv2.so.2" : "libOpenGL.so.0", RTLD_NOW | RTLD_LOCAL);    \
    if (!glLibrary && !gles_)                                                                    \
      glLibrary = dlopen("libGL.so.1", RTLD_NOW | RTLD_LOCAL);                                   \
    if (glLibrary)                                                                               \
      gl_.name = reinterpret_cast<type>(dlsym(glLibrary, #name));                                \
    if (!gl_.name)                                                                               \
      missing += std::string(" ") + #name;                                                       \
  }
  INCISE_GL_FUNCTIONS(INCISE_GL_LOAD)
#undef INCISE_GL_LOAD
  if (!missing.empty()) {
    e.makeCurrent(display_, EGL_NO_SURFACE, EGL_NO_SURFACE, EGL_NO_CONTEXT);
    e.destroyContext(display_, context_);
    closeDisplay(e, display_);
    throw std::runtime_error("EGL: GL entry points not found:" + missing +
                             "; install libopengl0 / libgles2 and libgl1-mesa-dri");
  }
}

EglContext::~EglContext() {
  std::lock_guard<std::mutex> lock(eglMutex());
  Egl& e = egl();
  if (e.getCurrentContext() == context_)
    e.makeCurrent(display_, EGL_NO_SURFACE, EGL_NO_SURFACE, EGL_NO_CONTEXT);
  e.destroyContext(display_, context_);
  closeDisplay(e, display_);
}

void EglContext::makeCurrent() {
  Egl& e = egl(); // loaded by the constructor; no lock needed to read the table
  if (e.getCurrentContext() == context_)
    return;
  if (!e.makeCurrent(display_, EGL_NO_SURFACE, EGL_NO_SURFACE, context_))
    throw std::runtime_error("EGL: eglMakeCurrent failed (" + eglErrorText(e) +
                             "); a context can be current on one thread only");
}

} // namespace detail

bool eglAvailable(std::string* whyNot) {
  std::lock_guard<std::mutex> lock(detail::eglMutex());
  const detail::Egl& e = detail::egl();
  if (!e.loadError.empty()) {
    if (whyNot)
      *whyNot = e.loadError;
    return false;
  }
  return true;
}

} // namespace incise::render
