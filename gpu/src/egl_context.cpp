// Headless EGL contexts: EGL_EXT_platform_device first, then
// EGL_MESA_platform_surfaceless. Nothing here reads the environment.
#include "facestream/gpu/egl_context.h"

#define GL_GLEXT_PROTOTYPES 1
#include <GL/glcorearb.h>

#include <algorithm>
#include <cstring>
#include <sstream>
#include <vector>

#include <fmt/format.h>

#include "egl_common.h"
#include "facestream/core/error.h"

namespace facestream {

namespace egl {

std::string error_name(EGLint code) {
  switch (code) {
#define FACESTREAM_EGL_ERROR(name) \
  case name: return #name;
    FACESTREAM_EGL_ERROR(EGL_SUCCESS)
    FACESTREAM_EGL_ERROR(EGL_NOT_INITIALIZED)
    FACESTREAM_EGL_ERROR(EGL_BAD_ACCESS)
    FACESTREAM_EGL_ERROR(EGL_BAD_ALLOC)
    FACESTREAM_EGL_ERROR(EGL_BAD_ATTRIBUTE)
    FACESTREAM_EGL_ERROR(EGL_BAD_CONFIG)
    FACESTREAM_EGL_ERROR(EGL_BAD_CONTEXT)
    FACESTREAM_EGL_ERROR(EGL_BAD_CURRENT_SURFACE)
    FACESTREAM_EGL_ERROR(EGL_BAD_DISPLAY)
    FACESTREAM_EGL_ERROR(EGL_BAD_MATCH)
    FACESTREAM_EGL_ERROR(EGL_BAD_NATIVE_PIXMAP)
    FACESTREAM_EGL_ERROR(EGL_BAD_NATIVE_WINDOW)
    FACESTREAM_EGL_ERROR(EGL_BAD_PARAMETER)
    FACESTREAM_EGL_ERROR(EGL_BAD_SURFACE)
    FACESTREAM_EGL_ERROR(EGL_CONTEXT_LOST)
    FACESTREAM_EGL_ERROR(EGL_BAD_DEVICE_EXT)
#undef FACESTREAM_EGL_ERROR
    default: return fmt::format("0x{:04X}", code);
  }
}

std::string failure(std::string_view what) { return fmt::format("{} failed: {}", what, error_name(eglGetError())); }

bool has_extension(const char* extensions, std::string_view name) {
  if (extensions == nullptr) return false;
  std::string_view list(extensions);
  while (!list.empty()) {
    const std::size_t end = std::min(list.find(' '), list.size());
    if (list.substr(0, end) == name) return true;
    list.remove_prefix(std::min(end + 1, list.size()));
  }
  return false;
}

EGLContext create_gl45_context(EGLDisplay display, EGLint surface_type, bool debug, EGLConfig* config_out,
                               std::string& error) {
  if (eglBindAPI(EGL_OPENGL_API) != EGL_TRUE) {
    error = failure("eglBindAPI(EGL_OPENGL_API)");
    return EGL_NO_CONTEXT;
  }
  const EGLint config_attributes[] = {EGL_SURFACE_TYPE, surface_type, EGL_RENDERABLE_TYPE, EGL_OPENGL_BIT,
                                      EGL_RED_SIZE, 8, EGL_GREEN_SIZE, 8, EGL_BLUE_SIZE, 8,
                                      EGL_DEPTH_SIZE, surface_type == EGL_WINDOW_BIT ? 24 : 0, EGL_NONE};
  EGLConfig config = nullptr;
  EGLint count = 0;
  if (eglChooseConfig(display, config_attributes, &config, 1, &count) != EGL_TRUE) {
    error = failure("eglChooseConfig(RGB8, desktop GL)");
    return EGL_NO_CONTEXT;
  }
  if (count == 0) {
    // Surfaceless displays may offer no config at all; EGL_KHR_no_config_context
    // lets a context exist without one (we only render into FBOs).
    if (!has_extension(eglQueryString(display, EGL_EXTENSIONS), "EGL_KHR_no_config_context")) {
      error = "eglChooseConfig(RGB8, desktop GL) found no matching config";
      return EGL_NO_CONTEXT;
    }
    config = EGL_NO_CONFIG_KHR;
  }
  const EGLint context_attributes[] = {EGL_CONTEXT_MAJOR_VERSION, 4,
                                       EGL_CONTEXT_MINOR_VERSION, 5,
                                       EGL_CONTEXT_OPENGL_PROFILE_MASK, EGL_CONTEXT_OPENGL_CORE_PROFILE_BIT,
                                       EGL_CONTEXT_OPENGL_DEBUG, debug ? EGL_TRUE : EGL_FALSE,
                                       EGL_NONE};
  EGLContext context = eglCreateContext(display, config, EGL_NO_CONTEXT, context_attributes);
  if (context == EGL_NO_CONTEXT) {
    error = failure("eglCreateContext(OpenGL 4.5 core)");
    return EGL_NO_CONTEXT;
  }
  if (config_out) *config_out = config;
  return context;
}

void read_gl_strings(GlInfo& info) {
  auto text = [](GLenum name) {
    const GLubyte* s = glGetString(name);
    return s ? std::string(reinterpret_cast<const char*>(s)) : std::string();
  };
  info.gl_vendor = text(GL_VENDOR);
  info.gl_renderer = text(GL_RENDERER);
  info.gl_version = text(GL_VERSION);
  info.glsl_version = text(GL_SHADING_LANGUAGE_VERSION);
  GLint count = 0;
  glGetIntegerv(GL_NUM_EXTENSIONS, &count);
  info.gl_extensions.clear();
  for (GLint i = 0; i < count; ++i) {
    const GLubyte* s = glGetStringi(GL_EXTENSIONS, static_cast<GLuint>(i));
    if (s) info.gl_extensions.emplace_back(reinterpret_cast<const char*>(s));
  }
  auto has = [&](std::string_view name) {
    return std::find(info.gl_extensions.begin(), info.gl_extensions.end(), name) != info.gl_extensions.end();
  };
  info.shader_int64 = has("GL_ARB_gpu_shader_int64");
  info.shader_atomic_int64 = has("GL_NV_shader_atomic_int64");
  const std::string& r = info.gl_renderer;
  info.software = r.find("llvmpipe") != std::string::npos || r.find("softpipe") != std::string::npos ||
                  r.find("swrast") != std::string::npos || r.find("SwiftShader") != std::string::npos;
}

}  // namespace egl

namespace {

struct DeviceEntryPoints {
  PFNEGLQUERYDEVICESEXTPROC query_devices = nullptr;
  PFNEGLQUERYDEVICESTRINGEXTPROC query_device_string = nullptr;
  PFNEGLGETPLATFORMDISPLAYEXTPROC get_platform_display = nullptr;
};

DeviceEntryPoints load_device_entry_points() {
  DeviceEntryPoints p;
  const char* client = eglQueryString(EGL_NO_DISPLAY, EGL_EXTENSIONS);
  if (!egl::has_extension(client, "EGL_EXT_platform_base")) return p;
  p.get_platform_display =
      reinterpret_cast<PFNEGLGETPLATFORMDISPLAYEXTPROC>(eglGetProcAddress("eglGetPlatformDisplayEXT"));
  if (egl::has_extension(client, "EGL_EXT_device_enumeration") || egl::has_extension(client, "EGL_EXT_device_base")) {
    p.query_devices = reinterpret_cast<PFNEGLQUERYDEVICESEXTPROC>(eglGetProcAddress("eglQueryDevicesEXT"));
    p.query_device_string =
        reinterpret_cast<PFNEGLQUERYDEVICESTRINGEXTPROC>(eglGetProcAddress("eglQueryDeviceStringEXT"));
  }
  return p;
}

std::vector<EGLDeviceEXT> query_devices(const DeviceEntryPoints& p) {
  if (!p.query_devices) return {};
  EGLint count = 0;
  if (p.query_devices(0, nullptr, &count) != EGL_TRUE || count <= 0) return {};
  std::vector<EGLDeviceEXT> devices(static_cast<std::size_t>(count));
  if (p.query_devices(count, devices.data(), &count) != EGL_TRUE) return {};
  devices.resize(static_cast<std::size_t>(count));
  return devices;
}

EglDeviceInfo describe(const DeviceEntryPoints& p, EGLDeviceEXT device, int index) {
  EglDeviceInfo info;
  info.index = index;
  const char* extensions = p.query_device_string ? p.query_device_string(device, EGL_EXTENSIONS) : nullptr;
  info.software = egl::has_extension(extensions, "EGL_MESA_device_software");
  if (egl::has_extension(extensions, "EGL_EXT_device_persistent_id") ||
      egl::has_extension(extensions, "EGL_EXT_device_query_name")) {
    if (const char* name = p.query_device_string(device, EGL_RENDERER_EXT)) info.name = name;
  }
  if (info.name.empty() && egl::has_extension(extensions, "EGL_EXT_device_drm")) {
    if (const char* node = p.query_device_string(device, EGL_DRM_DEVICE_FILE_EXT)) info.name = node;
  }
  if (info.name.empty() && info.software) info.name = "software rasteriser";
  eglGetError();  // a refused optional query must not leak into later error reports
  return info;
}

}  // namespace

std::vector<EglDeviceInfo> list_egl_devices() {
  const DeviceEntryPoints p = load_device_entry_points();
  std::vector<EglDeviceInfo> out;
  const std::vector<EGLDeviceEXT> devices = query_devices(p);
  for (std::size_t i = 0; i < devices.size(); ++i) out.push_back(describe(p, devices[i], static_cast<int>(i)));
  return out;
}

namespace {

/// eglGetPlatformDisplayEXT attributes: with EGL_KHR_display_reference, a
/// display whose eglInitialize / eglTerminate calls are counted, so that one
/// context's end terminates it only when it was the last user.
std::vector<EGLint> display_attributes(bool counted) {
  if (counted) return {EGL_TRACK_REFERENCES_KHR, EGL_TRUE, EGL_NONE};
  return {EGL_NONE};
}

bool counts_display_references() {
  return egl::has_extension(eglQueryString(EGL_NO_DISPLAY, EGL_EXTENSIONS), "EGL_KHR_display_reference");
}

}  // namespace

struct EglContext::State {
  EGLDisplay display = EGL_NO_DISPLAY;
  EGLContext context = EGL_NO_CONTEXT;
  GlInfo info;
  /// Whether eglTerminate may be called: only on a display that counts its
  /// references. The display of a device (or the surfaceless platform) is
  /// one handle for the whole process, and an uncounted eglTerminate ends
  /// it for every other context on it (their next eglMakeCurrent fails with
  /// EGL_BAD_DISPLAY). Uncounted, it stays initialised until EGL's own
  /// clean-up at process exit, and the next context reuses it.
  bool counted = false;

