// Headless EGL contexts: no display, no environment, errors that name what
// was tried.
#include "facestream/gpu/egl_context.h"

#include <cstdlib>
#include <memory>

#define GL_GLEXT_PROTOTYPES 1
#include <GL/glcorearb.h>
#include <gtest/gtest.h>

#include "test_support.h"

namespace facestream {
namespace {

// No X server and no DISPLAY: the headless path must not care.
TEST(EglContext, HeadlessWorksWithoutAnyDisplay) {
  unsetenv("DISPLAY");
  unsetenv("WAYLAND_DISPLAY");
  const EglContext context;
  const GlInfo& info = context.info();
  EXPECT_FALSE(info.gl_renderer.empty());
  EXPECT_EQ(info.gl_version.rfind("4.", 0), 0u) << info.gl_version;  // desktop GL 4.5 core
  EXPECT_TRUE(info.platform == "EGL surfaceless" || info.platform.rfind("EGL device #", 0) == 0) << info.platform;
  std::printf("[gpu] %s on %s (%s, %s)\n", info.gl_renderer.c_str(), info.platform.c_str(), info.gl_version.c_str(),
              info.device.c_str());
}

TEST(EglContext, TwoContextsCoexistAndSwitch) {
  const EglContext first;
  const EglContext second;
  first.make_current();
  second.make_current();
  EXPECT_EQ(first.info().gl_renderer, second.info().gl_renderer);
}

TEST(EglContext, OneContextEndingLeavesTheOtherWorking) {
  // Both contexts share the process's one EGLDisplay for the device: the
  // first one's end must not terminate it under the second (a render worker
  // outliving a probe context, two pipelines in one process).
  auto first = std::make_unique<EglContext>();
  const EglContext second;
  first->make_current();  // the second is current nowhere when the first ends
  first.reset();
  second.make_current();
  glClearColor(0.25f, 0.5f, 0.75f, 1.0f);
  GLuint texture = 0, framebuffer = 0;
  glGenTextures(1, &texture);
  glBindTexture(GL_TEXTURE_2D, texture);
  glTexStorage2D(GL_TEXTURE_2D, 1, GL_RGBA8, 4, 4);
  glGenFramebuffers(1, &framebuffer);
  glBindFramebuffer(GL_FRAMEBUFFER, framebuffer);
  glFramebufferTexture2D(GL_FRAMEBUFFER, GL_COLOR_ATTACHMENT0, GL_TEXTURE_2D, texture, 0);
  ASSERT_EQ(glCheckFramebufferStatus(GL_FRAMEBUFFER), static_cast<GLenum>(GL_FRAMEBUFFER_COMPLETE));
  glClear(GL_COLOR_BUFFER_BIT);
  unsigned char pixel[4] = {0, 0, 0, 0};
  glReadPixels(1, 1, 1, 1, GL_RGBA, GL_UNSIGNED_BYTE, pixel);
  EXPECT_EQ(glGetError(), static_cast<GLenum>(GL_NO_ERROR));
  EXPECT_NEAR(pixel[0], 64, 1);
  EXPECT_NEAR(pixel[1], 128, 1);
  EXPECT_NEAR(pixel[2], 191, 1);
  glDeleteFramebuffers(1, &framebuffer);
  glDeleteTextures(1, &texture);
}

TEST(EglContext, DeviceIndexPastTheEndListsTheDevices) {
  const std::vector<EglDeviceInfo> devices = list_egl_devices();
  if (devices.empty()) GTEST_SKIP() << "this EGL has no device enumeration (EGL_EXT_device_enumeration)";
  HeadlessOptions options;
  options.device_index = static_cast<int>(devices.size()) + 3;
  EXPECT_FACESTREAM_ERROR(EglContext{options}, ErrorCode::kGpu, "device(s) exist");
}

}  // namespace
}  // namespace facestream
