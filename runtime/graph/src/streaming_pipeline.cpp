#include "facestream/runtime/streaming_pipeline.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <mutex>
#include <sstream>
#include <thread>

#include <fmt/format.h>
#include <nlohmann/json.hpp>
#include <spdlog/spdlog.h>
#include <tbb/flow_graph.h>
#include <tbb/task_group.h>

#include "facestream/aam/aam_settings.h"
#include "facestream/core/error.h"
#include "facestream/core/heap.h"
#include "facestream/avatar/expression_fitter.h"
#include "facestream/avatar/deformable_face.h"
#include "facestream/replay/sequence.h"
#include "facestream/resample/resample_config.h"
#include "facestream/runtime/frame_sync.h"
#include "stream_stages.h"

namespace facestream {
namespace {

double read_status_kib(const char* key) {
  std::ifstream in("/proc/self/status");
  std::string line;
  const std::string prefix = std::string(key) + ":";
  while (std::getline(in, line))
    if (line.rfind(prefix, 0) == 0) return std::stod(line.substr(prefix.size()));
  return 0.0;
}

/// Live cameras' calibration: camera `id` of the calibration (a
/// sequence.yaml with matching camera ids), or, without one, a `width`×`height`
/// camera of fov_y_deg at the world origin. `listed_in` names the file that
/// lists the cameras, for the error.
PinholeCamera live_camera(const PipelineConfig& config, const std::optional<SequenceDescription>& calibration,
                          const std::string& id, int w, int h, const std::string& listed_in) {
  if (calibration) {
    const auto k = calibration->find_camera(id);
    if (!k) fail(ErrorCode::kConfig, "{}: camera '{}' is not in the calibration {}", listed_in, id,
                 config.source.calibration.string());
    const PinholeCamera& c = calibration->cameras[*k].camera;
    // Intrinsics are in pixels of the calibrated size: at another size every
    // projection (and so the 3D fit) would be off.
    if (c.width != w || c.height != h)
      fail(ErrorCode::kConfig, "{}: camera '{}' captures {}x{}, but the calibration {} is for {}x{}: calibrate at the capture size",
           listed_in, id, w, h, config.source.calibration.string(), c.width, c.height);
    return c;
  }
  PinholeCamera cam;
  cam.id = id;
  cam.width = w;
  cam.height = h;
  cam.fy = cam.fx = 0.5 * h / std::tan(0.5 * config.source.fov_y_deg * 3.14159265358979323846 / 180.0);
  cam.cx = 0.5 * (w - 1);
  cam.cy = 0.5 * (h - 1);
  return cam;
}

std::optional<SequenceDescription> live_calibration(const PipelineConfig& config) {
  if (config.source.calibration.empty()) return std::nullopt;
  return load_sequence_description(config.source.calibration);
}

std::vector<PinholeCamera> v4l2_cameras(const PipelineConfig& config) {
  const ConfigNode root = ConfigNode::load_file(config.source.capture_config);
  const ConfigNode capture = root.child("capture");
  std::vector<PinholeCamera> cams;
  const std::optional<SequenceDescription> calibration = live_calibration(config);
  for (const ConfigNode& c : capture.children("cameras")) {
    std::string id;
    c.require("id", id);
    int w = 640, h = 480;
    c.read("width_px", w);
    c.read("height_px", h);
    cams.push_back(live_camera(config, calibration, id, w, h, config.source.capture_config.string()));
  }
  return cams;
}

std::vector<PinholeCamera> network_cameras(const PipelineConfig& config) {
  std::vector<PinholeCamera> cams;
  const std::optional<SequenceDescription> calibration = live_calibration(config);
  for (const network::RemoteCamera& c : config.source.network.cameras)
    cams.push_back(live_camera(config, calibration, c.id, c.format.width_px, c.format.height_px, "pipeline.source.network"));
  return cams;
}

/// `camera` at `scale` times its image size; pixel centres stay put:
/// c' = (c + 0.5)·s − 0.5.
PinholeCamera scaled_camera(PinholeCamera camera, double scale) {
  if (scale == 1.0) return camera;
  camera.width = std::max(16, static_cast<int>(std::lround(camera.width * scale)));
  camera.height = std::max(16, static_cast<int>(std::lround(camera.height * scale)));
  camera.fx *= scale;
  camera.fy *= scale;
  camera.cx = (camera.cx + 0.5) * scale - 0.5;
  camera.cy = (camera.cy + 0.5) * scale - 0.5;
  return camera;
}

}  // namespace

double peak_rss_mib() { return read_status_kib("VmHWM") / 1024.0; }
double current_rss_mib() { return read_status_kib("VmRSS") / 1024.0; }

struct StreamingPipeline::Impl {
  PipelineConfig config;
  PipelineRunOptions options;
  PipelineHooks hooks;
  PipelineMetrics metrics;
  std::vector<PinholeCamera> cameras;
  double fps = 30.0;
  std::string face_model;
  std::unique_ptr<DeformableFaceModel> face;
  std::unique_ptr<stream::InFlightGate> gate;
  std::atomic<bool> stop{false};  // the run's one stop flag: request_stop(), the window, the graph; sources poll it
  // The units, in graph order.
  std::vector<std::unique_ptr<stream::FrameSource>> sources;
  std::unique_ptr<stream::SyncStage> sync;
  std::unique_ptr<stream::TrackingStage> tracking;
  std::unique_ptr<stream::HeadStage> head;
  std::unique_ptr<stream::ResampleStage> resample;
  std::unique_ptr<stream::WeightStage> weights;
  std::unique_ptr<stream::RenderWorker> render;
  std::unique_ptr<stream::SinkStage> sink;
  std::uint64_t sets_in = 0;
  double seconds = 0;
  bool ran = false;

