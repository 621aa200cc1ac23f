// The streaming graph end to end on a short virtual-rig recording (two
// calibrated cameras, the ICT face coloured from IMM, expressions, head
// motion), with a DoG AAM trained on IMM. Needs the ict-facekit and imm
// datasets and a headless GL context (llvmpipe on CPU-only machines).
#include "facestream/runtime/streaming_pipeline.h"

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <fstream>
#include <functional>
#include <limits>
#include <map>
#include <mutex>
#include <set>
#include <thread>

#include <fmt/format.h>
#include <glm/geometric.hpp>
#include <opencv2/imgcodecs.hpp>
#include <gtest/gtest.h>

#include "../../runtime/graph/src/stream_stages.h"
#include "facestream/aam/aam_settings.h"
#include "facestream/aam/aam_training.h"
#include "facestream/core/clock.h"
#include "facestream/features/model_labels.h"
#include "facestream/avatar/rigid_pose.h"
#include "facestream/avatar/deformable_face.h"
#include "facestream/runtime/tracking_accuracy.h"
#include "facestream/track/multiview_face_tracker.h"
#include "../avatar/head_rotation.h"
#include "../gpu/private_xvfb.h"
#include "facestream/replay/aam_training_renders.h"
#include "facestream/replay/sequence_reader.h"
#include "facestream/replay/virtual_rig.h"
#include "test_rig_recording.h"
#include "test_support.h"

namespace facestream {
namespace {

struct PipelineFixture {
  bool ready = false;
  std::string skip_reason;
  std::filesystem::path sequence;
  PipelineConfig config;
  PipelineConfig avatar;  // configs/avatar-replay.yaml with the same overrides
  ExpressionFitter::Config multiview_fit;  // avatar-replay.yaml's own avatar fit, for the multi-view tests
  std::unique_ptr<SequenceReader> reader;
  std::uint64_t frames = 0;
};

// Built once: the recording (~10 s of rig rendering) and the AAM (~4 s).
PipelineFixture& fixture() {
  static PipelineFixture f = [] {
    PipelineFixture x;
    const DataRoot root = test::data_root();
    for (const char* d : {"ict-facekit", "imm"})
      if (!has_dataset(root, d)) {
        x.skip_reason = std::string("needs dataset '") + d + "' under " + root.path.string() +
                        " (set FACESTREAM_DATA to point at a copy)";
        return x;
      }
    const test::TestRigRecording recording = test::make_test_rig_recording(root, test::temp_dir("streaming_pipeline"));
    x.sequence = recording.sequence;

    const ExpressionFitter::Config per_camera_fit = PipelineConfig::load(project_config_dir() / "avatar-live.yaml").avatar.fit;
    for (auto [file, c] : {std::pair{"demo.yaml", &x.config}, std::pair{"avatar-replay.yaml", &x.avatar}}) {
      *c = PipelineConfig::load(project_config_dir() / file);
      if (c == &x.avatar) x.multiview_fit = c->avatar.fit;
      c->source.sequence = x.sequence;
      c->aam_model = recording.aam_model;
      // The IMM-58 model trains in seconds; the shipped configs' 68-point one
      // needs minutes of renders. The per-camera tests keep their tracker;
      // the multi-view tests below choose theirs.
      c->tracking_method = PipelineConfig::TrackingMethod::kPerCamera;
      // ... and the avatar fit of the shipped per-camera config: the
      // multi-view configs regularise harder for landmarks 7x as accurate.
      c->avatar.fit = per_camera_fit;
      // ... and the mean-shape prior: a model of frontal photos drifts off a
      // turned face without it (these tests: 5.1 px median at the start
      // prior, 4.2 at the mean); the render-trained model of the shipped
      // configs fits closer with its prior at the start (the sweep below).
      c->multiview.shape_prior_at_start = false;
      c->face.points = 60000;
      c->target_splats = 12000;
      c->warmup_frames = 0;
    }
    x.reader = std::make_unique<SequenceReader>(x.sequence);
    x.frames = x.reader->frame_count(0);
    x.ready = true;
    return x;
  }();
  return f;
}

#define REQUIRE_FIXTURE()                                   \
  PipelineFixture& fx = fixture();                          \
  if (!fx.ready) GTEST_SKIP() << fx.skip_reason

PipelineRunOptions fast() {
  PipelineRunOptions o;
  o.realtime = false;
  return o;
}

// One fast run shared by the accuracy tests.
struct RecordedRun {
  std::vector<PipelineFrame> frames;
  PipelineSummary summary;
  std::map<std::string, std::uint64_t> drops;
};

// The sets a pipeline hands to on_frame, kept without their camera images
// (a run's worth of 640x480 frames would be ~400 MB). on_frame runs on the
// graph's threads: add() locks.
class FrameLog {
 public:
  void add(const PipelineFrame& f) {
    PipelineFrame copy = f;
    for (auto& c : copy.cameras)
      if (c) c->image.release();
    std::lock_guard lock(mutex_);
    frames_.push_back(std::move(copy));
  }
  /// The sets so far; read after the run.
  std::vector<PipelineFrame>& frames() { return frames_; }