  ~State() {
    if (display == EGL_NO_DISPLAY) return;
    if (eglGetCurrentContext() == context) eglMakeCurrent(display, EGL_NO_SURFACE, EGL_NO_SURFACE, EGL_NO_CONTEXT);
    if (context != EGL_NO_CONTEXT) eglDestroyContext(display, context);
    release(display);
  }

  void release(EGLDisplay d) const {
    if (counted) eglTerminate(d);
  }

  // Initialises `candidate`, creates the context and makes it current.
  // Returns false with `error` set (and nothing left open) on failure.
  bool try_display(EGLDisplay candidate, bool debug, std::string& error) {
    if (candidate == EGL_NO_DISPLAY) {
      error = egl::failure("eglGetPlatformDisplayEXT");
      return false;
    }
    EGLint major = 0, minor = 0;
    if (eglInitialize(candidate, &major, &minor) != EGL_TRUE) {
      error = egl::failure("eglInitialize");
      return false;
    }
    EGLContext created = egl::create_gl45_context(candidate, EGL_PBUFFER_BIT, debug, nullptr, error);
    if (created == EGL_NO_CONTEXT) {
      // Device displays of some drivers offer no pbuffer configs; a
      // config-less context still renders into FBOs.
      std::string retry_error;
      created = egl::create_gl45_context(candidate, 0, debug, nullptr, retry_error);
      if (created == EGL_NO_CONTEXT) {
        error += "; without a config: " + retry_error;
        release(candidate);
        return false;
      }
    }
    // EGL_KHR_surfaceless_context: current without any surface.
    if (eglMakeCurrent(candidate, EGL_NO_SURFACE, EGL_NO_SURFACE, created) != EGL_TRUE) {
      error = egl::failure("eglMakeCurrent(no surface)");
      eglDestroyContext(candidate, created);
      release(candidate);
      return false;
    }
    display = candidate;
    context = created;
    info.egl_version = eglQueryString(display, EGL_VERSION);
    info.egl_vendor = eglQueryString(display, EGL_VENDOR);
    egl::read_gl_strings(info);
    return true;
  }
};

EglContext::EglContext(const HeadlessOptions& options) : state_(std::make_unique<State>()) {
  const DeviceEntryPoints p = load_device_entry_points();
  state_->counted = counts_display_references();
  const std::vector<EGLint> attributes = display_attributes(state_->counted);
  std::vector<std::string> attempts;
  const std::vector<EGLDeviceEXT> devices = query_devices(p);
  if (!devices.empty() && p.get_platform_display) {
    std::vector<EglDeviceInfo> described;
    for (std::size_t i = 0; i < devices.size(); ++i) described.push_back(describe(p, devices[i], static_cast<int>(i)));
    int index = options.device_index;
    if (index < 0) {
      const auto hardware = std::find_if(described.begin(), described.end(), [](const auto& d) { return !d.software; });
      index = hardware != described.end() ? hardware->index : 0;
    }
    if (index >= static_cast<int>(devices.size())) {
      std::string list;
      for (const auto& d : described)
        list += fmt::format("{}#{} {}{}", list.empty() ? "" : ", ", d.index, d.name, d.software ? " (software)" : "");
      fail(ErrorCode::kGpu, "EGL device #{} requested but only {} device(s) exist: {}", options.device_index,
           devices.size(), list);
    }
    const auto& chosen = described[static_cast<std::size_t>(index)];
    std::string error;
    const EGLDisplay display =
        p.get_platform_display(EGL_PLATFORM_DEVICE_EXT, devices[static_cast<std::size_t>(index)], attributes.data());
    if (state_->try_display(display, options.debug, error)) {
      state_->info.platform = fmt::format("EGL device #{}", index);
      state_->info.device = chosen.name;
      return;
    }
    attempts.push_back(fmt::format("EGL device #{} ({}): {}", index, chosen.name, error));
    if (options.device_index >= 0)  // an explicit choice must not silently become another device
      fail(ErrorCode::kGpu, "cannot create a headless OpenGL 4.5 context: {}", attempts.back());
  } else {
    attempts.emplace_back("EGL_EXT_platform_device: not offered by this EGL (no device enumeration)");
  }
  const char* client = eglQueryString(EGL_NO_DISPLAY, EGL_EXTENSIONS);
  if (p.get_platform_display && egl::has_extension(client, "EGL_MESA_platform_surfaceless")) {
    std::string error;
    const EGLDisplay display = p.get_platform_display(EGL_PLATFORM_SURFACELESS_MESA, EGL_DEFAULT_DISPLAY, attributes.data());
    if (state_->try_display(display, options.debug, error)) {
      state_->info.platform = "EGL surfaceless";
      return;
    }
    attempts.push_back("EGL surfaceless: " + error);
  } else {
    attempts.emplace_back("EGL_MESA_platform_surfaceless: not offered by this EGL");
  }
  std::string joined;
  for (const auto& a : attempts) joined += (joined.empty() ? "" : "; ") + a;
  fail(ErrorCode::kGpu, "cannot create a headless OpenGL 4.5 context: {}", joined);
}

EglContext::~EglContext() = default;
EglContext::EglContext(EglContext&&) noexcept = default;
EglContext& EglContext::operator=(EglContext&&) noexcept = default;

void EglContext::make_current() const {
  if (eglMakeCurrent(state_->display, EGL_NO_SURFACE, EGL_NO_SURFACE, state_->context) != EGL_TRUE)
    fail(ErrorCode::kGpu, "{}", egl::failure("eglMakeCurrent(headless context)"));
}

const GlInfo& EglContext::info() const noexcept { return state_->info; }

}  // namespace facestream
