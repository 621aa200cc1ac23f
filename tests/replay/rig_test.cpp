// Tests of the virtual capture rig: ground truth agrees with what was
// rendered, the written calibration is the one used, the faces are faces to
// a stock detector. Small images and few surfels keep it fast on llvmpipe.
#include "facestream/replay/virtual_rig.h"

#include <algorithm>
#include <memory>
#include <string>

#include <fmt/format.h>
#include <gtest/gtest.h>
#include <opencv2/imgproc.hpp>
#include <opencv2/objdetect.hpp>

#include "facestream/gpu/egl_context.h"
#include "facestream/replay/sequence_reader.h"
#include "test_support.h"

namespace facestream {
namespace {

constexpr const char* kCascade = "/usr/share/opencv4/haarcascades/haarcascade_frontalface_default.xml";

RigConfig small_config(RigConfig::Face::Model model) {
  RigConfig c = RigConfig::load(project_config_dir() / "rig-2cam.yaml");
  c.duration_s = 0.2;  // 6 frames
  c.cameras.width_px = 320;
  c.cameras.height_px = 240;
  c.face.points = 60000;
  c.face.texture_px = 512;
  c.face.model = model;
  return c;
}

// Why this machine has no GL: the error of creating a headless EGL context,
// or "" when one can be created. A test may skip for this reason only.
std::string missing_gl_context() {
  try {
    const EglContext context;
    return "";
  } catch (const Error& e) {
    if (e.code() != ErrorCode::kGpu) throw;
    return e.what();
  }
}

// Builds a rig, or nullptr with no_context set when there is no GL context
// at all. Any other kGpu error (a shader that does not compile, a GL error,
// an incomplete framebuffer) is a failure and propagates with its message.
std::unique_ptr<VirtualRig> make_rig(const RigConfig& config, std::string& no_context) {
  try {
    return std::make_unique<VirtualRig>(config, test::data_root(), ProgressFn{});
  } catch (const Error& e) {
    if (e.code() != ErrorCode::kGpu) throw;
    no_context = missing_gl_context();
    if (no_context.empty()) throw;
    return nullptr;
  }
}

// (1) every landmark the ground truth calls visible projects onto the
// rendered face (a surfel is seen at its pixel or, where hole filling made
// the pixel, next to it); (2) that surfel is the surface under the landmark:
// its centre lies within the footprint of its own disk (two radii, since
// neighbouring disks overlap by h_g = 2) plus two pixels; (3) typically far
// closer: the median distance is below the median disk radius; (4) a frontal
// stereo pair sees nearly all 68.
void expect_landmarks_on_face(const VirtualRig& rig, const VirtualRig::Frame& frame) {
  for (std::size_t c = 0; c < rig.cameras().size(); ++c) {
    const PinholeCamera& cam = rig.cameras()[c];
    std::size_t visible = 0;
    double worst_mm = 0;
    std::vector<double> distances_mm, radii_mm;
    for (std::size_t k = 0; k < 68; ++k) {
      if (!frame.truth.landmarks_visible[c][k]) continue;
      ++visible;
      const glm::dvec2 px = frame.truth.landmarks_px[c][k];
      const int x = static_cast<int>(std::lround(px.x)), y = static_cast<int>(std::lround(px.y));
      double best_mm = 1e9;
      std::int32_t best = -1;
      for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx) {
          const int xx = std::clamp(x + dx, 0, cam.width - 1), yy = std::clamp(y + dy, 0, cam.height - 1);
          const std::int32_t index = frame.index[c].at<std::int32_t>(yy, xx);
          if (index < 0) continue;
          const double d_mm = 1000.0 * glm::length(glm::dvec3(frame.surfels_world[static_cast<std::size_t>(index)]) -
                                                   frame.truth.landmarks_world[k]);
          if (d_mm < best_mm) best_mm = d_mm, best = index;
        }
      ASSERT_GE(best, 0) << "camera " << c << " landmark " << k << " at " << px.x << "," << px.y << ": no surfel seen";
      const double radius_mm = 1000.0 * frame.surfel_radii[static_cast<std::size_t>(best)];
      const double pixel_mm = 1000.0 * cam.to_camera(frame.truth.landmarks_world[k]).z / cam.fx;
      EXPECT_LT(best_mm, 2.0 * radius_mm + 2.0 * pixel_mm) << "camera " << c << " landmark " << k;
      worst_mm = std::max(worst_mm, best_mm);
      distances_mm.push_back(best_mm);
      radii_mm.push_back(radius_mm);
    }
    EXPECT_GE(visible, 58u) << "camera " << c;
    ASSERT_FALSE(distances_mm.empty());
    const auto median = [](std::vector<double> v) {
      std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2), v.end());
      return v[v.size() / 2];
    };
    EXPECT_LT(median(distances_mm), median(radii_mm)) << "camera " << c;
    ::testing::Test::RecordProperty("landmark_surfel_mm_cam" + std::to_string(c),
                                    fmt::format("median {:.2f} worst {:.2f} (median radius {:.2f}, {} visible)",
                                                median(distances_mm), worst_mm, median(radii_mm), visible));
  }
}