 private:
  std::mutex mutex_;
  std::vector<PipelineFrame> frames_;
};

const RecordedRun& fast_run() {
  static RecordedRun run = [] {
    RecordedRun r;
    PipelineHooks hooks;
    FrameLog log;
    hooks.on_frame = [&](const PipelineFrame& f) { log.add(f); };
    hooks.want_render_images = true;
    StreamingPipeline p(fixture().config, fast(), test::data_root(), hooks);
    r.summary = p.run();
    r.frames = std::move(log.frames());
    r.drops = p.metrics().drops();
    return r;
  }();
  return run;
}

TEST(StreamingPipeline, FastReplayProcessesEveryFrameExactlyOncePerCamera) {
  REQUIRE_FIXTURE();
  const RecordedRun& run = fast_run();
  EXPECT_TRUE(run.drops.empty()) << "fast replay waits for the graph instead of dropping";
  ASSERT_EQ(run.frames.size(), fx.frames);
  std::vector<std::multiset<std::uint64_t>> seen(2);
  std::uint64_t last_set = 0;
  for (const PipelineFrame& f : run.frames) {
    EXPECT_GE(f.set_index, last_set);
    last_set = f.set_index;
    ASSERT_EQ(f.cameras.size(), 2u);
    for (std::size_t c = 0; c < 2; ++c)
      if (f.cameras[c]) seen[c].insert(f.cameras[c]->frame_index);
  }
  for (std::size_t c = 0; c < 2; ++c) {
    ASSERT_EQ(seen[c].size(), fx.frames) << "camera " << c;
    std::uint64_t k = 0;
    for (std::uint64_t i : seen[c]) EXPECT_EQ(i, k++) << "camera " << c << ": every frame once, in order";
  }
  EXPECT_EQ(run.summary.frames_per_camera, (std::vector<std::uint64_t>{fx.frames, fx.frames}));
  EXPECT_GT(run.summary.resample_updates, 0u) << "the feature regions reached the resampler";
  EXPECT_GT(run.frames.back().splats, 1000u);
  EXPECT_FALSE(run.frames.back().render_bgr.empty());
}

TEST(StreamingPipeline, TrackedLandmarksAndHeadPoseStayNearTheGroundTruth) {
  REQUIRE_FIXTURE();
  const RecordedRun& run = fast_run();
  TrackingAccuracy accuracy(*fx.reader, {});
  for (const PipelineFrame& f : run.frames) {
    ASSERT_NE(fx.reader->ground_truth_for(f.cameras[0]->frame_index), nullptr);
    accuracy.add(f);
  }
  const AccuracySummary a = accuracy.summary();
  const std::size_t tracked = a.tracked_views, views = a.views;
  ASSERT_EQ(views, 2 * run.frames.size());
  const double median_px = a.landmark_error_px_median;
  const double median_deg = a.head_rotation_error_deg_median;
  const double median_m = a.head_position_error_m_median;
  ASSERT_GT(median_px, 0.0);
  ASSERT_GT(median_deg, 0.0);
  std::printf("tracked %zu of %zu views; landmark error median %.2f px; head rotation error median %.2f deg; "
              "position median %.1f mm\n",
              tracked, views, median_px, median_deg, 1000 * median_m);
  EXPECT_GE(tracked, views * 9 / 10);
  EXPECT_LT(median_px, 12.0);
  // Measured: 9.7 px, 5.4 deg, 9 mm (the AAM's eye-corner and nose biases
  // of a few pixels tilt a pose whose lever arms are a few centimetres).
  EXPECT_LT(median_deg, 8.0);
  EXPECT_LT(median_m, 0.015);
}

TEST(StreamingPipeline, AThrowingStageDropsOnlyItsSet) {
  REQUIRE_FIXTURE();
  PipelineHooks hooks;
  hooks.before_stage = [](std::string_view stage, std::uint64_t set) {
    if ((stage == "head" && set == 3) || (stage == "render" && set == 6)) throw std::runtime_error("injected fault");
  };
  std::atomic<std::uint64_t> done{0};
  hooks.on_frame = [&](const PipelineFrame&) { ++done; };
  PipelineRunOptions o = fast();
  o.frames = 10;
  StreamingPipeline p(fx.config, o, test::data_root(), hooks);
  const PipelineSummary s = p.run();
  EXPECT_EQ(s.sets_in, 10u);
  EXPECT_EQ(done.load(), 8u);
  const auto drops = p.metrics().drops();
  EXPECT_EQ(drops.at("stage_error:head"), 1u);
  EXPECT_EQ(drops.at("stage_error:render"), 1u);
  EXPECT_EQ(s.stage_errors, 2u);
}

// Not derived from std::exception, so no stage's handler takes it: it
// escapes a node body, cancels the graph and leaves through run().
struct ForeignException {};

TEST(StreamingPipeline, AnExceptionEscapingTheGraphLeavesRunInsteadOfTerminating) {
  REQUIRE_FIXTURE();
  PipelineHooks hooks;
  hooks.on_frame = [](const PipelineFrame& f) {
    if (f.set_index == 2) throw ForeignException{};
  };
  PipelineRunOptions o = fast();
  o.frames = 10;
  StreamingPipeline p(fx.config, o, test::data_root(), hooks);
  // Before the fix the joinable source threads called std::terminate here.
  EXPECT_THROW(p.run(), ForeignException);
}

// Event-based, no wall clock: another thread raises the stop flag once the
// sink has delivered a few sets of the looping realtime replay; run()
// returns (a hang is caught by ctest's time-out) having finished only the
// sets that were already synchronised when the sources stopped.
TEST(StreamingPipeline, StopEndsARealtimeLoopAfterTheSetsInFlight) {
  REQUIRE_FIXTURE();
  PipelineRunOptions o;
  o.realtime = true;
  o.loop = true;
  PipelineHooks hooks;
  std::mutex m;
  std::condition_variable delivered;
  std::uint64_t frames = 0, frames_when_stopped = 0;
  bool stopped = false;
  constexpr std::uint64_t kFramesBeforeStop = 5;
  hooks.on_frame = [&](const PipelineFrame&) {
    std::lock_guard lock(m);
    ++frames;
    delivered.notify_all();
  };
  StreamingPipeline p(fx.config, o, test::data_root(), hooks);
  std::atomic<bool> stop{false};
  std::thread stopper([&] {
    std::unique_lock lock(m);
    delivered.wait(lock, [&] { return frames >= kFramesBeforeStop; });
    frames_when_stopped = frames;
    stopped = true;
    stop.store(true);
  });
  const PipelineSummary s = p.run(&stop);
  stopper.join();
  ASSERT_TRUE(stopped);
  std::printf("stop asked after %llu frames; run() returned after %llu (sets in %llu, done %llu, dropped or failed "
              "the rest)\n",
              static_cast<unsigned long long>(frames_when_stopped), static_cast<unsigned long long>(frames),
              static_cast<unsigned long long>(s.sets_in), static_cast<unsigned long long>(s.sets_done));
  EXPECT_EQ(s.sets_done, frames) << "every set through the sink was delivered";
  // After the stop only what was already in the graph (max_in_flight sets)
  // and at most one more synchronised set per camera may still come out.
  EXPECT_LE(frames - frames_when_stopped, fx.config.max_in_flight + 2) << "the loop went on after the stop";
}

TEST(PipelineConfig, LiveSamplePositionsOverrideTheSamplersOrDeferToIt) {
  const auto positions = [](const char* value) {
    return PipelineConfig::from_config(
               ConfigNode::parse(fmt::format("pipeline:\n  resample:\n    positions: {}\n", value), "p.yaml"))
        .resample_positions;
  };
  EXPECT_EQ(PipelineConfig{}.resample_positions, SpectralPositions::kInput);
  EXPECT_EQ(positions("input"), SpectralPositions::kInput);
  EXPECT_EQ(positions("surface"), SpectralPositions::kSurface);
  EXPECT_EQ(positions("sampler"), std::nullopt);
  EXPECT_FACESTREAM_ERROR(positions("moved"), ErrorCode::kConfig, "positions");
}

TEST(StreamingPipeline, MissingSequenceOrModelIsAClearError) {
  REQUIRE_FIXTURE();
  PipelineConfig c = fx.config;
  c.source.sequence = "/nonexistent/sequence";
  EXPECT_FACESTREAM_ERROR(StreamingPipeline(c, fast(), test::data_root()), ErrorCode::kIo, "/nonexistent/sequence");
  c = fx.config;
  c.aam_model = "/nonexistent/dog.model";
  EXPECT_FACESTREAM_ERROR(StreamingPipeline(c, fast(), test::data_root()), ErrorCode::kModel, "aam train");

  // Live cameras with a calibration made at another image size: the
  // intrinsics would be wrong by the scale, so it is refused, naming both.
  const auto dir = test::temp_dir("calibration_mismatch");
  {
    std::ofstream capture(dir / "capture.yaml");
    capture << "capture:\n  cameras:\n    - {id: cam0, device: /dev/nonexistent-video, width_px: 320, height_px: 240}\n";
  }
  c = fx.config;
  c.source.kind = PipelineConfig::Source::Kind::kV4l2;
  c.source.capture_config = dir / "capture.yaml";
  c.source.calibration = fx.sequence;
  EXPECT_FACESTREAM_ERROR(StreamingPipeline(c, fast(), test::data_root()), ErrorCode::kConfig, "calibrate at the capture size");
}

// A model whose markup the multi-view tracker cannot tie to the 3D face is
// refused with its file's name.
TEST(MultiViewTracker, AModelForAnotherMarkupIsAClearError) {
  EXPECT_FACESTREAM_ERROR(aam_model_links(30, {}, "models/face30.model"), ErrorCode::kModel, "models/face30.model has 30 landmarks");
  const AamModelLinks imm = aam_model_links(58, std::vector<int>{2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14}, "imm");
  EXPECT_EQ(std::count_if(imm.vertex_landmark.begin(), imm.vertex_landmark.end(), [](int l) { return l >= 0; }), 31)
      << "IMM-58 outside the jaw: eyes 12, brows 6, nose 5, mouth 8 one-to-one partners (the bridge's pairs tie no vertex)";
  const AamModelLinks ibug = aam_model_links(68, {}, "ibug");
  for (int l = 0; l < 68; ++l) EXPECT_EQ(ibug.vertex_landmark[static_cast<std::size_t>(l)], l);
  // The IMM jaw is spaced unlike iBUG's: it ties and observes no model
  // landmark even when no list leaves it out, or its chin reads as an open
  // jaw; a 68-point model's jaw is tied where the list allows.
  const AamModelLinks imm_all = aam_model_links(58, {}, "imm");
  EXPECT_EQ(imm_all.vertex_landmark, imm.vertex_landmark);
  for (int l = 2; l <= 14; ++l) EXPECT_TRUE(imm_all.landmark_vertices[static_cast<std::size_t>(l)].empty()) << "iBUG " << l;
  const AamModelLinks ibug_chin = aam_model_links(68, std::vector<int>{2, 3, 4, 5, 11, 12, 13, 14}, "ibug");
  for (int l = 6; l <= 10; ++l) EXPECT_EQ(ibug_chin.landmark_vertices[static_cast<std::size_t>(l)], std::vector<int>{l});
  EXPECT_TRUE(ibug_chin.landmark_vertices[3].empty());
}

// Incremental weights: between two expressions only the points whose label
// moved between feature and skin change weight, and those are exactly what
// the weight update reports.
TEST(StreamingPipeline, WeightUpdatesTouchOnlyPointsWhoseLabelChanged) {
  REQUIRE_FIXTURE();
  RigConfig rig = RigConfig::load(project_config_dir() / "rig-2cam.yaml");
  rig.face.points = 60000;
  const DeformableFaceModel face(rig.face, rig.seed, std::nullopt, test::data_root());
  // IMM-58 model-frame landmarks of two frames: the ground truth's world
  // landmarks are iBUG-68; use the fused ones of the recorded run instead.
  const RecordedRun& run = fast_run();
  const PipelineFrame* a = nullptr;
  const PipelineFrame* b = nullptr;
  for (const PipelineFrame& f : run.frames) {
    if (f.fused.source == FusedLandmarks::Source::kLost) continue;
    if (!a) a = &f;
    b = &f;
  }
  ASSERT_TRUE(a && b && a != b);
  Surfels cloud = face.neutral_points();
  const auto la = label_model_points(cloud, a->fused.model_points, fx.config.features, fx.config.model_frame);
  const auto lb = label_model_points(cloud, b->fused.model_points, fx.config.features, fx.config.model_frame);
  const auto first = apply_labels(cloud, la, fx.config.features);
  EXPECT_GT(first.size(), 1000u) << "eyes, brows and lips got w = 0.5";
  const auto changed = apply_labels(cloud, lb, fx.config.features);
  std::vector<std::uint32_t> expected;
  for (std::uint32_t i = 0; i < cloud.size(); ++i)
    if (weight_for(static_cast<FeatureLabel>(la[i]), fx.config.features) != weight_for(static_cast<FeatureLabel>(lb[i]), fx.config.features))
      expected.push_back(i);
  EXPECT_EQ(changed, expected);
  EXPECT_LT(changed.size(), first.size()) << "a new frame moves region borders, not whole regions";
}

// The weight stage looks up only the points that can take a feature label
// (those inside the bounds of the set's eye, brow and lip raster pixels,
// found through a cell index or by deforming only the triangles that reach
// the bounds) and those in a feature at the last set. Replayed set by set
// against a stage that labels every point (the whole model deformed, as
// before), its weights and changed points are the same after every set:
// the fixed model (run's sets), the avatar deformed by its fitted weights,
// and by the recording's true weights (a jaw opening further than the fit).
struct WeightReplay {
  std::size_t sets = 0, visited = 0, points = 0, changed = 0;
  double candidates_ms = 0, every_point_ms = 0;  // CPU per set
};

WeightReplay replay_weight_stages(const std::vector<PipelineFrame>& frames, const PipelineConfig& config,
                                  const DeformableFaceModel& face, bool avatar,
                                  const std::function<std::vector<float>(const PipelineFrame&)>& expression) {
  using stream::WeightStage;
  const DeformableFaceModel* deforms = avatar ? &face : nullptr;
  WeightStage fast(face.neutral_points(), config.features, config.model_frame, deforms, nullptr,
                   WeightStage::Labelling::kCandidates);
  WeightStage full(face.neutral_points(), config.features, config.model_frame, deforms, nullptr,
                   WeightStage::Labelling::kEveryPoint);
  WeightReplay r;
  r.points = face.point_count();
  std::int64_t fast_ns = 0, full_ns = 0;
  for (const PipelineFrame& f : frames) {
    if (f.fused.source == FusedLandmarks::Source::kLost) continue;
    stream::Packet a, b;
    a.frame = f;
    if (avatar) {
      a.expression = expression(f);
      a.pose_valid = true;
      a.pose_R = f.avatar_R;
      a.pose_t = f.avatar_t;
    }
    b = a;
    const std::int64_t t0 = thread_cpu_now_ns();
    full.process(b);
    const std::int64_t t1 = thread_cpu_now_ns();
    fast.process(a);
    fast_ns += thread_cpu_now_ns() - t1;
    full_ns += t1 - t0;
    const std::uint64_t set = f.set_index;
    EXPECT_EQ(a.frame.changed_points, b.frame.changed_points) << "set " << set;
    EXPECT_TRUE(fast.model().weights == full.model().weights) << "set " << set << ": weights differ";
    EXPECT_EQ(full.visited(), r.points);
    r.visited += fast.visited();
    r.changed += a.frame.changed_points;
    ++r.sets;
  }
  if (r.sets) {
    r.candidates_ms = fast_ns / 1e6 / static_cast<double>(r.sets);
    r.every_point_ms = full_ns / 1e6 / static_cast<double>(r.sets);
  }
  return r;
}

TEST(StreamingPipeline, WeightStageLabelsOnlyCandidatesWithTheResultOfLabellingEveryPoint) {
  REQUIRE_FIXTURE();
  const DeformableFaceModel face(fx.avatar.face, fx.avatar.face_seed, std::nullopt, test::data_root());
  PipelineHooks hooks;
  FrameLog log;
  hooks.on_frame = [&](const PipelineFrame& f) { log.add(f); };
  StreamingPipeline p(fx.avatar, fast(), test::data_root(), hooks);
  p.run();
  const std::vector<PipelineFrame>& frames = log.frames();
  ASSERT_EQ(frames.size(), fx.frames);
  const std::vector<std::string>& truth_names = fx.reader->description().ground_truth->expressions;
  ASSERT_EQ(truth_names, face.expression_names()) << "the recording's weights drive this face";

  const auto fitted = [](const PipelineFrame& f) { return f.expression_weights; };
  const auto truth = [&](const PipelineFrame& f) {
    const FrameGroundTruth* t = fx.reader->ground_truth_for(f.cameras[0]->frame_index);
    return t ? t->expression_weights : f.expression_weights;
  };
  const struct {
    const char* what;
    const std::vector<PipelineFrame>* frames;
    bool avatar;
    std::function<std::vector<float>(const PipelineFrame&)> expression;
  } cases[] = {{"fixed model (run)", &fast_run().frames, false, fitted},
               {"avatar, fitted weights", &frames, true, fitted},
               {"avatar, true weights", &frames, true, truth}};
  for (const auto& c : cases) {
    SCOPED_TRACE(c.what);
    const WeightReplay r = replay_weight_stages(*c.frames, fx.avatar, face, c.avatar, c.expression);
    ASSERT_GE(r.sets, fx.frames / 2) << "most sets have a face";
    EXPECT_GT(r.changed, 1000u) << "the regions were labelled and moved";
    EXPECT_LT(r.visited, r.sets * r.points / 4) << "the candidates are the eyes, brows and lips, not the whole model";
    std::printf("weights, %s: %zu sets, %.0f of %zu points looked up per set, %.1f changed; %.2f ms CPU per set "
                "(every point: %.2f ms)\n",
                c.what, r.sets, static_cast<double>(r.visited) / static_cast<double>(r.sets), r.points,
                static_cast<double>(r.changed) / static_cast<double>(r.sets), r.candidates_ms, r.every_point_ms);
  }
}

// How a fitted expression weight follows the true one over a recording.
struct JawAgreement {
  double correlation = 0;           ///< Pearson correlation of fitted and true weights
  double mean_abs_error = 0;        ///< mean |fitted - true|
  double zeros_mean_abs_error = 0;  ///< the same for a fitter that returns 0: mean |true|
  double fitted_while_open = 0;     ///< mean fitted weight where the true one is ≥ 0.1
  double fitted_while_closed = 0;   ///< mean fitted weight where the true one is ≤ 0.01
};

JawAgreement jaw_agreement(const std::vector<double>& fitted, const std::vector<double>& truth) {
  const double n = static_cast<double>(fitted.size());
  double mf = 0, mt = 0;
  for (std::size_t k = 0; k < fitted.size(); ++k) {
    mf += fitted[k] / n;
    mt += truth[k] / n;
  }
  JawAgreement a;
  double sff = 0, stt = 0, sft = 0;
  for (std::size_t k = 0; k < fitted.size(); ++k) {
    sff += (fitted[k] - mf) * (fitted[k] - mf);
    stt += (truth[k] - mt) * (truth[k] - mt);
    sft += (fitted[k] - mf) * (truth[k] - mt);
    a.mean_abs_error += std::abs(fitted[k] - truth[k]) / n;
    a.zeros_mean_abs_error += std::abs(truth[k]) / n;
  }
  a.correlation = sff > 0 && stt > 0 ? sft / std::sqrt(sff * stt) : 0.0;  // a constant fitter: 0
  std::size_t open = 0, closed = 0;
  for (std::size_t k = 0; k < fitted.size(); ++k) {
    if (truth[k] >= 0.1) {
      a.fitted_while_open += fitted[k];
      ++open;
    } else if (truth[k] <= 0.01) {
      a.fitted_while_closed += fitted[k];
      ++closed;
    }
  }
  if (open) a.fitted_while_open /= static_cast<double>(open);
  if (closed) a.fitted_while_closed /= static_cast<double>(closed);
  return a;
}

// Avatar mode on the recording: expression weights and pose follow the
// ground truth within the measured bounds; frames without a face freeze
// the avatar and tracking resumes after them.
TEST(StreamingPipeline, AvatarFollowsTheRecordingAndFreezesWithoutAFace) {
  REQUIRE_FIXTURE();
  PipelineHooks hooks;
  // Frames 10–13 of both cameras lose the face (a grey frame).
  hooks.on_camera_frame = [](PipelineCameraFrame& f) {
    if (f.frame_index >= 10 && f.frame_index <= 13) f.image = cv::Mat(f.image.size(), CV_8UC3, cv::Scalar(90, 90, 90));
  };
  FrameLog log;
  std::mutex m;
  std::unique_ptr<TrackingAccuracy> accuracy;
  hooks.on_frame = [&](const PipelineFrame& f) {
    log.add(f);
    std::lock_guard lock(m);
    if (f.cameras[0] && (f.cameras[0]->frame_index < 10 || f.cameras[0]->frame_index > 13)) accuracy->add(f);
  };
  StreamingPipeline p(fx.avatar, fast(), test::data_root(), hooks);
  accuracy = std::make_unique<TrackingAccuracy>(*fx.reader, p.expression_names());
  p.run();
  const std::vector<PipelineFrame>& frames = log.frames();
  ASSERT_EQ(frames.size(), fx.frames);
  const auto& names = p.expression_names();
  ASSERT_EQ(names.size(), 53u);
  const std::size_t jaw = static_cast<std::size_t>(std::find(names.begin(), names.end(), "jawOpen") - names.begin());
  for (const PipelineFrame& f : frames) {
    const std::uint64_t i = f.cameras[0]->frame_index;
    ASSERT_EQ(f.expression_weights.size(), 53u);
    if (i >= 10 && i <= 13) {
      EXPECT_FALSE(f.expression_fitted) << "frame " << i << " has no face";
      EXPECT_EQ(f.expression_weights, frames[9].expression_weights) << "frame " << i << ": frozen at the last fit";
    }
  }
  std::size_t fitted_after = 0;
  for (const PipelineFrame& f : frames)
    if (f.cameras[0]->frame_index > 15 && f.expression_fitted) ++fitted_after;
  EXPECT_GE(fitted_after, fx.frames - 17) << "tracking resumed after the gap";
  const AccuracySummary a = accuracy->summary(5);
  std::printf("avatar: %zu frames fitted; head rotation %.1f deg; 5 most active shapes: mean abs error %.3f (", a.expression_frames,
              a.head_rotation_error_deg_median, a.most_active_mean_abs_error);
  for (const ShapeError& e : a.most_active) std::printf(" %s %.3f/%.2f", e.name.c_str(), e.mean_abs_error, e.max_true);
  std::printf(" )\n");
  // The recording's first 0.8 s open the jaw to 0.2 and blink once, so a
  // fitter that returns zeros already scores ~0.01 on the most active
  // shapes' mean error: bounds on that error cannot fail. What the recording
  // can show is jawOpen: the fitted weight must follow the true one frame by
  // frame (correlation) and be larger while the jaw is open (true >= 0.1,
  // the last frames) than while it is shut. A zeros fitter fails both
  // (correlation 0, equal means). Measured: correlation 0.47; fitted 0.010
  // while open, 0.001 while shut; mean abs error 0.032 against the zeros
  // fitter's 0.033 (the AAM's ~10 px landmark error hides most of a 0.2
  // jaw opening, so the error itself is not asserted).
  const std::vector<std::string>& truth_names = fx.reader->description().ground_truth->expressions;
  const auto truth_jaw = static_cast<std::size_t>(std::find(truth_names.begin(), truth_names.end(), "jawOpen") -
                                                  truth_names.begin());
  ASSERT_LT(truth_jaw, truth_names.size());
  std::vector<double> fitted_jaw, true_jaw;
  for (const PipelineFrame& f : frames) {
    const std::uint64_t i = f.cameras[0]->frame_index;
    if (!f.expression_fitted || (i >= 10 && i <= 13)) continue;
    const FrameGroundTruth* truth = fx.reader->ground_truth_for(i);
    ASSERT_NE(truth, nullptr);
    fitted_jaw.push_back(f.expression_weights[jaw]);
    true_jaw.push_back(truth->expression_weights[truth_jaw]);
  }
  ASSERT_GE(fitted_jaw.size(), 10u);
  const JawAgreement agreement = jaw_agreement(fitted_jaw, true_jaw);
  std::printf("jawOpen over %zu fitted frames: correlation with the truth %.3f; mean abs error %.4f, a zeros "
              "fitter's %.4f; fitted %.4f while open, %.4f while shut; true range %.3f..%.3f\n",
              fitted_jaw.size(), agreement.correlation, agreement.mean_abs_error, agreement.zeros_mean_abs_error,
              agreement.fitted_while_open, agreement.fitted_while_closed,
              *std::min_element(true_jaw.begin(), true_jaw.end()), *std::max_element(true_jaw.begin(), true_jaw.end()));
  EXPECT_GT(agreement.correlation, 0.25) << "the fitted jawOpen rises and falls with the truth";
  EXPECT_GT(agreement.fitted_while_open, agreement.fitted_while_closed + 0.004)
      << "the fitted jawOpen is larger while the recorded jaw is open";
  EXPECT_LT(a.head_rotation_error_deg_median, 10.0);
  // jawOpen rises over the recording (the first pulse starts at 0.5 s).
  EXPECT_GT(frames.back().expression_weights[jaw], frames[2].expression_weights[jaw]);
}

// The avatar in a real EGL window under a private Xvfb: the right half of
// the window (the render) shows a face-coloured region where the model is.
TEST(StreamingPipeline, AvatarWindowShowsAFace) {
  REQUIRE_FIXTURE();
  const auto xvfb_binary = test::find_in_path("Xvfb");
  if (!xvfb_binary) GTEST_SKIP() << "Xvfb is not installed (Debian package xvfb): cannot test windows";
  test::PrivateXvfb xvfb(*xvfb_binary);
  if (xvfb.display().empty()) GTEST_SKIP() << "Xvfb did not start";
  const char* old = std::getenv("DISPLAY");
  const std::string saved = old ? old : "";
  setenv("DISPLAY", xvfb.display().c_str(), 1);
  PipelineConfig c = fx.avatar;
  c.window_width = 640;
  c.window_height = 240;
  PipelineHooks hooks;
  hooks.want_window_screenshots = true;
  cv::Mat last;
  hooks.on_frame = [&](const PipelineFrame& f) {
    if (!f.window_bgr.empty()) last = f.window_bgr.clone();
  };
  PipelineRunOptions o = fast();
  o.window = true;
  o.frames = 8;
  {
    StreamingPipeline p(c, o, test::data_root(), hooks);
    p.run();
  }
  if (saved.empty()) unsetenv("DISPLAY");
  else setenv("DISPLAY", saved.c_str(), 1);
  ASSERT_FALSE(last.empty());
  ASSERT_EQ(last.cols, 640);
  ASSERT_EQ(last.rows, 240);
  cv::imwrite((test::temp_dir("avatar_window") / "window.png").string(), last);
  // Right half: the render of the face (skin tones: red > blue, bright),
  // against the renderer's background.
  const cv::Mat right = last(cv::Rect(320, 0, 320, 240));
  int skin = 0;
  for (int y = 0; y < right.rows; ++y)
    for (int x = 0; x < right.cols; ++x) {
      const cv::Vec3b p = right.at<cv::Vec3b>(y, x);
      if (p[2] > 90 && p[2] > p[0] + 20) ++skin;
    }
  std::printf("window screenshot: %d skin-coloured pixels of %d in the avatar half\n", skin, right.rows * right.cols);
  EXPECT_GT(skin, right.rows * right.cols / 20) << "the avatar half shows a face";
}


// ---------------------------------------------------------------- the multi-view 3D tracker on the same recording

// Every set of `reader`'s recording, decoded: sets[frame][camera].
std::vector<std::vector<cv::Mat>> decode_sets(const SequenceReader& reader) {
  std::vector<std::vector<cv::Mat>> out;
  std::vector<CameraFrameReader> cams;
  for (std::size_t c = 0; c < reader.camera_count(); ++c) cams.push_back(reader.open_camera(c));
  for (std::uint64_t f = 0; f < reader.frame_count(0); ++f) {
    std::vector<cv::Mat> set(cams.size());
    for (std::size_t c = 0; c < cams.size(); ++c) EXPECT_TRUE(cams[c].read(set[c]));
    out.push_back(std::move(set));
  }
  return out;
}

// All frames of the recording, decoded once.
const std::vector<std::vector<cv::Mat>>& recording_frames() {
  static const std::vector<std::vector<cv::Mat>> frames = decode_sets(*fixture().reader);
  return frames;
}

// The avatar config's multi-view tracker for `reader`'s cameras, fitting
// `aam_model` with `config`, and with the config's expression fit unless
// `fit_config` is given.
std::unique_ptr<MultiViewFaceTracker> make_multiview_tracker(const SequenceReader& reader,
                                                             const std::filesystem::path& aam_model,
                                                             const MultiViewTrackerConfig& config,
                                                             const std::optional<ExpressionFitter::Config>& fit_config = {}) {
  const PipelineFixture& fx = fixture();
  const AamSettings aam = AamSettings::load(fx.avatar.aam_config);
  IcAamFitter::Config fit = aam.fit;
  fit.failure_residual_rms = fx.avatar.fit_failure_residual_rms;
  const DeformableFaceModel face(fx.avatar.face, fx.avatar.face_seed, std::nullopt, test::data_root());
  std::vector<PinholeCamera> cameras;
  for (const SequenceCamera& c : reader.description().cameras) cameras.push_back(c.camera);
  return std::make_unique<MultiViewFaceTracker>(std::make_shared<const AamModel>(AamModel::load(aam_model)), fit,
                                                aam.detect, face.landmark_model(), fit_config.value_or(fx.avatar.avatar.fit), cameras,
                                                fx.avatar.avatar.ignore_ibug, config);
}

std::unique_ptr<MultiViewFaceTracker> make_multiview_tracker() {
  return make_multiview_tracker(*fixture().reader, fixture().avatar.aam_model, fixture().avatar.multiview);
}

// Median over frames of the mean distance (px) between the tracker's
// projected 68 landmarks and the ground truth in camera `c`, over the
// visible landmarks with IMM partners (what the pipeline reports).
struct TrackedError {
  std::vector<double> per_frame;  // NaN where camera c was not placed
  double median() const {
    std::vector<double> v;
    for (double e : per_frame)
      if (std::isfinite(e)) v.push_back(e);
    if (v.empty()) return std::numeric_limits<double>::infinity();
    std::sort(v.begin(), v.end());
    return v[v.size() / 2];
  }
};

double frame_error(const MultiViewFrame& r, const FrameGroundTruth& gt, std::size_t c) {
  if (!r.fitted() || r.views[c].model_px.size() != 68) return std::numeric_limits<double>::quiet_NaN();
  double sum = 0;
  int n = 0;
  for (const LandmarkCorrespondence& k : imm_to_ibug68()) {
    const auto ib = static_cast<std::size_t>(k.ibug);
    if (!gt.landmarks_visible[c][ib]) continue;
    sum += glm::length(r.views[c].model_px[ib] - gt.landmarks_px[c][ib]);
    ++n;
  }
  return n ? sum / n : std::numeric_limits<double>::quiet_NaN();
}

// Runs the tracker over the recording; `image_for(frame, camera)` may blank
// or skip (return false) a camera's frame.
std::vector<TrackedError> run_multiview(MultiViewFaceTracker& tracker, std::vector<MultiViewFrame>* frames_out,
                                        const std::function<bool(std::uint64_t, std::size_t, cv::Mat&)>& image_for = {}) {
  const auto& frames = recording_frames();
  std::vector<TrackedError> errors(2);
  for (std::uint64_t f = 0; f < frames.size(); ++f) {
    std::vector<cv::Mat> set = frames[f];
    bool any = false;
    for (std::size_t c = 0; c < set.size(); ++c) {
      // A copy to edit: Mat copies share pixels, and `image = Mat::zeros(...)`
      // writes into them (it blanked the shared recording for later tests).
      if (image_for) set[c] = set[c].clone();
      if (image_for && !image_for(f, c, set[c])) set[c] = cv::Mat();
      any = any || !set[c].empty();
    }
    if (!any) continue;  // a dropped set
    const MultiViewFrame r = tracker.track(set, f);
    const FrameGroundTruth* gt = fixture().reader->ground_truth_for(f);
    for (std::size_t c = 0; c < errors.size(); ++c) errors[c].per_frame.push_back(gt ? frame_error(r, *gt, c) : NAN);
    if (frames_out) frames_out->push_back(r);
  }
  return errors;
}

// The 3D face fitted in both views at once follows the recording: every
// view is placed, and within a few pixels of the truth.
TEST(MultiViewTracker, FollowsTheRecordingInBothViews) {
  REQUIRE_FIXTURE();
  const auto tracker = make_multiview_tracker();
  std::vector<MultiViewFrame> frames;
  const std::vector<TrackedError> e = run_multiview(*tracker, &frames);
  std::size_t fitted = 0, acquisitions = 0;
  for (const MultiViewFrame& r : frames) {
    fitted += r.fitted() ? 1 : 0;
    acquisitions += r.state == MultiViewFrame::State::kAcquired ? 1 : 0;
  }
  std::printf("multi-view: %zu of %zu sets fitted, %zu acquisitions; landmark error median %.2f / %.2f px\n", fitted,
              frames.size(), acquisitions, e[0].median(), e[1].median());
  EXPECT_EQ(fitted, frames.size());
  EXPECT_EQ(acquisitions, 1u) << "the face is acquired once (the periodic cascade check never contradicts it)";
  EXPECT_LT(e[0].median(), 8.0);
  EXPECT_LT(e[1].median(), 8.0);
}

// Five dropped sets cost nothing: the prediction carries the pose across
// the gap and no view is re-detected.
TEST(MultiViewTracker, BridgesFiveDroppedFramesWithoutRedetection) {
  REQUIRE_FIXTURE();
  const auto tracker = make_multiview_tracker();
  std::vector<MultiViewFrame> frames;
  const std::vector<TrackedError> e =
      run_multiview(*tracker, &frames, [](std::uint64_t f, std::size_t, cv::Mat&) { return f < 8 || f > 12; });
  std::size_t acquisitions_after_gap = 0;
  for (std::size_t i = 8; i < frames.size(); ++i)
    acquisitions_after_gap += frames[i].state == MultiViewFrame::State::kAcquired ? 1 : 0;
  std::printf("after 5 dropped frames: state %d, landmark error median %.2f / %.2f px\n", static_cast<int>(frames[8].state),
              e[0].median(), e[1].median());
  EXPECT_EQ(frames[8].state, MultiViewFrame::State::kTracking) << "the first set after the gap is tracked, not re-acquired";
  EXPECT_EQ(acquisitions_after_gap, 0u);
  EXPECT_LT(e[0].median(), 8.0);
}

// One camera losing the face (blanked for ten frames) leaves the other on
// it: the face stays fitted from the remaining view, whose error stays
// close to the unoccluded run's, and the lost view is placed again after.
TEST(MultiViewTracker, OneCameraLosingTheFaceLeavesTheOtherTracked) {
  REQUIRE_FIXTURE();
  const auto both = make_multiview_tracker();
  const std::vector<TrackedError> clear = run_multiview(*both, nullptr);
  const auto tracker = make_multiview_tracker();
  std::vector<MultiViewFrame> frames;
  const std::vector<TrackedError> occluded = run_multiview(*tracker, &frames, [](std::uint64_t f, std::size_t c, cv::Mat& image) {
    if (c == 1 && f >= 6 && f < 16) image = cv::Mat::zeros(image.size(), image.type());
    return true;
  });
  std::size_t fitted = 0, used_one = 0;
  for (std::size_t i = 6; i < 16; ++i) {
    fitted += frames[i].fitted() ? 1 : 0;
    used_one += frames[i].views_used == 1 ? 1 : 0;
  }
  std::printf("camera 1 blanked for 10 frames: %zu fitted, %zu from camera 0 alone; camera 0 error median %.2f px "
              "(%.2f unoccluded)\n",
              fitted, used_one, occluded[0].median(), clear[0].median());
  EXPECT_EQ(fitted, 10u);
  EXPECT_GE(used_one, 9u) << "the blank view is not used";
  EXPECT_LT(occluded[0].median(), 1.5 * clear[0].median() + 1.0);
  EXPECT_TRUE(frames.back().fitted());
  EXPECT_EQ(frames.back().views[1].outcome, MultiViewView::Outcome::kUsed) << "the lost view is back";
}

// The periodic cascade check (verify_every_frames) raises no false alarm on
// a face that is tracked well: asked in every frame (a new check starts when
// the last has answered), it never sends the tracker back to the cascade,
// and the error is the unchecked run's.
TEST(MultiViewTracker, TheCascadeCheckLeavesAGoodTrackAlone) {
  REQUIRE_FIXTURE();
  MultiViewTrackerConfig every_frame = fx.avatar.multiview;
  every_frame.verify_every_frames = 1;
  const auto checked = make_multiview_tracker(*fx.reader, fx.avatar.aam_model, every_frame);
  std::vector<MultiViewFrame> frames;
  const std::vector<TrackedError> e = run_multiview(*checked, &frames);
  std::size_t acquisitions = 0, checks = 0;
  for (const MultiViewFrame& r : frames) {
    acquisitions += r.state == MultiViewFrame::State::kAcquired ? 1 : 0;
    for (const MultiViewView& v : r.views) checks += v.detector_ran ? 1 : 0;
  }
  const std::vector<TrackedError> plain = run_multiview(*make_multiview_tracker(), nullptr);
  std::printf("cascade check every frame: %zu cascade runs, %zu acquisitions; error median %.2f px (%.2f unchecked)\n",
              checks, acquisitions, e[0].median(), plain[0].median());
  EXPECT_EQ(acquisitions, 1u);
  EXPECT_GE(checks, 2u) << "checks ran, one after another";
  EXPECT_NEAR(e[0].median(), plain[0].median(), 1e-9);
}

// A camera that sees the face turned further than view_min_facing_cos is
// left out of the fit (a 2D AAM far beyond its training poses still follows
// the 3D face it is tied to, and drags the pose), and the other camera
// carries the track alone. The threshold is put between the two cameras'
// true viewing angles, so the test knows which view must go.
TEST(MultiViewTracker, ACameraTheFaceTurnsAwayFromIsLeftOut) {
  REQUIRE_FIXTURE();
  const SequenceReader& reader = *fx.reader;
  const auto viewing_cos = [&](const FrameGroundTruth& gt, std::size_t c) {
    const glm::dvec3 forward = gt.head_R * glm::dvec3(0, 0, 1);
    return glm::dot(forward, glm::normalize(reader.description().cameras[c].camera.center() - gt.head_t));
  };
  // The median over frames of each camera's viewing cosine: the camera the
  // face turns from is the one with the lower.
  std::array<std::vector<double>, 2> cosines;
  for (std::uint64_t f = 0; f < recording_frames().size(); ++f)
    if (const FrameGroundTruth* gt = reader.ground_truth_for(f))
      for (std::size_t c = 0; c < 2; ++c) cosines[c].push_back(viewing_cos(*gt, c));
  for (auto& v : cosines) std::sort(v.begin(), v.end());
  const std::size_t away = cosines[0][cosines[0].size() / 2] < cosines[1][cosines[1].size() / 2] ? 0 : 1;
  const double cut = 0.5 * (cosines[away][cosines[away].size() / 2] + cosines[1 - away][cosines[1 - away].size() / 2]);
  MultiViewTrackerConfig config = fx.avatar.multiview;
  config.view_min_facing_cos = cut;
  config.view_full_facing_cos = cut;
  const auto tracker = make_multiview_tracker(reader, fx.avatar.aam_model, config);
  std::vector<MultiViewFrame> frames;
  const std::vector<TrackedError> e = run_multiview(*tracker, &frames);
  std::size_t fitted = 0, left_out = 0, must_leave = 0, used_while_away = 0;
  for (std::size_t i = 0; i < frames.size(); ++i) {
    const MultiViewFrame& r = frames[i];
    fitted += r.fitted() ? 1 : 0;
    if (r.state != MultiViewFrame::State::kTracking) continue;  // acquisition fits every detected view
    const FrameGroundTruth* gt = reader.ground_truth_for(i);
    if (!gt) continue;
    // The gate judges the predicted pose; a margin of ~3 degrees keeps the
    // test off the frames where prediction and truth straddle the cut.
    if (viewing_cos(*gt, away) < cut - 0.03) {
      ++must_leave;
      used_while_away += r.views[away].outcome == MultiViewView::Outcome::kUsed ? 1 : 0;
    }
    left_out += r.views[away].outcome == MultiViewView::Outcome::kTurnedAway ? 1 : 0;
  }
  std::printf("facing cut %.3f (camera %zu turned from): %zu of %zu sets fitted; the view left out in %zu tracked sets, "
              "used in %zu of the %zu well past the cut; camera %zu error median %.2f px\n",
              cut, away, fitted, frames.size(), left_out, used_while_away, must_leave, 1 - away, e[1 - away].median());
  EXPECT_EQ(fitted, frames.size()) << "the other camera carries the track";
  EXPECT_GT(must_leave, 0u);
  EXPECT_EQ(used_while_away, 0u);
  EXPECT_LT(e[1 - away].median(), 8.0);
}

// The neutral calibration (neutral_calibration_frames): after the first
// tracked frames of a neutral face the model's landmarks sit where the AAMs
// place them on that face, so on the neutral frames that follow the AAMs
// and the 3D face's projection agree more closely than without it, and no
// more weight appears on shapes that are off. Side by side on the same
// recording (neutral until frame 18).
TEST(MultiViewTracker, TheNeutralCalibrationMovesTheModelToWhereTheAamsSeeTheNeutralFace) {
  REQUIRE_FIXTURE();
  struct Neutral {
    double disagreement_px = 0;  // mean over the used views of the later neutral frames
    double max_off_weight = 0;
    double rotation_deg = 0;     // median over the later neutral frames
  };
  const auto measure = [&](int calibration_frames) {
    MultiViewTrackerConfig config = fx.avatar.multiview;
    config.neutral_calibration_frames = calibration_frames;
    const auto tracker = make_multiview_tracker(*fx.reader, fx.avatar.aam_model, config);
    std::vector<MultiViewFrame> frames;
    run_multiview(*tracker, &frames);
    Neutral n;
    int views = 0;
    std::vector<double> rotation;
    for (std::size_t f = 10; f < frames.size(); ++f) {
      const FrameGroundTruth* gt = fx.reader->ground_truth_for(f);
      if (!gt || !frames[f].fitted()) continue;
      if (*std::max_element(gt->expression_weights.begin(), gt->expression_weights.end()) > 0.02f) continue;
      for (const MultiViewView& v : frames[f].views)
        if (v.outcome == MultiViewView::Outcome::kUsed) {
          n.disagreement_px += v.disagreement_px;
          ++views;
        }
      for (float w : frames[f].weights) n.max_off_weight = std::max(n.max_off_weight, static_cast<double>(w));
      rotation.push_back(test::rotation_error_deg(frames[f].head_R, gt->head_R));
    }
    EXPECT_GT(views, 4) << "later neutral frames with used views";
    n.disagreement_px /= std::max(views, 1);
    std::sort(rotation.begin(), rotation.end());
    n.rotation_deg = rotation.empty() ? NAN : rotation[rotation.size() / 2];
    return n;
  };
  const Neutral off = measure(0), on = measure(fx.avatar.multiview.neutral_calibration_frames);
  std::printf("neutral frames after the calibration (%d frames): AAM-to-model disagreement %.2f px (%.2f without), "
              "largest weight %.3f (%.3f), rotation error median %.2f deg (%.2f)\n",
              fx.avatar.multiview.neutral_calibration_frames, on.disagreement_px, off.disagreement_px, on.max_off_weight,
              off.max_off_weight, on.rotation_deg, off.rotation_deg);
  ASSERT_GT(fx.avatar.multiview.neutral_calibration_frames, 0) << "the shipped config calibrates";
  EXPECT_LT(on.disagreement_px, 0.8 * off.disagreement_px);
  EXPECT_LE(on.max_off_weight, off.max_off_weight + 0.02);
}

// The calibration frames are fitted as the neutral face they are taken to
// be, weights held at 0, so the calibration does not depend on what a first
// fit read into the AAMs' biases. Frames dropped right after the first
// acquisition (a realtime graph drops the sets that arrive while the
// cascade runs) changed that: on the 4-camera ring, realtime, the largest
// weight on a shape that is off over the neutral frames varied 0.118-0.159
// from run to run. Side by side, with and without three sets dropped after
// the first: the later neutral frames agree.
TEST(MultiViewTracker, TheCalibrationFramesAreFittedAsNeutralWhateverWasDroppedBefore) {
  REQUIRE_FIXTURE();
  const int calibration_frames = fx.avatar.multiview.neutral_calibration_frames;
  ASSERT_GT(calibration_frames, 0) << "the shipped config calibrates";
  struct Run {
    float calibration_max_weight = 0;  // over the calibration frames
    double later_max_off_weight = 0;   // over the neutral frames after them
    int later_neutral_frames = 0;
  };
  const auto measure = [&](bool drop) {
    const auto kept = [drop](std::uint64_t f) { return !drop || f < 2 || f > 4; };
    const auto tracker = make_multiview_tracker(*fx.reader, fx.avatar.aam_model, fx.avatar.multiview);
    std::vector<MultiViewFrame> frames;
    run_multiview(*tracker, &frames, [&kept](std::uint64_t f, std::size_t, cv::Mat&) { return kept(f); });
    Run r;
    int tracked = 0;
    std::uint64_t f = 0;
    for (const MultiViewFrame& frame : frames) {
      while (!kept(f)) ++f;  // run_multiview returns no frame for a dropped set
      const FrameGroundTruth* gt = fx.reader->ground_truth_for(f++);
      if (frame.state != MultiViewFrame::State::kTracking) continue;
      const float w = frame.weights.empty() ? 0.0f : *std::max_element(frame.weights.begin(), frame.weights.end());
      if (tracked++ < calibration_frames) {
        r.calibration_max_weight = std::max(r.calibration_max_weight, w);
      } else if (gt && *std::max_element(gt->expression_weights.begin(), gt->expression_weights.end()) <= 0.02f) {
        r.later_max_off_weight = std::max(r.later_max_off_weight, static_cast<double>(w));
        ++r.later_neutral_frames;
      }
    }
    return r;
  };
  const Run all = measure(false), dropped = measure(true);
  std::printf("calibration frames' largest weight %.3f / %.3f (all / 3 sets dropped after the first); later neutral "
              "frames (%d / %d): largest off weight %.3f / %.3f\n",
              all.calibration_max_weight, dropped.calibration_max_weight, all.later_neutral_frames,
              dropped.later_neutral_frames, all.later_max_off_weight, dropped.later_max_off_weight);
  EXPECT_EQ(all.calibration_max_weight, 0.0f);
  EXPECT_EQ(dropped.calibration_max_weight, 0.0f);
  ASSERT_GT(all.later_neutral_frames, 4);
  ASSERT_GT(dropped.later_neutral_frames, 4);
  EXPECT_LE(all.later_max_off_weight, 0.15);
  EXPECT_LE(dropped.later_max_off_weight, 0.15);
  EXPECT_NEAR(all.later_max_off_weight, dropped.later_max_off_weight, 0.03);
}

// The calibrated neutral keeps no rigid motion: offsets that together turn
// or shift the face would be the calibration frames' pose error, which the
// model would then carry into every later pose. Over the calibrated
// landmarks (those some AAM vertex observes), the best-fit rigid motion from the
// model's neutral to the calibrated one is the identity, while the
// landmarks did move (the landmarks no AAM vertex observes move with that
// motion taken out, and are left out here).
TEST(MultiViewTracker, TheCalibratedNeutralKeepsNoRigidMotion) {
  REQUIRE_FIXTURE();
  const auto tracker = make_multiview_tracker();
  const std::vector<glm::dvec3> before = tracker->face().neutral;
  run_multiview(*tracker, nullptr);
  const std::vector<glm::dvec3>& after = tracker->face().neutral;
  ASSERT_EQ(after.size(), before.size());
  std::vector<double> calibrated(before.size(), 0.0);
  const std::vector<std::vector<int>>& observers = tracker->links().landmark_vertices;
  for (std::size_t l = 0; l < calibrated.size() && l < observers.size(); ++l) calibrated[l] = observers[l].empty() ? 0.0 : 1.0;
  double longest = 0;
  for (std::size_t l = 0; l < before.size(); ++l)
    if (calibrated[l] > 0) longest = std::max(longest, glm::length(after[l] - before[l]));
  const std::optional<RigidPose> rigid = weighted_kabsch(before, after, calibrated);
  ASSERT_TRUE(rigid.has_value());
  const double turn_deg = rotation_angle(rigid->R) * 57.29577951308232;
  std::printf("calibrated neutral: longest offset %.2f mm; its rigid part %.2g deg, %.2g mm\n", longest * 1e3, turn_deg,
              glm::length(rigid->t) * 1e3);
  EXPECT_GT(longest, 1e-4) << "the calibration moved the landmarks";
  EXPECT_LT(turn_deg, 1e-6);
  EXPECT_LT(glm::length(rigid->t), 1e-9);
}

// When the neutral calibration is applied, the tracker's AAM takes on the
// face's own appearance (person_appearance_blend, from the calibration
// views that see the face straight on) and tracks with it from then on. Its
// template then matches the face it tracks: side by side with the generic
// model, the AAM fits after the calibration leave a smaller appearance
// residual, and the landmarks stay as close to the truth.
TEST(MultiViewTracker, TracksWithThePersonsOwnAppearanceAfterTheCalibration) {
  REQUIRE_FIXTURE();
  ASSERT_GT(fx.avatar.multiview.person_appearance_blend, 0.0) << "the shipped config learns the person's appearance";
  struct Run {
    double residual = 0;  // mean over the used views of the frames after the calibration
    double landmark_px = 0;
  };
  const auto measure = [&](double blend) {
    MultiViewTrackerConfig config = fx.avatar.multiview;
    config.person_appearance_blend = blend;
    const auto tracker = make_multiview_tracker(*fx.reader, fx.avatar.aam_model, config);
    std::vector<MultiViewFrame> frames;
    const std::vector<TrackedError> errors = run_multiview(*tracker, &frames);
    Run r;
    int views = 0;
    for (std::size_t f = static_cast<std::size_t>(config.neutral_calibration_frames) + 2; f < frames.size(); ++f)
      for (const MultiViewView& v : frames[f].views)
        if (v.outcome == MultiViewView::Outcome::kUsed) {
          r.residual += v.fit.residual_rms;
          ++views;
        }
    EXPECT_GT(views, 10);
    r.residual /= std::max(views, 1);
    r.landmark_px = 0.5 * (errors[0].median() + errors[1].median());
    return r;
  };
  const Run generic = measure(0.0), person = measure(fx.avatar.multiview.person_appearance_blend);
  std::printf("after the calibration: AAM residual %.3f with the person's appearance (%.3f generic); landmark error "
              "median %.2f px (%.2f)\n",
              person.residual, generic.residual, person.landmark_px, generic.landmark_px);
  EXPECT_LT(person.residual, 0.9 * generic.residual);
  EXPECT_LT(person.landmark_px, generic.landmark_px + 0.3);
}

// The same recording through the streaming graph with method: multiview:
// every view is placed, and the avatar's weights come out of the 3D fit.
TEST(MultiViewTracker, DrivesTheAvatarThroughTheGraph) {
  REQUIRE_FIXTURE();
  PipelineConfig c = fixture().avatar;
  c.tracking_method = PipelineConfig::TrackingMethod::kMultiView;
  c.avatar.fit = fixture().multiview_fit;
  TrackingAccuracy accuracy(*fixture().reader, DeformableFaceModel(c.face, c.face_seed, std::nullopt, test::data_root()).expression_names());
  PipelineHooks hooks;
  hooks.on_frame = [&](const PipelineFrame& f) { accuracy.add(f); };
  StreamingPipeline p(c, fast(), test::data_root(), hooks);
  p.run();
  const AccuracySummary a = accuracy.summary(5);
  std::printf("graph, multi-view: tracked %zu of %zu views; landmark error median %.2f px; rotation %.2f deg; %zu fitted sets\n",
              a.tracked_views, a.views, a.landmark_error_px_median, a.head_rotation_error_deg_median, a.expression_frames);
  EXPECT_EQ(a.tracked_views, a.views);
  EXPECT_EQ(a.expression_frames, fixture().frames);
  EXPECT_LT(a.landmark_error_px_median, 8.0);
}

// ---------------------------------------------------------------- a yaw sweep, with a 68-point AAM trained on renders

// The shipped multi-view settings for a render-trained 68-point model.
MultiViewTrackerConfig render_model_tracker_config() {
  MultiViewTrackerConfig c = fixture().avatar.multiview;
  c.shape_prior_at_start = true;  // as configs/avatar-replay.yaml for its render-trained model
  return c;
}

// A short rig clip, recorded and decoded once.
struct RecordedClip {
  bool ready = false;
  std::string skip_reason;
  std::unique_ptr<SequenceReader> reader;
  std::vector<std::vector<cv::Mat>> frames;