  explicit Impl(std::size_t warmup) : metrics(warmup) {}
  void run_graph(const std::atomic<bool>* external_stop);
};

StreamingPipeline::StreamingPipeline(const PipelineConfig& config, const PipelineRunOptions& options, const DataRoot& data,
                                     PipelineHooks hooks, const ProgressFn& progress)
    : impl_(std::make_unique<Impl>(config.warmup_frames)) {
  Impl& s = *impl_;
  s.config = config;
  s.options = options;
  s.hooks = std::move(hooks);
  PipelineConfig::Source& src = s.config.source;
  if (options.realtime) src.realtime = *options.realtime;
  if (options.loop) src.loop = *options.loop;
  if (options.frames) src.frames = *options.frames;
  s.gate = std::make_unique<stream::InFlightGate>(s.config.max_in_flight);

  // Cameras and sources.
  if (src.kind == PipelineConfig::Source::Kind::kReplay) {
    if (!std::filesystem::exists(src.sequence / kSequenceFileName))
      fail(ErrorCode::kIo, "no recorded sequence at {} (make one with `build/facestream rig configs/rig-2cam.yaml --out {}`)",
           src.sequence.string(), src.sequence.string());
    const SequenceDescription d = load_sequence_description(src.sequence);
    s.fps = d.cameras.front().fps;
    for (const SequenceCamera& c : d.cameras) {
      s.cameras.push_back(c.camera);
      s.fps = std::min(s.fps, c.fps);  // the sync period follows the slowest camera
    }
    // Latest-frame semantics reach into the replay: while the graph is full a
    // new set would be dropped, so its frames are not decoded at all.
    std::function<bool()> busy;
    if (src.realtime) busy = [gate = s.gate.get()] { return gate->full(); };
    s.sources.push_back(stream::make_replay_source(src.sequence, src, s.metrics, s.stop, std::move(busy)));
  } else if (src.kind == PipelineConfig::Source::Kind::kNetwork) {
    s.cameras = network_cameras(s.config);
    s.fps = src.network.cameras.front().format.fps;
    for (const network::RemoteCamera& c : src.network.cameras) s.fps = std::min(s.fps, c.format.fps);
    s.sources.push_back(stream::make_network_source(src.network, src.frames, s.metrics));
  } else {
    s.cameras = v4l2_cameras(s.config);
    for (std::size_t c = 0; c < s.cameras.size(); ++c)
      s.sources.push_back(stream::make_v4l2_source(src.capture_config, c, src.frames, s.metrics));
  }
  const std::size_t n = s.cameras.size();
  if (s.config.view_camera >= static_cast<int>(n))
    fail(ErrorCode::kConfig, "pipeline.render.view_camera = {} but the source has {} cameras", s.config.view_camera, n);
  const auto period_ns = static_cast<std::int64_t>(1e9 / s.fps);
  s.sync = std::make_unique<stream::SyncStage>(
      n, std::max<std::int64_t>(1, static_cast<std::int64_t>(s.config.sync_tolerance_periods * period_ns)),
      static_cast<std::int64_t>(s.config.sync_stall_periods * period_ns), s.metrics, s.hooks.on_camera_frame);

  // Tracking.
  facestream::report(progress, 0.1, "loading the AAM");
  const AamSettings aam = AamSettings::load(s.config.aam_config);
  if (!std::filesystem::exists(s.config.aam_model))
    fail(ErrorCode::kModel, "AAM model {} not found: train it with `build/facestream aam train --variant dog --out {}`",
         s.config.aam_model.string(), s.config.aam_model.string());
  auto model = std::make_shared<const AamModel>(AamModel::load(s.config.aam_model));
  IcAamFitter::Config fit = aam.fit;
  fit.failure_residual_rms = s.config.fit_failure_residual_rms;
  if (s.config.tracking_method == PipelineConfig::TrackingMethod::kPerCamera)
    s.tracking = std::make_unique<stream::TrackingStage>(model, fit, aam.detect, aam.tracker, n, s.config.max_gap_frames,
                                                         &s.metrics);

  // The head: the head-frame model, the fusion anchors and the avatar fit.
  facestream::report(progress, 0.3, "loading the face model");
  std::optional<DeformableFaceModel::Identity> identity;
  if (s.config.avatar.identity >= 0) identity = DeformableFaceModel::Identity{s.config.avatar.identity, s.config.avatar.identity_weight};
  s.face = std::make_unique<DeformableFaceModel>(s.config.face, s.config.face_seed, identity, data, progress);
  s.face_model = s.face->description();
  const LandmarkBlendshapeModel landmark_model = s.face->landmark_model();
  if (s.config.tracking_method == PipelineConfig::TrackingMethod::kMultiView)
    s.tracking = std::make_unique<stream::TrackingStage>(
        std::make_unique<MultiViewFaceTracker>(model, fit, aam.detect, landmark_model, s.config.avatar.fit, s.cameras,
                                               s.config.avatar.ignore_ibug, s.config.multiview,
                                               s.config.aam_model.string()),
        &s.metrics);
  // The per-camera path fits the avatar's weights to the fused landmarks;
  // the multi-view tracker's weights come out of its own 3D fit.
  std::unique_ptr<ExpressionFitter> expression;
  if (s.config.avatar.enabled && s.config.tracking_method == PipelineConfig::TrackingMethod::kPerCamera)
    expression = std::make_unique<ExpressionFitter>(landmark_model, s.config.avatar.fit);
  std::vector<PoseAnchor> anchors;
  for (const LandmarkCorrespondence& c : imm_to_ibug68()) {
    PoseAnchor a;
    a.imm = c.imm;
    a.model = landmark_model.neutral.at(static_cast<std::size_t>(c.ibug));
    a.rigid = std::find(s.config.pose_anchors_ibug.begin(), s.config.pose_anchors_ibug.end(), c.ibug) !=
              s.config.pose_anchors_ibug.end();
    anchors.push_back(std::move(a));
  }
  s.head = std::make_unique<stream::HeadStage>(std::make_unique<LandmarkFusion>(s.cameras, std::move(anchors), s.config.fusion),
                                               std::move(expression), s.face->expression_names().size(), s.config.avatar,
                                               s.cameras, s.metrics);

  // Weights, resampling, rendering, output.
  facestream::report(progress, 0.6, "first spectral sampling pass");
  ResampleConfig resample = ResampleConfig::load(s.config.resample_config);
  if (s.config.resample_positions) resample.spectral.positions = *s.config.resample_positions;
  const RenderConfig render = RenderConfig::load(s.config.render_config);
  const DeformableFaceModel* avatar_face = s.config.avatar.enabled ? s.face.get() : nullptr;
  {
    Surfels neutral = s.face->neutral_points();
    s.resample = std::make_unique<stream::ResampleStage>(neutral, resample.spectral, s.config.target_splats,
                                                         resample.incremental.halo_cells, render.radius);
    s.weights = std::make_unique<stream::WeightStage>(std::move(neutral), s.config.features, s.config.model_frame,
                                                      avatar_face, s.resample.get());
    // The feature regions at the model's own landmarks, before the clock
    // starts: the first set's re-sampling pass (every eye, brow and lip point
    // at once, 200-450 ms) otherwise runs inside the first second.
    facestream::report(progress, 0.8, "feature weights at the model's own landmarks");
    s.weights->prime(imm58_from_ibug68([&](std::size_t i) { return landmark_model.neutral.at(i); }));
  }
  facestream::report(progress, 0.9, "creating the GL context");
  stream::RenderWorker::Options ro;
  ro.config = s.config.live_render_config(render);
  // Before the first context, and before the graph's threads exist: the
  // environment is read by Mesa at screen creation, and nothing else in the
  // process reads or writes it concurrently at this point.
  if (s.config.llvmpipe_threads >= 0 && std::getenv("LP_NUM_THREADS") == nullptr)
    setenv("LP_NUM_THREADS", std::to_string(s.config.llvmpipe_threads).c_str(), 0);
  ro.method = s.config.render_method;
  ro.window = options.window;
  ro.window_width = s.config.window_width;
  ro.window_height = s.config.window_height;
  ro.view = scaled_camera(s.cameras[static_cast<std::size_t>(s.config.view_camera)], s.config.render_scale);
  ro.read_back = !options.video_out.empty() || s.hooks.want_render_images || (options.window && s.config.side_by_side);
  ro.side_by_side = s.config.side_by_side;
  ro.view_camera = static_cast<std::size_t>(s.config.view_camera);
  ro.window_screenshots = s.hooks.want_window_screenshots;
  ro.stop_on_close = &s.stop;
  s.render = std::make_unique<stream::RenderWorker>(ro, *s.resample, avatar_face, s.metrics);
  s.render->warm_up();
  std::unique_ptr<stream::VideoSink> video;
  if (!options.video_out.empty()) video = std::make_unique<stream::VideoSink>(options.video_out, s.config.video_codec, s.fps);
  s.sink = std::make_unique<stream::SinkStage>(std::move(video), s.config.side_by_side,
                                               static_cast<std::size_t>(s.config.view_camera), s.config.video_height_px,
                                               s.hooks.on_frame);
  // One-time set-up that would otherwise fall on the first sets, before the
  // sources' clock starts (the renderer drew its first frame above).
  const PinholeCamera& shown = s.cameras[static_cast<std::size_t>(s.config.view_camera)];
  s.sink->warm_up(cv::Size(shown.width, shown.height), cv::Size(ro.view.width, ro.view.height));
  s.tracking->warm_up();
  facestream::report(progress, 1.0, "ready");
}

StreamingPipeline::~StreamingPipeline() = default;

void StreamingPipeline::request_stop() noexcept { impl_->stop.store(true); }
const PipelineMetrics& StreamingPipeline::metrics() const noexcept { return impl_->metrics; }
std::size_t StreamingPipeline::camera_count() const noexcept { return impl_->cameras.size(); }
const std::vector<std::string>& StreamingPipeline::expression_names() const noexcept { return impl_->face->expression_names(); }

void StreamingPipeline::Impl::run_graph(const std::atomic<bool>* external_stop) {
  stream::StreamUnits units;
  for (const auto& source : sources) units.sources.push_back(source.get());
  units.sync = sync.get();
  units.track = tracking.get();
  units.head = head.get();
  units.weights = weights.get();
  units.resample = resample.get();
  units.render = render.get();
  units.sink = sink.get();
  stream::StreamGraphConfig graph_config;
  graph_config.resample_min_interval_ns = static_cast<std::int64_t>(config.resample_min_interval_ms * 1e6);
  graph_config.resample_nice = config.resample_nice;
  graph_config.heap_trim_interval_s = config.heap_trim_interval_s;
  stream::StreamGraph graph(std::move(units), graph_config, *gate, stop, metrics, monotonic_now_ns, hooks.before_stage);
  // The caller's flag is polled by the graph, which then sets `stop`.
  try {
    graph.run(external_stop);
  } catch (...) {
    sink->close();
    throw;
  }
  sink->close();
  sets_in = graph.sets_in();
  seconds = graph.seconds();
}

PipelineSummary StreamingPipeline::run(const std::atomic<bool>* stop) {
  Impl& s = *impl_;
  if (s.ran) precondition_failed("StreamingPipeline::run called twice");
  s.ran = true;
  s.run_graph(stop);
  PipelineSummary sum;
  sum.sets_in = s.sets_in;
  sum.sets_done = s.sink->sets_done();
  for (std::size_t c = 0; c < s.cameras.size(); ++c) {
    sum.frames_per_camera.push_back(s.sync->frames(c));
    sum.tracked_per_camera.push_back(s.tracking->tracked(c));
  }
  sum.resample_updates = s.resample->updates();
  const auto drops = s.metrics.drops();
  for (const auto& [reason, count] : drops)
    if (reason.rfind("stage_error:", 0) == 0) sum.stage_errors += count;
  sum.seconds = s.seconds;
  sum.peak_rss_mib = peak_rss_mib();
  sum.face_model = s.face_model;
  sum.gl_renderer = s.render->gl_renderer();
  return sum;
}

nlohmann::json StreamingPipeline::report() const {
  const Impl& s = *impl_;
  nlohmann::json j = s.metrics.to_json();
  nlohmann::json cams = nlohmann::json::array();
  for (std::size_t c = 0; c < s.cameras.size(); ++c)
    cams.push_back({{"id", s.cameras[c].id}, {"frames", s.sync->frames(c)}, {"tracked", s.tracking->tracked(c)}});
  j["summary"] = {{"sets_in", s.sets_in},
                  {"sets_done", s.sink->sets_done()},
                  {"cameras", cams},
                  {"resample_updates", s.resample->updates()},
                  {"detector_runs", s.tracking->detector_runs()},
                  {"sigma_p_mm", s.resample->sigma_p_mm()},
                  {"splats", s.resample->latest() ? s.resample->latest()->splats.size() : 0},
                  {"seconds", s.seconds},
                  {"peak_rss_mib", peak_rss_mib()},
                  {"face_model", s.face_model},
                  {"gl_renderer", s.render->gl_renderer()}};
  j["config"] = {{"source", s.config.source.kind == PipelineConfig::Source::Kind::kReplay  ? s.config.source.sequence.string()
                           : s.config.source.kind == PipelineConfig::Source::Kind::kNetwork ? "network"
                                                                                           : "v4l2"},
                 {"mode", s.config.source.realtime ? "realtime" : "fast"},
                 {"loop", s.config.source.loop},
                 {"max_in_flight", s.config.max_in_flight},
                 {"model_points", s.config.face.points},
                 {"target_splats", s.config.target_splats},
                 {"render_method", std::string(to_string(s.config.render_method))},
                 {"fps_nominal", s.fps}};
  return j;
}

}  // namespace facestream
