// X11 windows: a clear error without a display, and a real window under a
// private Xvfb whose screenshot shows the rendered frame.
#include <fcntl.h>

#include <cstdlib>
#include <filesystem>
#include <string>

#include <gtest/gtest.h>

#include "facestream/gpu/egl_context.h"
#include "facestream/gpu/splat_renderer.h"
#include "private_xvfb.h"
#include "test_scenes.h"
#include "test_support.h"

namespace facestream {
namespace {

using test::find_in_path;
using test::PrivateXvfb;

TEST(EglWindow, WithoutADisplayTheErrorSaysSo) {
  unsetenv("DISPLAY");
  WindowOptions options;
  EXPECT_FACESTREAM_ERROR(EglWindow{options}, ErrorCode::kGpu, "no X display (DISPLAY is not set");
}

TEST(EglWindow, UnreachableDisplayIsNamed) {
  WindowOptions options;
  options.display = ":987";
  EXPECT_FACESTREAM_ERROR(EglWindow{options}, ErrorCode::kGpu, "XOpenDisplay(':987')");
}

// Renders a lit sphere into a window under Xvfb and reads the window back
// from the X server: the middle shows the sphere, the corner the background.
TEST(EglWindow, ShowsTheRenderedFrameUnderXvfb) {
  const auto xvfb = find_in_path("Xvfb");
  if (!xvfb) GTEST_SKIP() << "Xvfb is not installed (Debian package xvfb): cannot test windows";
  PrivateXvfb server(*xvfb);
  ASSERT_FALSE(server.display().empty()) << "Xvfb did not report a display number";
  WindowOptions options;
  options.width = 200;
  options.height = 160;
  options.display = server.display();
  EglWindow window(options);
  EXPECT_EQ(window.info().platform, "EGL X11");
  RenderConfig config;
  config.output.clear_color_rgb = {0, 0, 255};
  SplatRenderer renderer(config, window.info());
  renderer.upload(test::fibonacci_sphere(5000, 0.1f));
  PinholeCamera camera = test::camera_on_z_axis(0.5, 160, 250.0);
  camera.width = 200;
  camera.cx = 99.5;
  renderer.render(camera, SplatMethod::kSplat);
  renderer.blit_to_window(window.width(), window.height());
  window.swap_buffers();
  renderer.finish();
  const std::vector<std::uint8_t> rgb = window.screenshot_rgb();
  ASSERT_EQ(rgb.size(), 200u * 160u * 3u);
  const std::uint8_t* corner = &rgb[(5 * 200 + 5) * 3];
  const std::uint8_t* middle = &rgb[(80 * 200 + 100) * 3];
  EXPECT_EQ(corner[0], 0);
  EXPECT_EQ(corner[2], 255);
  EXPECT_GT(middle[0], 100);  // sphere colour (180, 140, 120), lit
  EXPECT_LT(middle[2], 200);
  const WindowEvents events = window.poll_events();
  EXPECT_FALSE(events.close_requested);
  EXPECT_EQ(events.width, 200);
}

}  // namespace
}  // namespace facestream