// The Viola–Jones frontal cascade finds a face around the nose landmark.
void expect_detected(const cv::Mat& bgr, const glm::dvec2& nose_px) {
  cv::CascadeClassifier cascade;
  ASSERT_TRUE(cascade.load(kCascade)) << kCascade;
  cv::Mat grey;
  cv::cvtColor(bgr, grey, cv::COLOR_BGR2GRAY);
  cv::equalizeHist(grey, grey);
  std::vector<cv::Rect> faces;
  cascade.detectMultiScale(grey, faces, 1.1, 3, 0, cv::Size(40, 40));
  bool around_nose = false;
  for (const cv::Rect& r : faces) around_nose |= r.contains(cv::Point(static_cast<int>(nose_px.x), static_cast<int>(nose_px.y)));
  EXPECT_TRUE(around_nose) << faces.size() << " detections, none around the nose at " << nose_px.x << "," << nose_px.y;
}

TEST(RigConfig, ShippedConfigParses) {
  const RigConfig c = RigConfig::load(project_config_dir() / "rig-2cam.yaml");
  EXPECT_EQ(c.cameras.count, 2);
  EXPECT_EQ(c.cameras.width_px, 640);
  EXPECT_EQ(c.fps, 30.0);
  EXPECT_EQ(c.duration_s, 10.0);
  EXPECT_FALSE(c.pulses.empty());
}

// The hard rig: four ring cameras, wide head motion, a face named by an ICT
// identity and an IMM photo outside the AAM training split (replay/RIG.md).
TEST(RigConfig, WideRingConfigParses) {
  const RigConfig c = RigConfig::load(project_config_dir() / "rig-4cam-wide.yaml");
  EXPECT_EQ(c.cameras.layout, RigConfig::Cameras::Layout::kRing);
  EXPECT_EQ(c.cameras.count, 4);
  EXPECT_EQ(c.motion.yaw_deg, 40.0);
  EXPECT_EQ(c.motion.pitch_deg, 15.0);
  EXPECT_EQ(c.face.identity, 8);
  EXPECT_EQ(c.face.imm_image, "33-1m");
  EXPECT_EQ(rig_cameras(c).size(), 4u);
}

TEST(RigConfig, RejectsBadValuesNamingTheKey) {
  EXPECT_FACESTREAM_ERROR(RigConfig::from_config(ConfigNode::parse("cameras: {layout: stereo, count: 3}", "rig.yaml")),
                          ErrorCode::kConfig, "cameras.count: a stereo pair has 2 cameras");
  EXPECT_FACESTREAM_ERROR(RigConfig::from_config(ConfigNode::parse("fps: 0", "rig.yaml")), ErrorCode::kConfig, "fps");
  EXPECT_FACESTREAM_ERROR(RigConfig::from_config(ConfigNode::parse("face: {identity: 10}", "rig.yaml")),
                          ErrorCode::kConfig, "face.identity: must be -1 (the generic face) or an ICT identity 0 ... 9, got 10");
  EXPECT_FACESTREAM_ERROR(RigConfig::from_config(ConfigNode::parse("face: {identity: 2, identity_weight: .nan}", "rig.yaml")),
                          ErrorCode::kConfig, "face.identity_weight");
  const ConfigNode typo = ConfigNode::parse("rig: {duration_s: 1, fsp: 30}", "rig.yaml");
  RigConfig::from_config(typo.child("rig"));
  EXPECT_FACESTREAM_ERROR(typo.reject_unknown_keys(), ErrorCode::kConfig, "fsp");
}

TEST(RigCameras, StereoPairLooksAtThePivot) {
  const auto cams = rig_cameras(small_config(RigConfig::Face::Model::kProcedural));
  ASSERT_EQ(cams.size(), 2u);
  EXPECT_NEAR(glm::length(cams[0].center() - cams[1].center()), 0.12, 1e-12);
  for (const PinholeCamera& cam : cams) {
    const auto p = cam.project_undistorted({0, 0, 0});
    ASSERT_TRUE(p);
    EXPECT_NEAR(p->x, cam.cx, 1e-9);
    EXPECT_NEAR(p->y, cam.cy, 1e-9);
  }
}