  /// Records `rig` into a fresh temporary directory named `name` and decodes it.
  void record(const RigConfig& rig, const std::string& name) {
    const auto dir = test::temp_dir(name);
    run_virtual_rig(rig, dir / "sequence", test::data_root(), name, {});
    reader = std::make_unique<SequenceReader>(dir / "sequence");
    frames = decode_sets(*reader);
    ready = true;
  }
};

// The head turns from 0 to 40 degrees of yaw in one second (a quarter of a
// 4 s sine), neutral and without pitch, roll or sway, seen by rig-2cam's
// cameras. The tracker's AAM is of the shipped kind (68 points, trained on
// rig renders of the held-in faces, configs/aam-training-renders.yaml) at a
// seventh of tools/demo's images, so that it trains in seconds; its feature
// image is DoG, where tools/demo's model is intensity.
struct SweepFixture : RecordedClip {
  std::filesystem::path model;
};

SweepFixture& sweep_fixture() {
  static SweepFixture f = [] {
    SweepFixture x;
    if (!fixture().ready) {
      x.skip_reason = fixture().skip_reason;
      return x;
    }
    const DataRoot root = test::data_root();
    const auto dir = test::temp_dir("yaw_sweep");
    AamRenderConfig renders = AamRenderConfig::load(project_config_dir() / "aam-training-renders.yaml");
    renders.count = 60;
    renders.renders_per_face = 20;
    render_aam_training_set(renders, dir / "renders", root, {});
    const AamSettings aam = AamSettings::load(project_config_dir() / "aam.yaml");
    FaceDetector detector(aam.detect);
    std::vector<AamTrainingSample> samples;
    for (int i = 0; i < renders.count; ++i) {
      char stem[16];
      std::snprintf(stem, sizeof stem, "%05d", i);
      samples.push_back(load_training_sample(dir / "renders" / (std::string(stem) + ".png"),
                                             dir / "renders" / (std::string(stem) + ".pts"), detector));
    }
    AamTrainingConfig training = aam.training;
    training.variant = FeatureVariant::kDog;
    training.shape.retained_variance = 0.998;  // as tools/demo: renders put most shape variance in the pose
    x.model = dir / "rig68-dog.model";
    train_aam(samples, training).save(x.model);

    RigConfig rig = RigConfig::load(project_config_dir() / "rig-2cam.yaml");
    rig.duration_s = 1.0;
    rig.face.points = 60000;
    rig.motion = RigConfig::Motion{};
    rig.motion.yaw_deg = 40.0;
    rig.motion.yaw_period_s = 4.0;
    rig.motion.pitch_deg = rig.motion.roll_deg = rig.motion.sway_m = 0.0;
    rig.pulses.clear();
    rig.blink_interval_s = 0.0;
    x.record(rig, "yaw_sweep_clip");
    return x;
  }();
  return f;
}

// Sweeping from frontal to 40 degrees of yaw, the tracker holds the face in
// both views without re-detection, and its landmarks and pose stay within
// issue 21's goals in every 10-degree band: landmarks <= 3 px median and
// <= 8 px p95, rotation <= 8 degrees at worst, the acquired first frame
// included. The median rotation goal (<= 2 degrees) needs tools/demo's
// 400-render model (on this sweep through `facestream avatar`: 0.88 median,
// 2.8 max); the 60 renders here hold 2-4 degrees per band, 2.7 over the
// sweep, so that bound is 3.5.
TEST(MultiViewTracker, HoldsAYawSweepFromFrontalTo40Degrees) {
  SweepFixture& sw = sweep_fixture();
  if (!sw.ready) GTEST_SKIP() << sw.skip_reason;
  const MultiViewTrackerConfig shipped = render_model_tracker_config();
  const auto tracker_ptr = make_multiview_tracker(*sw.reader, sw.model, shipped);
  MultiViewFaceTracker& tracker = *tracker_ptr;
  const std::size_t camera_count = tracker.camera_count();
  struct Band {
    std::vector<double> landmark_px, rotation_deg;
  };
  std::array<Band, 4> bands;
  std::vector<double> all_rotation;
  std::size_t fitted = 0, acquisitions = 0;
  for (std::uint64_t f = 0; f < sw.frames.size(); ++f) {
    const MultiViewFrame r = tracker.track(sw.frames[f], f);
    const FrameGroundTruth* gt = sw.reader->ground_truth_for(f);
    ASSERT_NE(gt, nullptr);
    acquisitions += r.state == MultiViewFrame::State::kAcquired ? 1 : 0;
    if (!r.fitted()) continue;
    ++fitted;
    const double yaw = std::abs(std::atan2(gt->head_R[2][0], gt->head_R[2][2])) * 180.0 / 3.14159265358979;
    Band& band = bands[std::min<std::size_t>(3, static_cast<std::size_t>(yaw / 10.0))];
    for (std::size_t c = 0; c < camera_count; ++c) {
      double sum = 0;
      int n = 0;
      for (const LandmarkCorrespondence& k : imm_to_ibug68()) {
        const auto ib = static_cast<std::size_t>(k.ibug);
        if (!gt->landmarks_visible[c][ib]) continue;
        sum += glm::length(r.views[c].model_px[ib] - gt->landmarks_px[c][ib]);
        ++n;
      }
      if (n) band.landmark_px.push_back(sum / n);
    }
    const double deg = test::rotation_error_deg(r.head_R, gt->head_R);
    band.rotation_deg.push_back(deg);
    all_rotation.push_back(deg);
  }
  const auto quantile = [](std::vector<double> v, double q) {
    if (v.empty()) return std::numeric_limits<double>::infinity();
    std::sort(v.begin(), v.end());
    return v[std::min(v.size() - 1, static_cast<std::size_t>(q * static_cast<double>(v.size())))];
  };
  std::printf("yaw sweep 0-40 deg: %zu of %zu sets fitted, %zu acquisitions\n", fitted, sw.frames.size(), acquisitions);
  for (std::size_t b = 0; b < bands.size(); ++b) {
    const Band& band = bands[b];
    std::printf("  yaw %2zu-%2zu deg: %zu sets, landmarks median %.2f p95 %.2f px, rotation median %.2f max %.2f deg\n",
                10 * b, 10 * b + 10, band.rotation_deg.size(), quantile(band.landmark_px, 0.5),
                quantile(band.landmark_px, 0.95), quantile(band.rotation_deg, 0.5), quantile(band.rotation_deg, 1.0));
    ASSERT_FALSE(band.rotation_deg.empty()) << "the sweep passes through " << 10 * b << "-" << 10 * b + 10 << " degrees";
    EXPECT_LE(quantile(band.landmark_px, 0.5), 3.0) << "band " << b;
    EXPECT_LE(quantile(band.landmark_px, 0.95), 8.0) << "band " << b;
    EXPECT_LE(quantile(band.rotation_deg, 1.0), 8.0) << "band " << b;
  }
  std::printf("  rotation over the sweep: median %.2f deg\n", quantile(all_rotation, 0.5));
  EXPECT_EQ(fitted, sw.frames.size());
  EXPECT_EQ(acquisitions, 1u) << "the face is acquired once, never lost";
  EXPECT_LE(quantile(all_rotation, 0.5), 3.5) << "this 60-render model; the goal of 2 degrees is met by tools/demo's 400-render one";
}

// A clip for the rigid pass: rig-2cam's camera pair and head motion, the
// jaw opening wide once the neutral calibration is done, nothing else moving
// (no blink, no other shape), tracked with the yaw sweep's render-trained model.
RecordedClip& jaw_fixture() {
  static RecordedClip f = [] {
    RecordedClip x;
    const SweepFixture& sw = sweep_fixture();
    if (!sw.ready) {
      x.skip_reason = sw.skip_reason;
      return x;
    }
    RigConfig rig = RigConfig::load(project_config_dir() / "rig-2cam.yaml");
    rig.duration_s = 1.6;
    rig.face.points = 60000;
    rig.pulses = {RigConfig::Pulse{"jawOpen", 0.4, 1.2, 0.9}};
    rig.blink_interval_s = 0.0;
    x.record(rig, "jaw_clip");
    return x;
  }();
  return f;
}

// What a tracker makes of the jaw clip.
struct JawClipRun {
  double brows = 0;         // mean fitted browInnerUp, L and R, while the jaw is open (true jawOpen >= 0.2)
  double rotation_deg = 0;  // mean head rotation error over the same frames
  double jaw_error = 0;     // mean |fitted - true| jawOpen over them
  int frames = 0;           // those frames
  double neutral_max = 0;   // largest fitted weight on a tracked frame with every true weight below 0.05
};

JawClipRun track_jaw_clip(RecordedClip& jf, const MultiViewTrackerConfig& config, const ExpressionFitter::Config& fit) {
  const std::vector<std::string>& names = jf.reader->description().ground_truth->expressions;
  const auto index_of = [&](const char* name) {
    return static_cast<std::size_t>(std::find(names.begin(), names.end(), name) - names.begin());
  };
  const std::size_t jaw = index_of("jawOpen"), brow_l = index_of("browInnerUp_L"), brow_r = index_of("browInnerUp_R");
  JawClipRun r;
  if (std::max({jaw, brow_l, brow_r}) >= names.size()) {
    ADD_FAILURE() << "the jaw clip's truth lacks jawOpen or browInnerUp_L/_R";
    return r;  // no frames: the callers' frame-count assertion stops them
  }
  const auto tracker = make_multiview_tracker(*jf.reader, sweep_fixture().model, config, fit);
  for (std::uint64_t f = 0; f < jf.frames.size(); ++f) {
    const MultiViewFrame m = tracker->track(jf.frames[f], f);
    const FrameGroundTruth* gt = jf.reader->ground_truth_for(f);
    if (!gt || !m.fitted()) continue;
    if (std::all_of(gt->expression_weights.begin(), gt->expression_weights.end(), [](float w) { return w < 0.05f; }))
      for (float w : m.weights) r.neutral_max = std::max(r.neutral_max, static_cast<double>(w));
    if (gt->expression_weights[jaw] < 0.2f) continue;
    EXPECT_EQ(gt->expression_weights[brow_l] + gt->expression_weights[brow_r], 0.0f) << "frame " << f;
    r.brows += 0.5 * (m.weights[brow_l] + m.weights[brow_r]);
    r.jaw_error += std::abs(m.weights[jaw] - gt->expression_weights[jaw]);
    r.rotation_deg += test::rotation_error_deg(m.head_R, gt->head_R);
    ++r.frames;
  }
  const double n = std::max(r.frames, 1);
  r.brows /= n;
  r.rotation_deg /= n;
  r.jaw_error /= n;
  return r;
}

// The opening jaw moves the mouth corners, two of the rigid landmarks, and
// a frame's prediction knows only part of it. Counted fully in the rigid
// pass, the corners tilt the head, and the joint pass, which keeps that
// pose, explains the tilt with other shapes (on the 4-camera ring, both
// brows raised by 0.15-0.3) and opens the jaw less. Counted as far as the
// predicted expression leaves them in place, they leave the head alone.
TEST(MultiViewTracker, AnOpeningJawDoesNotTiltTheHead) {
  RecordedClip& jf = jaw_fixture();
  if (!jf.ready) GTEST_SKIP() << jf.skip_reason;
  const MultiViewTrackerConfig shipped = render_model_tracker_config();
  ASSERT_GT(shipped.rigid_expression_scale_m, 0.0) << "the shipped config weighs the rigid landmarks";
  MultiViewTrackerConfig full_config = shipped;
  full_config.rigid_expression_scale_m = 0.0;
  const ExpressionFitter::Config& fit = fixture().avatar.avatar.fit;
  const JawClipRun full = track_jaw_clip(jf, full_config, fit), weighed = track_jaw_clip(jf, shipped, fit);
  std::printf("while the jaw is open (%d frames), rigid landmarks weighed by the predicted expression / counted fully: "
              "brows %.3f / %.3f, rotation error %.2f / %.2f deg, jawOpen error %.3f / %.3f\n",
              weighed.frames, weighed.brows, full.brows, weighed.rotation_deg, full.rotation_deg, weighed.jaw_error,
              full.jaw_error);
  ASSERT_GE(weighed.frames, 20);
  EXPECT_LT(weighed.rotation_deg, full.rotation_deg);
  EXPECT_LT(weighed.jaw_error, full.jaw_error);
}

// One setting's A/B on the jaw clip: prints both runs, and checks that
// `changed` reads the open jaw closer to its truth than `baseline` while
// the still face before it stays within +0.02 of baseline's largest weight.
void expect_jaw_read_closer(const char* what, const JawClipRun& changed, const JawClipRun& baseline) {
  std::printf("while the jaw is open (%d frames), %s: jawOpen error %.3f / %.3f, brows %.3f / %.3f, "
              "rotation error %.2f / %.2f deg; still face, largest weight %.3f / %.3f\n",
              changed.frames, what, changed.jaw_error, baseline.jaw_error, changed.brows, baseline.brows,
              changed.rotation_deg, baseline.rotation_deg, changed.neutral_max, baseline.neutral_max);
  ASSERT_GE(changed.frames, 20);
  EXPECT_LT(changed.jaw_error, baseline.jaw_error);
  EXPECT_LE(changed.neutral_max, baseline.neutral_max + 0.02);
}

// configs/avatar-replay.yaml's expression fit, priors and all, shrinks an
// open jaw below its true weight; its relaxed refit fits the shapes the
// priors let move again with a quarter of the priors on them, and the jaw
// opens closer to its truth while the still face before it stays still.
TEST(MultiViewTracker, TheRelaxedRefitOpensTheJawCloserToItsTrueWeight) {
  RecordedClip& jf = jaw_fixture();
  if (!jf.ready) GTEST_SKIP() << jf.skip_reason;
  const ExpressionFitter::Config shipped = fixture().multiview_fit;
  ASSERT_GT(shipped.relaxed_min_weight, 0.0) << "configs/avatar-replay.yaml relaxes";
  ExpressionFitter::Config penalised = shipped;
  penalised.relaxed_min_weight = 0.0;
  const MultiViewTrackerConfig config = render_model_tracker_config();
  expect_jaw_read_closer("relaxed refit / none", track_jaw_clip(jf, config, shipped), track_jaw_clip(jf, config, penalised));
}

// configs/avatar-replay.yaml's output refit: the weights the tracker shows
// are its relaxed refit's support refitted with none of the priors, while
// the fit it starts the next frame from keeps them. The open jaw reads
// closer to its truth, the still face before it stays still, and the pose,
// which the output refit holds, is the same to the bit.
TEST(MultiViewTracker, TheOutputRefitShowsTheOpenJawCloserAndLeavesThePoseAlone) {
  RecordedClip& jf = jaw_fixture();
  if (!jf.ready) GTEST_SKIP() << jf.skip_reason;
  const ExpressionFitter::Config shipped = fixture().multiview_fit;
  ASSERT_LT(shipped.output_prior_scale, 1.0) << "configs/avatar-replay.yaml refits the output";
  ExpressionFitter::Config off = shipped;
  off.output_prior_scale = 1.0;
  const MultiViewTrackerConfig config = render_model_tracker_config();
  const JawClipRun on_run = track_jaw_clip(jf, config, shipped), off_run = track_jaw_clip(jf, config, off);
  expect_jaw_read_closer("output refit / none", on_run, off_run);
  EXPECT_EQ(on_run.rotation_deg, off_run.rotation_deg);
}

// multiview.joint_shape_prior_scale is read, defaults to the trained prior,
// and a value outside [0, 1] is a config error naming the key.
TEST(MultiViewTrackerConfig, ReadsTheJointPassesPriorScaleAndRejectsOneOutsideZeroToOne) {
  const auto read = [](const char* value) {
    const ConfigNode root = ConfigNode::parse(fmt::format("multiview:\n  joint_shape_prior_scale: {}\n", value), "p.yaml");
    return MultiViewTrackerConfig::from_config(root.child("multiview"));
  };
  EXPECT_DOUBLE_EQ(read("0.25").joint_shape_prior_scale, 0.25);
  EXPECT_DOUBLE_EQ(MultiViewTrackerConfig::from_config(ConfigNode::parse("multiview: {}\n", "p.yaml").child("multiview"))
                       .joint_shape_prior_scale,
                   1.0);
  EXPECT_FACESTREAM_ERROR(read("1.5"), ErrorCode::kConfig, "joint_shape_prior_scale");
  EXPECT_FACESTREAM_ERROR(read("-0.1"), ErrorCode::kConfig, "joint_shape_prior_scale");
}

// The joint passes' AAMs resume from the last pass's fits with their shape
// prior at that start, which holds each view short of the expression the
// image shows, and the 3D fit then reads less of it. With a tenth of the
// prior there (configs/avatar-replay.yaml) the jaw opens a little further
// (0.106 -> 0.103 of error here: the jaw is the best-seen shape). The gain is
// on the subtler shapes that tools/demo's 400-render model sees and this
// 60-render one hardly does (its brows reach 0.15 of 0.69 at any scale):
// on the recordings, the 4-camera ring's goal shapes 0.64 -> 0.57 (README).
TEST(MultiViewTracker, AWeakerShapePriorInTheJointPassesOpensTheJawFurther) {
  RecordedClip& jf = jaw_fixture();
  if (!jf.ready) GTEST_SKIP() << jf.skip_reason;
  const MultiViewTrackerConfig shipped = render_model_tracker_config();
  ASSERT_LT(shipped.joint_shape_prior_scale, 1.0) << "configs/avatar-replay.yaml weakens the joint passes' prior";
  MultiViewTrackerConfig trained = shipped;
  trained.joint_shape_prior_scale = 1.0;
  const ExpressionFitter::Config& fit = fixture().multiview_fit;
  expect_jaw_read_closer("joint passes' AAM prior as shipped / x1", track_jaw_clip(jf, shipped, fit),
                         track_jaw_clip(jf, trained, fit));
}

// multiview.weak_landmarks and weak_landmark_weight are read; by default
// no landmark is weak; an index outside iBUG-68 or a weight outside [0, 1]
// is a config error naming the key.
TEST(MultiViewTrackerConfig, ReadsTheWeakLandmarksAndRejectsBadOnes) {
  const auto read = [](const char* yaml) {
    const ConfigNode root = ConfigNode::parse(fmt::format("multiview:\n{}", yaml), "p.yaml");
    return MultiViewTrackerConfig::from_config(root.child("multiview"));
  };
  const MultiViewTrackerConfig c = read("  weak_landmarks: [60, 67]\n  weak_landmark_weight: 0.25\n");
  EXPECT_EQ(c.weak_landmarks, (std::vector<int>{60, 67}));
  EXPECT_DOUBLE_EQ(c.weak_landmark_weight, 0.25);
  const MultiViewTrackerConfig defaults = read("  {}\n");
  EXPECT_TRUE(defaults.weak_landmarks.empty());
  EXPECT_DOUBLE_EQ(defaults.weak_landmark_weight, 1.0);
  EXPECT_FACESTREAM_ERROR(read("  weak_landmarks: [60, 68]\n"), ErrorCode::kConfig, "weak_landmarks");
  EXPECT_FACESTREAM_ERROR(read("  weak_landmark_weight: 1.5\n"), ErrorCode::kConfig, "weak_landmark_weight");
  EXPECT_FACESTREAM_ERROR(read("  weak_landmark_weight: -0.1\n"), ErrorCode::kConfig, "weak_landmark_weight");
}

// The shipped configs weigh the inner lip contour (iBUG 60-67) half in the
// weights' 3D fit: it is the AAM's weakest evidence, and on the recordings
// that lowers every goal shape's error (rig-2cam 0.335 -> 0.311, the ring
// 0.567 -> 0.547, README). The inner lips are also where an open jaw shows
// most, yet at half weight the jaw is read better, not worse: on the jaw
// clip its error while open goes 0.103 -> 0.094 (asserted lower; 0.112 ->
// 0.103 before the output refit), the still face's largest weight 0.043 ->
// 0.048 (asserted within +0.02).
TEST(MultiViewTracker, HalfWeightInnerLipsReadTheOpenJawCloser) {
  RecordedClip& jf = jaw_fixture();
  if (!jf.ready) GTEST_SKIP() << jf.skip_reason;
  const MultiViewTrackerConfig shipped = render_model_tracker_config();
  ASSERT_EQ(shipped.weak_landmarks, (std::vector<int>{60, 61, 62, 63, 64, 65, 66, 67}))
      << "configs/avatar-replay.yaml names the inner lip contour";
  ASSERT_LT(shipped.weak_landmark_weight, 1.0);
  MultiViewTrackerConfig full = shipped;
  full.weak_landmark_weight = 1.0;
  const ExpressionFitter::Config& fit = fixture().multiview_fit;
  expect_jaw_read_closer("inner lips as shipped / x1", track_jaw_clip(jf, shipped, fit), track_jaw_clip(jf, full, fit));
}

}  // namespace
}  // namespace facestream
