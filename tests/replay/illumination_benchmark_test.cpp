// The hard-light benchmark (issue 25): its config parses, and its stills are
// reproducible from it (the same seed gives identical images, another seed
// other noise), with the light where the config puts it.
#include "facestream/replay/illumination_benchmark.h"

#include <fstream>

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

IlluminationBenchmarkConfig shipped_benchmark() {
  const ConfigNode root = ConfigNode::load_file(project_config_dir() / "eval-illumination.yaml");
  return IlluminationBenchmarkConfig::from_config(root.child("illumination").child("benchmark"));
}

// The render-trained rows must never have seen a benchmark face: (1) the
// shipped training renders (hard-light and key-light) hold all three out; (2) the live
// model's renders (configs/aam-training-renders.yaml) draw identities 1 and 4
// and persons 3 and 14, and are rejected, naming the key and the face; (3) a
// split that merely forgets to hold a face out is rejected too.
TEST(IlluminationBenchmark, RenderTrainingSplitMustHoldTheBenchmarkFacesOut) {
  const IlluminationBenchmarkConfig bench = shipped_benchmark();
  const AamRenderConfig hard = AamRenderConfig::load(project_config_dir() / "aam-training-renders-hard-light.yaml");
  EXPECT_NO_THROW(require_split_excludes_benchmark_faces(bench, hard, "hard-light.yaml"));
  EXPECT_GT(hard.lighting.hard.fraction, 0.0);
  const AamRenderConfig key = AamRenderConfig::load(project_config_dir() / "aam-training-renders-key-light.yaml");
  EXPECT_NO_THROW(require_split_excludes_benchmark_faces(bench, key, "key-light.yaml"));
  EXPECT_EQ(key.lighting.hard.fraction, 0.0);
  const AamRenderConfig live = AamRenderConfig::load(project_config_dir() / "aam-training-renders.yaml");
  EXPECT_FACESTREAM_ERROR(require_split_excludes_benchmark_faces(bench, live, "live.yaml"), ErrorCode::kConfig,
                          "live.yaml: aam_renders.split.train_identities draws ICT identity 1");
  AamRenderConfig persons = hard;
  persons.split.train_imm_persons.push_back(14);
  EXPECT_FACESTREAM_ERROR(require_split_excludes_benchmark_faces(bench, persons, "p.yaml"), ErrorCode::kConfig,
                          "draws IMM person 14, whose photo 14-1f");
  AamRenderConfig forgot = hard;
  forgot.split.held_out_imm_persons = {1};
  EXPECT_FACESTREAM_ERROR(require_split_excludes_benchmark_faces(bench, forgot, "f.yaml"), ErrorCode::kConfig,
                          "held_out_imm_persons must list IMM person 3");
}

// What was rendered is checked too (a renders directory made with another
// config): renders.csv rows naming a benchmark face's identity or IMM person
// are an error naming the render; a clean manifest gives its images.
// The validation benchmark, where settings are chosen, must share no face
// with the evaluation one (neither identity nor IMM person), and the
// training renders must hold its faces out as well.
TEST(IlluminationBenchmark, ValidationBenchmarkSharesNoFaceWithTheEvaluation) {
  const IlluminationBenchmarkConfig bench = shipped_benchmark();
  const ConfigNode root = ConfigNode::load_file(project_config_dir() / "eval-illumination-validation.yaml");
  const IlluminationBenchmarkConfig validation = IlluminationBenchmarkConfig::from_config(root.child("illumination").child("benchmark"));
  ASSERT_FALSE(validation.faces.empty());
  for (const auto& v : validation.faces)
    for (const auto& e : bench.faces) {
      EXPECT_NE(v.ict_identity, e.ict_identity);
      EXPECT_NE(benchmark_face_imm_person(v), benchmark_face_imm_person(e)) << v.imm_image << " " << e.imm_image;
    }
  const AamRenderConfig key = AamRenderConfig::load(project_config_dir() / "aam-training-renders-key-light.yaml");
  EXPECT_NO_THROW(require_split_excludes_benchmark_faces(validation, key, "key-light.yaml"));
}

TEST(IlluminationBenchmark, RendersShowingABenchmarkFaceAreRejected) {
  const IlluminationBenchmarkConfig bench = shipped_benchmark();
  const auto dir = test::temp_dir("illumination_renders_csv");
  const auto write = [&](const std::string& rows) {
    std::ofstream(dir / "renders.csv") << "image,imm_image,identity,identity_weight,yaw_deg\n" << rows;
  };
  write("00000.png,02-1m,0,1.5,3.0\n00001.png,30-1m,6,-2.0,1.0\n");
  EXPECT_EQ(require_renders_exclude_benchmark_faces(bench, dir), (std::vector<std::string>{"00000.png", "00001.png"}));
  write("00000.png,02-1m,0,1.5,3.0\n00001.png,14-1f,6,-2.0,1.0\n");
  EXPECT_FACESTREAM_ERROR(require_renders_exclude_benchmark_faces(bench, dir), ErrorCode::kData,
                          "render 00001.png is coloured from 14-1f");
  write("00000.png,02-1m,4,1.5,3.0\n");
  EXPECT_FACESTREAM_ERROR(require_renders_exclude_benchmark_faces(bench, dir), ErrorCode::kData,
                          "render 00000.png shows ICT identity 4");
  write("00000.png\n");
  EXPECT_FACESTREAM_ERROR(require_renders_exclude_benchmark_faces(bench, dir), ErrorCode::kFormat, "line 2");
  EXPECT_FACESTREAM_ERROR(require_renders_exclude_benchmark_faces(bench, dir / "absent"), ErrorCode::kIo, "renders.csv");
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