class IctRig : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    if (!has_dataset(test::data_root(), "ict-facekit") || !has_dataset(test::data_root(), "imm")) return;
    RigConfig config = small_config(RigConfig::Face::Model::kIct);
    config.duration_s = 1.4;  // frames are rendered on demand; this makes t = 1.3 s (the jawOpen peak) reachable
    try {
      rig_ = make_rig(config, no_context_).release();
    } catch (const std::exception& e) {
      rig_error_ = e.what();  // every test of the suite fails with it (SetUp)
    }
  }
  static void TearDownTestSuite() {
    delete rig_;
    rig_ = nullptr;
  }
  void SetUp() override {
    FACESTREAM_REQUIRE_DATASET("ict-facekit");
    FACESTREAM_REQUIRE_DATASET("imm");
    if (!rig_error_.empty()) FAIL() << "building the rig failed: " << rig_error_;
    if (!rig_) GTEST_SKIP() << "no EGL/GL context on this machine: " << no_context_;
  }
  static VirtualRig* rig_;
  static std::string no_context_;
  static std::string rig_error_;
};
VirtualRig* IctRig::rig_ = nullptr;
std::string IctRig::no_context_;
std::string IctRig::rig_error_;

TEST_F(IctRig, LandmarksLandOnTheRenderedFace) {
  EXPECT_EQ(rig_->face_model(), "ict-facekit + imm/01-1m.jpg");
  expect_landmarks_on_face(*rig_, rig_->render(0));
  expect_landmarks_on_face(*rig_, rig_->render(39));
}

TEST_F(IctRig, ExpressionsMoveTheSurfels) {
  // jawOpen peaks at t = 1.3 s (frame 39) in the shipped config and is 0 at
  // t = 0; the chin is compared in head coordinates, so head motion cancels.
  const VirtualRig::Frame a = rig_->render(0);
  const VirtualRig::Frame b = rig_->render(39);
  const std::vector<std::string> names = rig_->description("x").ground_truth->expressions;
  const auto jaw = std::find(names.begin(), names.end(), "jawOpen") - names.begin();
  EXPECT_GT(b.truth.expression_weights[static_cast<std::size_t>(jaw)], a.truth.expression_weights[static_cast<std::size_t>(jaw)]);
  // Chin (iBUG 8) relative to the nose bridge (27), in head coordinates: lower when the jaw opens.
  auto chin_drop = [](const VirtualRig::Frame& f) {
    const glm::dvec3 d = glm::transpose(f.truth.head_R) * (f.truth.landmarks_world[8] - f.truth.landmarks_world[27]);
    return d.y;
  };
  EXPECT_LT(chin_drop(b), chin_drop(a) - 0.001);
}

TEST_F(IctRig, ViolaJonesDetectsTheIctFace) {
  const VirtualRig::Frame f = rig_->render(0);
  expect_detected(f.images[0], f.truth.landmarks_px[0][30]);
}

// rig.face.identity gives another head: at the same instant (same pose and
// expression), identity 3's 68 landmarks lie millimetres from the generic
// face's. ICT's identity shapes are PCA modes, small at weight 1 (identity003
// moves the landmarks by a median 0.84 mm, at most 1.41 mm, from the OBJs);
// at weight 3 that is 2.5 / 4.2 mm: far above float noise and far below a
// head's size. One rig at a time: each owns an EGL display (EglContext
// terminates it when it goes).
TEST(RigIdentity, IdentityShapeMovesTheLandmarks) {
  FACESTREAM_REQUIRE_DATASET("ict-facekit");
  FACESTREAM_REQUIRE_DATASET("imm");
  RigConfig config = small_config(RigConfig::Face::Model::kIct);
  config.face.points = 20000;
  std::vector<glm::dvec3> generic;
  std::string no_context;
  {
    const std::unique_ptr<VirtualRig> rig = make_rig(config, no_context);
    if (!rig) GTEST_SKIP() << "no EGL/GL context on this machine: " << no_context;
    generic = rig->render(0).truth.landmarks_world;
  }
  config.face.identity = 3;
  config.face.identity_weight = 3.0f;
  const std::unique_ptr<VirtualRig> other = make_rig(config, no_context);
  ASSERT_TRUE(other) << no_context;
  EXPECT_EQ(other->face_model(), "ict-facekit + imm/01-1m.jpg + identity003 (weight 3)");
  const VirtualRig::Frame b = other->render(0);
  std::vector<double> moved_mm;
  for (std::size_t k = 0; k < 68; ++k) moved_mm.push_back(1000.0 * glm::length(generic[k] - b.truth.landmarks_world[k]));
  std::sort(moved_mm.begin(), moved_mm.end());
  ::testing::Test::RecordProperty("identity003_landmark_mm", fmt::format("median {:.2f} max {:.2f}", moved_mm[34], moved_mm.back()));
  EXPECT_GT(moved_mm[34], 1.5);
  EXPECT_GT(moved_mm.back(), 3.0);
  EXPECT_LT(moved_mm.back(), 10.0);
  // Its landmarks still sit on its own rendered face.
  expect_landmarks_on_face(*other, b);
}

