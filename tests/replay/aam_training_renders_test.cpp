// Tests of the AAM training renders: the shipped split keeps every test face
// out of training, a split that leaks is rejected naming the key, and the
// renders are 68-point .pts + PNG pairs, the same for the same seed.
#include "facestream/replay/aam_training_renders.h"

#include <algorithm>
#include <fstream>
#include <sstream>
#include <string>

#include <gtest/gtest.h>

#include "facestream/aam/landmarks.h"
#include "facestream/gpu/egl_context.h"
#include "test_support.h"

namespace facestream {
namespace {

bool contains(const std::vector<int>& v, int x) { return std::find(v.begin(), v.end(), x) != v.end(); }

// "33-1m" → 33.
int imm_person(const std::string& imm_image) { return std::stoi(imm_image.substr(0, 2)); }

std::string file_text(const std::filesystem::path& file) {
  std::ifstream in(file, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

// The two test rigs' faces (configs/rig-2cam.yaml, configs/rig-4cam-wide.yaml)
// are neither drawn nor drawable: their identity and IMM person are outside
// the training lists and inside the held-out ones (the generic face, -1,
// is never a training identity).
TEST(AamRenderConfig, ShippedSplitKeepsTheTestFacesOut) {
  const AamRenderConfig c = AamRenderConfig::load(project_config_dir() / "aam-training-renders.yaml");
  EXPECT_EQ(c.count, 400);
  for (const char* rig : {"rig-2cam.yaml", "rig-4cam-wide.yaml"}) {
    const RigConfig test_rig = RigConfig::load(project_config_dir() / rig);
    const int person = imm_person(test_rig.face.imm_image);
    EXPECT_FALSE(contains(c.split.train_imm_persons, person)) << rig << ": IMM person " << person;
    EXPECT_TRUE(contains(c.split.held_out_imm_persons, person)) << rig << ": IMM person " << person;
    EXPECT_FALSE(contains(c.split.train_identities, test_rig.face.identity)) << rig;
    if (test_rig.face.identity >= 0) {
      EXPECT_TRUE(contains(c.split.held_out_identities, test_rig.face.identity)) << rig;
    }
  }
}

TEST(AamRenderConfig, RejectsALeakingSplitAndRigAnimationNamingTheKey) {
  const char* leak = "aam_renders: {split: {train_identities: [0, 7], held_out_identities: [7, 8, 9]}}\nrig: {cameras: {layout: ring, count: 1}}";
  EXPECT_FACESTREAM_ERROR(AamRenderConfig::from_config(ConfigNode::parse(leak, "r.yaml")), ErrorCode::kConfig,
                          "aam_renders.split.train_identities: ICT identity 7 is also held out");
  const char* person = "aam_renders: {split: {train_imm_persons: [2, 33]}}\nrig: {cameras: {layout: ring, count: 1}}";
  EXPECT_FACESTREAM_ERROR(AamRenderConfig::from_config(ConfigNode::parse(person, "r.yaml")), ErrorCode::kConfig,
                          "IMM person 33 is also held out");
  const char* motion = "aam_renders: {}\nrig: {cameras: {layout: ring, count: 1}, motion: {yaw_deg: 10}}";
  EXPECT_FACESTREAM_ERROR(AamRenderConfig::from_config(ConfigNode::parse(motion, "r.yaml")), ErrorCode::kConfig,
                          "rig.motion: does not apply");
  const char* face = "aam_renders: {}\nrig: {cameras: {layout: ring, count: 1}, face: {identity: 2}}";
  EXPECT_FACESTREAM_ERROR(AamRenderConfig::from_config(ConfigNode::parse(face, "r.yaml")), ErrorCode::kConfig,
                          "rig.face: imm_image, identity and identity_weight are drawn");
  const char* hard = "aam_renders: {lighting: {hard: {fraction: 1.5}}}\nrig: {cameras: {layout: ring, count: 1}}";
  EXPECT_FACESTREAM_ERROR(AamRenderConfig::from_config(ConfigNode::parse(hard, "r.yaml")), ErrorCode::kConfig,
                          "aam_renders.lighting.hard.fraction: must be in [0, 1]");
  const char* two = "aam_renders: {}\nrig: {cameras: {layout: stereo, count: 2}}";
  EXPECT_FACESTREAM_ERROR(AamRenderConfig::from_config(ConfigNode::parse(two, "r.yaml")), ErrorCode::kConfig,
                          "one camera");
}

// Two small renders (one face), twice with the same seed: (1) each is a PNG
// and a 68-point .pts that read_landmarks reads; (2) the landmarks lie in the
// image; (3) the second run writes the same bytes (seeded, deterministic).
TEST(AamTrainingRenders, WritesDeterministicPngAndPtsPairs) {
  FACESTREAM_REQUIRE_DATASET("ict-facekit");
  FACESTREAM_REQUIRE_DATASET("imm");
  try {
    const EglContext context;
  } catch (const Error& e) {
    if (e.code() != ErrorCode::kGpu) throw;
    GTEST_SKIP() << "no EGL/GL context on this machine: " << e.what();
  }
  AamRenderConfig c = AamRenderConfig::load(project_config_dir() / "aam-training-renders.yaml");
  c.count = 2;
  c.renders_per_face = 2;
  c.rig.cameras.width_px = 320;
  c.rig.cameras.height_px = 240;
  c.rig.face.points = 20000;
  c.rig.face.texture_px = 256;
  const auto a = test::temp_dir("renders_a"), b = test::temp_dir("renders_b");
  const AamRenderReport report = render_aam_training_set(c, a, test::data_root(), {});
  render_aam_training_set(c, b, test::data_root(), {});
  EXPECT_EQ(report.images, 2u);
  EXPECT_EQ(report.faces, 1u);
  EXPECT_GT(report.mean_visible_landmarks, 34.0);
  for (const char* stem : {"00000", "00001"}) {
    const Landmarks l = read_landmarks(a / (std::string(stem) + ".pts"));
    ASSERT_EQ(l.size(), 68u) << stem;
    for (std::size_t k = 0; k < l.size(); ++k) {
      EXPECT_GT(l.x[k], 0.0f);
      EXPECT_LT(l.x[k], 320.0f);
      EXPECT_GT(l.y[k], 0.0f);
      EXPECT_LT(l.y[k], 240.0f);
    }
    for (const char* ext : {".pts", ".png"}) {
      const std::string name = std::string(stem) + ext;
      EXPECT_FALSE(file_text(a / name).empty()) << name;
      EXPECT_EQ(file_text(a / name), file_text(b / name)) << name << " differs between two runs of one seed";
    }
  }
  EXPECT_EQ(file_text(a / "renders.csv"), file_text(b / "renders.csv"));
  EXPECT_FACESTREAM_ERROR(render_aam_training_set(c, a, test::data_root(), {}), ErrorCode::kIo, "not empty");

  // The hard lamp (lighting.hard, fraction 1): every render is lit by one
  // lamp with cast shadows, which renders.csv names, and the image is
  // another than under the key light of the same draw.
  AamRenderConfig h = c;
  h.lighting.hard.fraction = 1.0;
  const auto lamp = test::temp_dir("renders_lamp");
  render_aam_training_set(h, lamp, test::data_root(), {});
  std::istringstream csv(file_text(lamp / "renders.csv"));
  std::string line;
  std::getline(csv, line);
  EXPECT_NE(line.find(",light"), std::string::npos) << line;
  int lamp_rows = 0;
  while (std::getline(csv, line)) lamp_rows += line.find(",lamp az ") != std::string::npos ? 1 : 0;
  EXPECT_EQ(lamp_rows, 2);
  EXPECT_NE(file_text(lamp / "00000.png"), file_text(a / "00000.png"));
}

}  // namespace
}  // namespace facestream
