// The hard-light benchmark (issue 25): its config parses, and its stills are
// reproducible from it (the same seed gives identical images, another seed
// other noise), with the light where the config puts it.
#include "facestream/replay/illumination_benchmark.h"

#include <gtest/gtest.h>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include "facestream/gpu/egl_context.h"
#include "test_support.h"

namespace facestream {
namespace {

IlluminationBenchmarkConfig tiny(std::uint64_t seed) {
  const ConfigNode root = ConfigNode::load_file(project_config_dir() / "eval-illumination.yaml");
  IlluminationBenchmarkConfig c = IlluminationBenchmarkConfig::from_config(root.child("illumination").child("benchmark"));
  c.seed = seed;
  c.azimuths_deg = {-90.0};   // light from the face's right: the image's left half lit
  c.elevations_deg = {0.0};
  c.faces.resize(1);
  c.view_count = 1;
  c.width_px = 160;
  c.height_px = 120;
  c.points = 20000;
  c.texture_px = 256;
  return c;
}

std::vector<IlluminationStill> render(const IlluminationBenchmarkConfig& c) {
  std::vector<IlluminationStill> out;
  render_illumination_benchmark(c, test::data_root(), [&](IlluminationStill&& s) { out.push_back(std::move(s)); });
  return out;
}

bool has_gl() {
  try {
    const EglContext context;
    return true;
  } catch (const Error& e) {
    if (e.code() != ErrorCode::kGpu) throw;
    return false;
  }
}

TEST(IlluminationBenchmark, ShippedConfigParses) {
  const ConfigNode root = ConfigNode::load_file(project_config_dir() / "eval-illumination.yaml");
  const auto c = IlluminationBenchmarkConfig::from_config(root.child("illumination").child("benchmark"));
  EXPECT_EQ(c.azimuths_deg.size() * c.elevations_deg.size() * c.faces.size() * static_cast<std::size_t>(c.view_count), 405u);
  const ConfigNode bad = ConfigNode::parse("b:\n  elevations_deg: [100]\n", "eval-illumination.yaml");
  EXPECT_FACESTREAM_ERROR(IlluminationBenchmarkConfig::from_config(bad.child("b")), ErrorCode::kConfig, "elevations_deg");
}

TEST(IlluminationBenchmark, LightDirectionFollowsAzimuthAndElevation) {
  EXPECT_NEAR(light_direction(0, 0).z, 1.0, 1e-12);
  EXPECT_NEAR(light_direction(90, 0).x, 1.0, 1e-12);
  EXPECT_NEAR(light_direction(-130, 90).y, 1.0, 1e-12);
}

// (1) Same seed: bit-identical images. (2) Another seed: other sensor noise.
// (3) The reference light comes first, then the grid. (4) Light from the
// face's right (azimuth -90) lights the image's left half of the face more.
TEST(IlluminationBenchmark, SameSeedGivesIdenticalImages) {
  (void)FACESTREAM_REQUIRE_DATASET("ict-facekit");
  (void)FACESTREAM_REQUIRE_DATASET("imm");
  if (!has_gl()) GTEST_SKIP() << "no EGL/GL context on this machine";
  const auto a = render(tiny(5)), b = render(tiny(5)), c = render(tiny(6));
  ASSERT_EQ(a.size(), 2u);  // reference + one grid light, one view
  ASSERT_EQ(b.size(), a.size());
  EXPECT_TRUE(a[0].reference);
  EXPECT_FALSE(a[1].reference);
  EXPECT_EQ(a[1].azimuth_deg, -90.0);
  for (std::size_t i = 0; i < a.size(); ++i) {
    EXPECT_EQ(cv::norm(a[i].image, b[i].image, cv::NORM_INF), 0.0) << "still " << i;
    EXPECT_GT(cv::norm(a[i].image, c[i].image, cv::NORM_L1), 0.0) << "still " << i;
    EXPECT_EQ(a[i].landmarks_px.size(), 68u);
  }
  // The face's right half is the image's left; compare the mean grey of the
  // two halves of the landmark box (nose tip, iBUG 30, splits them).
  const IlluminationStill& side = a[1];
  cv::Mat gray;
  cv::cvtColor(side.image, gray, cv::COLOR_BGR2GRAY);
  const int nose = static_cast<int>(side.landmarks_px[30].x), top = static_cast<int>(side.landmarks_px[19].y);
  const int bottom = static_cast<int>(side.landmarks_px[8].y), width = static_cast<int>(side.landmarks_px[16].x - side.landmarks_px[0].x) / 2;
  const double left = cv::mean(gray(cv::Rect(nose - width, top, width, bottom - top)))[0];
  const double right = cv::mean(gray(cv::Rect(nose, top, width, bottom - top)))[0];
  EXPECT_GT(left, 2.0 * right) << "lit half " << left << ", shadowed half " << right;
}

}  // namespace
}  // namespace facestream