// A whole (tiny) run through the writer: the sequence reads back, the
// calibration in sequence.yaml reprojects known points exactly as the
// cameras the rig used (≤ 0.1 px), the stored 2D ground truth is the
// projection of the stored 3D ground truth, and in the recorded video the
// visible landmarks sit on the face, not on the background.
TEST(RigRun, CalibrationWrittenMatchesCamerasUsed) {
  const RigConfig config = small_config(RigConfig::Face::Model::kProcedural);
  const auto dir = test::temp_dir("rig") / "seq";
  try {
    run_virtual_rig(config, dir, test::data_root(), "test", {});
  } catch (const Error& e) {
    if (e.code() != ErrorCode::kGpu) throw;
    const std::string no_context = missing_gl_context();
    if (no_context.empty()) throw;  // GL works here: the rig's own GL failure is a failure
    GTEST_SKIP() << "no EGL/GL context on this machine: " << no_context;
  }
  const SequenceReader reader(dir);
  ASSERT_EQ(reader.camera_count(), 2u);
  const std::vector<PinholeCamera> used = rig_cameras(config);
  double worst_px = 0;
  for (std::size_t c = 0; c < 2; ++c) {
    EXPECT_EQ(reader.frame_count(c), 6u);
    const PinholeCamera& written = reader.description().cameras[c].camera;
    for (double x = -0.1; x <= 0.1; x += 0.05)
      for (double y = -0.1; y <= 0.1; y += 0.05)
        for (double z = -0.05; z <= 0.15; z += 0.05) {
          const auto a = written.project({x, y, z}), b = used[c].project({x, y, z});
          ASSERT_TRUE(a && b);
          worst_px = std::max(worst_px, glm::length(*a - *b));
        }
  }
  EXPECT_LE(worst_px, 0.1);
  ASSERT_EQ(reader.ground_truth().size(), 6u);
  const cv::Vec3b background(108, 100, 96);  // BGR of the rig's clear colour
  for (std::size_t c = 0; c < 2; ++c) {
    CameraFrameReader frames = reader.open_camera(c);
    cv::Mat image;
    for (const FrameGroundTruth& truth : reader.ground_truth()) {
      ASSERT_TRUE(frames.read(image));
      for (std::size_t k = 0; k < 68; ++k) {
        const auto p = reader.description().cameras[c].camera.project(truth.landmarks_world[k]);
        ASSERT_TRUE(p);
        EXPECT_LE(glm::length(*p - truth.landmarks_px[c][k]), 0.1) << "frame " << truth.frame_index << " landmark " << k;
        if (!truth.landmarks_visible[c][k]) continue;
        const cv::Vec3b pixel = image.at<cv::Vec3b>(static_cast<int>(std::lround(p->y)), static_cast<int>(std::lround(p->x)));
        EXPECT_GT(cv::norm(cv::Vec3d(pixel) - cv::Vec3d(background)), 20.0)
            << "camera " << c << " frame " << truth.frame_index << " landmark " << k << " is on the background";
      }
    }
  }
}

// Without any dataset the rig still renders a face that the stock
// Viola–Jones cascade finds, so the demo runs on a bare machine.
TEST(RigProcedural, ViolaJonesDetectsTheProceduralHead) {
  std::string no_context;
  const auto rig = make_rig(small_config(RigConfig::Face::Model::kProcedural), no_context);
  if (!rig) GTEST_SKIP() << "no EGL/GL context on this machine: " << no_context;
  EXPECT_EQ(rig->face_model(), "procedural");
  const VirtualRig::Frame f = rig->render(0);
  expect_detected(f.images[0], f.truth.landmarks_px[0][30]);
  expect_landmarks_on_face(*rig, f);
}

}  // namespace
}  // namespace facestream
