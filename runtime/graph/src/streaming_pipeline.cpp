#include "facestream/runtime/streaming_pipeline.h"

#include <algorithm>
#include <chrono>
#include <cmath>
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
#include "facestream/replay/deformable_face.h"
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

/// Keeps one of the max_in_flight slots while a set is in the graph.
class InFlightSlot {
 public:
  explicit InFlightSlot(std::atomic<std::size_t>& count) : count_(&count) {}
  ~InFlightSlot() { count_->fetch_sub(1, std::memory_order_acq_rel); }
  InFlightSlot(const InFlightSlot&) = delete;
  InFlightSlot& operator=(const InFlightSlot&) = delete;

 private:
  std::atomic<std::size_t>* count_;
};

/// A synchronised set on its way through the graph. Stages run one after
/// another on a set (the flow graph hands it over), so it needs no lock.
struct Packet {
  PipelineFrame frame;
  std::int64_t arrival_ns = 0;  ///< the oldest member's arrival on the pipeline clock
  bool pose_valid = false;      ///< a head pose to draw with (this set's, or the last one seen)
  std::vector<float> expression; ///< avatar: weights to draw with (this set's fit, or the last one)
  glm::dmat3 pose_R{1.0};
  glm::dvec3 pose_t{0.0};
  std::unique_ptr<InFlightSlot> slot;
};
using PacketPtr = std::shared_ptr<Packet>;

std::vector<PinholeCamera> v4l2_cameras(const PipelineConfig& config) {
  const ConfigNode root = ConfigNode::load_file(config.source.capture_config);
  const ConfigNode capture = root.child("capture");
  std::vector<PinholeCamera> cams;
  std::optional<SequenceDescription> calibration;
  if (!config.source.calibration.empty()) calibration = load_sequence_description(config.source.calibration);
  for (const ConfigNode& c : capture.children("cameras")) {
    std::string id;
    c.require("id", id);
    int w = 640, h = 480;
    c.read("width_px", w);
    c.read("height_px", h);
    if (calibration) {
      const auto k = calibration->find_camera(id);
      if (!k) fail(ErrorCode::kConfig, "{}: camera '{}' is not in the calibration {}", config.source.capture_config.string(), id,
                   config.source.calibration.string());
      cams.push_back(calibration->cameras[*k].camera);
    } else {
      PinholeCamera cam;
      cam.id = id;
      cam.width = w;
      cam.height = h;
      cam.fy = cam.fx = 0.5 * h / std::tan(0.5 * config.source.fov_y_deg * 3.14159265358979323846 / 180.0);
      cam.cx = 0.5 * (w - 1);
      cam.cy = 0.5 * (h - 1);
      cams.push_back(cam);
    }
  }
  return cams;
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
  std::unique_ptr<ExpressionFitter> expression;       // avatar mode only
  std::vector<std::uint32_t> all_points;              // 0 … N−1, to deform the whole model
  Surfels deformed_scratch;                           // weights stage only
  std::vector<float> last_expression;                 // fuse stage only
  std::vector<std::unique_ptr<stream::FrameSource>> sources;
  std::unique_ptr<stream::TrackingStage> tracking;
  std::unique_ptr<LandmarkFusion> fusion;
  std::unique_ptr<stream::WeightStage> weights;
  std::unique_ptr<stream::ResampleStage> resample;
  std::unique_ptr<stream::RenderWorker> render;
  std::unique_ptr<stream::VideoSink> video;
  std::atomic<bool> stop{false};
  std::atomic<std::size_t> in_flight{0};
  std::vector<std::atomic<std::uint64_t>> frames_in, tracked;
  std::atomic<std::uint64_t> sets_in{0}, sets_done{0};
  std::atomic<std::uint64_t> events_pending{0};  // emitted by sources, not yet taken by the sync
  std::optional<RigidTransform> last_pose;  // fuse stage only
  double seconds = 0;
  bool ran = false;

  explicit Impl(std::size_t warmup) : metrics(warmup) {}
  void build_and_run(const std::atomic<bool>* external_stop);
  std::optional<ExpressionFit> fit_expression(const PipelineFrame& frame);
  cv::Mat display_image(const PipelineFrame& frame, const std::string& status) const;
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
    if (src.realtime) busy = [&s] { return s.in_flight.load(std::memory_order_acquire) >= s.config.max_in_flight; };
    s.sources.push_back(stream::make_replay_source(src.sequence, src, s.metrics, s.stop, std::move(busy)));
  } else {
    s.cameras = v4l2_cameras(s.config);
    for (std::size_t c = 0; c < s.cameras.size(); ++c)
      s.sources.push_back(stream::make_v4l2_source(src.capture_config, c, src.frames, s.metrics));
  }
  const std::size_t n = s.cameras.size();
  if (s.config.view_camera >= static_cast<int>(n))
    fail(ErrorCode::kConfig, "pipeline.render.view_camera = {} but the source has {} cameras", s.config.view_camera, n);
  s.frames_in = std::vector<std::atomic<std::uint64_t>>(n);
  s.tracked = std::vector<std::atomic<std::uint64_t>>(n);

  // Tracking.
  facestream::report(progress, 0.1, "loading the AAM");
  const AamSettings aam = AamSettings::load(s.config.aam_config);
  if (!std::filesystem::exists(s.config.aam_model))
    fail(ErrorCode::kModel, "AAM model {} not found: train it with `build/facestream aam train --variant dog --out {}`",
         s.config.aam_model.string(), s.config.aam_model.string());
  auto model = std::make_shared<const AamModel>(AamModel::load(s.config.aam_model));
  IcAamFitter::Config fit = aam.fit;
  fit.failure_residual_rms = s.config.fit_failure_residual_rms;
  s.tracking = std::make_unique<stream::TrackingStage>(model, fit, aam.detect, aam.tracker, n, s.config.max_gap_frames);

  // The head-frame model and the fusion anchors.
  facestream::report(progress, 0.3, "loading the face model");
  RigConfig rig = RigConfig::load(s.config.model_rig_config);
  rig.face.points = s.config.model_points;
  std::optional<DeformableFaceModel::Identity> identity;
  if (s.config.avatar.identity >= 0) identity = DeformableFaceModel::Identity{s.config.avatar.identity, s.config.avatar.identity_weight};
  s.face = std::make_unique<DeformableFaceModel>(rig.face, rig.seed, identity, data, progress);
  s.face_model = s.face->description();
  const LandmarkBlendshapeModel landmark_model = s.face->landmark_model();
  if (s.config.avatar.enabled) {
    s.expression = std::make_unique<ExpressionFitter>(landmark_model, s.config.avatar.fit);
    s.last_expression.assign(s.face->expression_names().size(), 0.0f);
    s.all_points.resize(s.face->point_count());
    for (std::uint32_t i = 0; i < s.all_points.size(); ++i) s.all_points[i] = i;
  }
  std::vector<PoseAnchor> anchors;
  for (const LandmarkCorrespondence& c : imm_to_ibug68()) {
    PoseAnchor a;
    a.imm = c.imm;
    a.model = landmark_model.neutral.at(static_cast<std::size_t>(c.ibug));
    a.rigid = std::find(s.config.pose_anchors_ibug.begin(), s.config.pose_anchors_ibug.end(), c.ibug) !=
              s.config.pose_anchors_ibug.end();
    anchors.push_back(std::move(a));
  }
  s.fusion = std::make_unique<LandmarkFusion>(s.cameras, std::move(anchors), s.config.fusion);

  // Weights, resampling, rendering.
  facestream::report(progress, 0.6, "first spectral sampling pass");
  const ResampleConfig resample = ResampleConfig::load(s.config.resample_config);
  const RenderConfig render = RenderConfig::load(s.config.render_config);
  s.weights = std::make_unique<stream::WeightStage>(s.face->neutral_points(), s.config.features, s.config.model_frame);
  s.resample = std::make_unique<stream::ResampleStage>(s.weights->model(), resample.spectral, s.config.target_splats,
                                                       resample.incremental.halo_cells, render.radius);
  facestream::report(progress, 0.9, "creating the GL context");
  stream::RenderWorker::Options ro;
  ro.config = render;
  ro.method = s.config.render_method;
  ro.window = options.window;
  ro.window_width = s.config.window_width;
  ro.window_height = s.config.window_height;
  s.render = std::make_unique<stream::RenderWorker>(ro);
  if (!options.video_out.empty()) s.video = std::make_unique<stream::VideoSink>(options.video_out, s.config.video_codec, s.fps);
  facestream::report(progress, 1.0, "ready");
}

StreamingPipeline::~StreamingPipeline() = default;

void StreamingPipeline::request_stop() noexcept { impl_->stop.store(true); }
const PipelineMetrics& StreamingPipeline::metrics() const noexcept { return impl_->metrics; }
std::size_t StreamingPipeline::camera_count() const noexcept { return impl_->cameras.size(); }
const std::vector<std::string>& StreamingPipeline::expression_names() const noexcept { return impl_->face->expression_names(); }

void StreamingPipeline::Impl::build_and_run(const std::atomic<bool>* external_stop) {
  using namespace tbb::flow;
  // The graph runs in a context of our own, so the housekeeping thread can
  // see a cancellation while wait_for_all() is still waiting
  // (graph::is_cancelled() is only set once it returns).
  tbb::task_group_context graph_context;
  graph g(graph_context);
  const std::size_t n = cameras.size();
  const auto period_ns = static_cast<std::int64_t>(1e9 / fps);
  FrameSync<PipelineCameraFrame> sync(n, std::max<std::int64_t>(1, static_cast<std::int64_t>(config.sync_tolerance_periods * period_ns)),
                                      static_cast<std::int64_t>(config.sync_stall_periods * period_ns));
  FrameSyncStats counted;
  std::uint64_t next_set = 0;
  const bool want_images = video != nullptr || hooks.want_render_images || (options.window && config.side_by_side);
  // The view camera at the render scale (pixel centres stay put: c' = (c + 0.5)·s − 0.5).
  PinholeCamera render_camera = cameras[static_cast<std::size_t>(config.view_camera)];
  if (config.render_scale != 1.0) {
    const double k = config.render_scale;
    render_camera.width = std::max(16, static_cast<int>(std::lround(render_camera.width * k)));
    render_camera.height = std::max(16, static_cast<int>(std::lround(render_camera.height * k)));
    render_camera.fx *= k;
    render_camera.fy *= k;
    render_camera.cx = (render_camera.cx + 0.5) * k - 0.5;
    render_camera.cy = (render_camera.cy + 0.5) * k - 0.5;
  }

  using stage_node = multifunction_node<PacketPtr, std::tuple<PacketPtr>>;
  // A stage: times itself, calls the hook, and on an exception reports it and drops the set.
  auto make_stage = [&](const char* name, std::function<void(Packet&)> body) {
    return std::make_unique<stage_node>(g, serial, [this, name, body](const PacketPtr& p, stage_node::output_ports_type& out) {
      // After a stop request the sets still in flight are dropped, not
      // worked through, so shutdown takes at most the stage bodies running.
      if (stop.load(std::memory_order_relaxed)) {
        metrics.count_drop("shutdown");
        return;
      }
      const std::int64_t t0 = monotonic_now_ns();
      try {
        if (hooks.before_stage) hooks.before_stage(name, p->frame.set_index);
        body(*p);
      } catch (const std::exception& e) {
        metrics.record_stage_error(name, fmt::format("set {}: {}", p->frame.set_index, e.what()));
        return;
      }
      metrics.record_stage_ns(name, monotonic_now_ns() - t0);
      std::get<0>(out).try_put(p);
    });
  };

  using sync_node_t = multifunction_node<stream::SourceEvent, std::tuple<PacketPtr>>;
  sync_node_t sync_node(g, serial, [&](const stream::SourceEvent& ev, sync_node_t::output_ports_type& out) {
    const std::int64_t t0 = monotonic_now_ns();
    struct Taken {
      std::atomic<std::uint64_t>& n;
      ~Taken() { n.fetch_sub(1, std::memory_order_acq_rel); }
    } taken{events_pending};
    std::vector<FrameSync<PipelineCameraFrame>::Set> sets;
    try {
      if (ev.frame) {
        frames_in[ev.camera].fetch_add(1, std::memory_order_relaxed);
        if (hooks.on_camera_frame) {
          PipelineCameraFrame f = *ev.frame;
          hooks.on_camera_frame(f);
          sets = sync.push(ev.camera, std::move(f));
        } else {
          sets = sync.push(ev.camera, *ev.frame);
        }
      } else {
        sets = sync.end_of_stream(ev.camera);
      }
    } catch (const std::exception& e) {
      metrics.record_stage_error("sync", e.what());
      return;
    }
    const FrameSyncStats& st = sync.stats();
    if (st.unmatched > counted.unmatched) metrics.count_drop("sync_unmatched", st.unmatched - counted.unmatched);
    if (st.stale > counted.stale) metrics.count_drop("sync_stale", st.stale - counted.stale);
    counted = st;
    for (auto& set : sets) {
      const std::uint64_t set_index = next_set++;
      sets_in.fetch_add(1, std::memory_order_relaxed);
      std::size_t members = 0;
      for (const auto& f : set.frames) members += f ? 1 : 0;
      // Latest-frame semantics: never queue behind a slow graph.
      if (in_flight.fetch_add(1, std::memory_order_acq_rel) >= config.max_in_flight) {
        in_flight.fetch_sub(1, std::memory_order_acq_rel);
        metrics.count_drop("in_flight_limit", members);
        continue;
      }
      auto p = std::make_shared<Packet>();
      p->slot = std::make_unique<InFlightSlot>(in_flight);
      p->frame.set_index = set_index;
      p->frame.cameras = std::move(set.frames);
      p->arrival_ns = std::numeric_limits<std::int64_t>::max();
      for (const auto& f : p->frame.cameras)
        if (f) p->arrival_ns = std::min(p->arrival_ns, f->arrival_ns);
      std::get<0>(out).try_put(std::move(p));
    }
    metrics.record_stage_ns("sync", monotonic_now_ns() - t0);
  });

  auto track_node = make_stage("track", [this](Packet& p) {
    p.frame.landmarks = tracking->track(p.frame.cameras);
    for (std::size_t c = 0; c < p.frame.landmarks.size(); ++c)
      if (p.frame.landmarks[c].tracked) tracked[c].fetch_add(1, std::memory_order_relaxed);
  });
  auto fuse_node = make_stage("fuse", [this](Packet& p) {
    p.frame.fused = fusion->fuse(p.frame.landmarks);
    const bool found = p.frame.fused.source != FusedLandmarks::Source::kLost;
    if (found) last_pose = RigidTransform{p.frame.fused.head_R, p.frame.fused.head_t};
    if (expression) {
      if (found) {
        if (const auto fit = fit_expression(p.frame)) {
          last_pose = RigidTransform{fit->head_R, fit->head_t};
          last_expression = fit->weights;
          p.frame.expression_fitted = true;
        }
      } else {
        expression->reset();  // tracking resumes from a detection: no temporal prior across the gap
      }
      p.expression = last_expression;
      p.frame.expression_weights = last_expression;
    }
    // A lost face freezes the model at its last pose (and expression).
    if (last_pose) {
      p.pose_valid = true;
      p.pose_R = last_pose->R;
      p.pose_t = last_pose->t;
      p.frame.avatar_R = last_pose->R;
      p.frame.avatar_t = last_pose->t;
    }
  });

  // One incremental pass per trigger; the weights stage triggers at most
  // every min_interval_ms, and a trigger while a pass runs is rejected (the
  // changes wait in the stage's queue for the next one).
  std::atomic<std::int64_t> last_resample_ns{std::numeric_limits<std::int64_t>::min() / 2};
  const auto resample_interval_ns = static_cast<std::int64_t>(config.resample_min_interval_ms * 1e6);
  function_node<continue_msg, continue_msg, rejecting> resample_node(g, 1, [this, &last_resample_ns](continue_msg) {
    if (stop.load(std::memory_order_relaxed)) return continue_msg();
    const std::int64_t t0 = monotonic_now_ns();
    last_resample_ns.store(t0);
    try {
      if (resample->process()) metrics.record_stage_ns("resample", monotonic_now_ns() - t0);
    } catch (const std::exception& e) {
      metrics.record_stage_error("resample", e.what());
    }
    return continue_msg();
  });

  auto weights_node = make_stage("weights", [this, &resample_node, &last_resample_ns, resample_interval_ns](Packet& p) {
    if (p.frame.fused.source == FusedLandmarks::Source::kLost) return;
    std::vector<std::uint32_t> changed;
    if (expression) {
      // Regions follow the deformed face: label the model's points where the
      // current expression puts them, with the landmarks in the frame of the
      // fitted pose.
      face->deform(p.expression, all_points, deformed_scratch);
      std::vector<glm::dvec3> landmarks(p.frame.fused.world_points.size());
      const glm::dmat3 Rt = glm::transpose(p.pose_R);
      for (std::size_t i = 0; i < landmarks.size(); ++i) landmarks[i] = Rt * (p.frame.fused.world_points[i] - p.pose_t);
      changed = weights->update(landmarks, &deformed_scratch);
    } else {
      changed = weights->update(p.frame.fused.model_points);
    }
    p.frame.changed_points = changed.size();
    if (!changed.empty()) {
      std::vector<float> w(changed.size());
      for (std::size_t k = 0; k < changed.size(); ++k) w[k] = weights->model().weights[changed[k]];
      resample->post(changed, w);
    }
    if (resample->has_pending() && monotonic_now_ns() - last_resample_ns.load() >= resample_interval_ns)
      resample_node.try_put(continue_msg());  // rejected while a pass runs: the changes wait for the next
  });

  using render_node_t = async_node<PacketPtr, PacketPtr>;
  render_node_t render_node(g, serial, [this, want_images, &render_camera](const PacketPtr& p, render_node_t::gateway_type& gateway) {
    gateway.reserve_wait();
    render->submit([this, p, want_images, &render_camera, &gateway](stream::RenderWorker& worker) {
      if (stop.load(std::memory_order_relaxed)) {
        metrics.count_drop("shutdown");
        gateway.release_wait();
        return;
      }
      const std::int64_t t0 = monotonic_now_ns();
      try {
        if (hooks.before_stage) hooks.before_stage("render", p->frame.set_index);
        worker.ensure_uploaded(resample->latest());
        if (expression && !p->expression.empty()) worker.apply_expression(*face, p->expression);
        const PinholeCamera& view = render_camera;
        if (p->pose_valid) {
          p->frame.render_bgr = worker.render(view, p->pose_R, p->pose_t, want_images);
          p->frame.splats = worker.uploaded_splats();
        } else if (want_images) {
          p->frame.render_bgr = cv::Mat(view.height, view.width, CV_8UC3, cv::Scalar(0, 0, 0));
        }
        p->frame.sample_version = worker.uploaded_version();
        const std::int64_t done = monotonic_now_ns();
        p->frame.end_to_end_ns = done - p->arrival_ns;
        metrics.record_stage_ns("render", done - t0);
        metrics.record_frame_done(p->frame.end_to_end_ns, done);
        if (options.window) {
          const std::string status = fmt::format("{:.1f} fps  {} splats  latency {:.0f} ms", metrics.fps(), p->frame.splats,
                                                 p->frame.end_to_end_ns * 1e-6);
          cv::Mat shown;
          if (config.side_by_side) shown = display_image(p->frame, status);
          if (!worker.present(shown, "facestream - " + status)) stop.store(true);
          if (hooks.want_window_screenshots) p->frame.window_bgr = worker.window_screenshot();
        }
      } catch (const std::exception& e) {
        metrics.record_stage_error("render", fmt::format("set {}: {}", p->frame.set_index, e.what()));
        gateway.release_wait();
        return;
      }
      gateway.try_put(p);
      gateway.release_wait();
    });
  });

  function_node<PacketPtr, continue_msg> sink_node(g, serial, [this](const PacketPtr& p) {
    const std::int64_t t0 = monotonic_now_ns();
    try {
      if (video) {
        video->write(config.side_by_side ? display_image(p->frame, fmt::format("latency {:.0f} ms  {} splats",
                                                                                p->frame.end_to_end_ns * 1e-6, p->frame.splats))
                                         : p->frame.render_bgr);
      }
      if (hooks.on_frame) hooks.on_frame(p->frame);
    } catch (const std::exception& e) {
      metrics.record_stage_error("sink", fmt::format("set {}: {}", p->frame.set_index, e.what()));
      return continue_msg();
    }
    sets_done.fetch_add(1, std::memory_order_relaxed);
    metrics.record_stage_ns("sink", monotonic_now_ns() - t0);
    return continue_msg();
  });

  make_edge(output_port<0>(sync_node), *track_node);
  make_edge(output_port<0>(*track_node), *fuse_node);
  make_edge(output_port<0>(*fuse_node), *weights_node);
  make_edge(output_port<0>(*weights_node), render_node);
  make_edge(render_node, sink_node);

  // Sources: one thread each, outside the TBB arena (they block on cameras
  // or on the replay clock, never on the graph). Housekeeping runs beside
  // the graph: it forwards an external stop or a cancelled graph to the
  // sources, and returns freed heap pages to the system every
  // heap_trim_interval_s.
  const auto start = std::chrono::steady_clock::now();
  std::vector<std::thread> threads;
  std::atomic<bool> finished{false};
  std::thread housekeeping;
  const auto join_threads = [&] {
    for (auto& t : threads)
      if (t.joinable()) t.join();
    finished.store(true);
    if (housekeeping.joinable()) housekeeping.join();
  };
  const bool throttle = config.source.kind == PipelineConfig::Source::Kind::kReplay && !config.source.realtime;
  try {
    for (auto& source : sources) {
      g.reserve_wait();
      try {
        threads.emplace_back([this, &g, &sync_node, throttle, src = source.get()] {
          src->run(
              [&](stream::SourceEvent ev) {
                // A recording replayed fast is a source that can wait: it hands
                // over the next frame only when the sync has taken the last one
                // and a slot is free, so fast mode measures throughput without
                // drops. Live cameras and realtime replay never wait.
                if (throttle)
                  while (!stop.load(std::memory_order_relaxed) &&
                         (events_pending.load(std::memory_order_acquire) > 0 ||
                          in_flight.load(std::memory_order_acquire) >= config.max_in_flight))
                    std::this_thread::sleep_for(std::chrono::microseconds(200));
                events_pending.fetch_add(1, std::memory_order_acq_rel);
                sync_node.try_put(ev);
              },
              stop);
          g.release_wait();
        });
      } catch (...) {
        g.release_wait();  // this source never started
        throw;
      }
    }
    housekeeping = std::thread([&] {
      auto last_trim = std::chrono::steady_clock::now();
      while (!finished.load()) {
        // A node body that let an exception escape cancelled the graph; the
        // sources must end too, or wait_for_all() waits for them forever
        // (a throttled replay source waits for sets the graph will never take).
        if ((external_stop && external_stop->load()) || graph_context.is_group_execution_cancelled()) stop.store(true);
        if (config.heap_trim_interval_s > 0 &&
            std::chrono::steady_clock::now() - last_trim >= std::chrono::duration<double>(config.heap_trim_interval_s)) {
          return_free_heap_pages();
          last_trim = std::chrono::steady_clock::now();
        }
        std::this_thread::sleep_for(std::chrono::milliseconds(10));
      }
    });
    g.wait_for_all();
  } catch (...) {
    // A node body let a non-std exception escape (wait_for_all rethrows it
    // and the graph is cancelled) or a thread could not start. Stop the
    // sources, join every thread (a joinable std::thread would terminate the
    // process on unwinding), let the nodes still running finish (they use
    // this object), then pass the error on.
    stop.store(true);
    join_threads();
    try {
      g.wait_for_all();
    } catch (...) {
      // already reporting the first error
    }
    if (video) video->close();
    throw;
  }
  join_threads();
  if (video) video->close();
  seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

// The 53 expression weights and pose from this set's landmarks: with two or
// more tracked views from the fused 3D landmarks, with one from its pixels.
// Landmarks: the ICT-68 points that have IMM partners (imm_to_ibug68), the
// others missing. A fit that throws (degenerate landmarks) counts as lost.
std::optional<ExpressionFit> StreamingPipeline::Impl::fit_expression(const PipelineFrame& frame) {
  std::vector<LandmarkCorrespondence> table;
  for (const LandmarkCorrespondence& k : imm_to_ibug68())
    if (std::find(config.avatar.ignore_ibug.begin(), config.avatar.ignore_ibug.end(), k.ibug) == config.avatar.ignore_ibug.end())
      table.push_back(k);
  const std::size_t L = 68;
  const double nan = std::numeric_limits<double>::quiet_NaN();
  try {
    if (frame.fused.views >= 2 && config.avatar.fit_from == PipelineConfig::Avatar::FitFrom::kWorld) {
      Landmarks3d obs;
      obs.points.assign(L, glm::dvec3(nan));
      obs.weights.assign(L, 0.0f);
      for (const LandmarkCorrespondence& k : table) {
        glm::dvec3 m(0.0);
        for (int i : k.imm) m += frame.fused.world_points[static_cast<std::size_t>(i)];
        obs.points[static_cast<std::size_t>(k.ibug)] = m / static_cast<double>(k.imm.size());
        obs.weights[static_cast<std::size_t>(k.ibug)] = 1.0f;
      }
      return expression->fit_3d(obs);
    }
    std::size_t v = 0;
    while (v < frame.landmarks.size() && !frame.landmarks[v].tracked) ++v;
    if (v == frame.landmarks.size()) return std::nullopt;
    Landmarks2d obs;
    obs.pixels.assign(L, glm::dvec2(nan));
    obs.weights.assign(L, 0.0f);
    for (const LandmarkCorrespondence& k : table) {
      glm::dvec2 m(0.0);
      for (int i : k.imm)
        m += glm::dvec2(frame.landmarks[v].points.x[static_cast<std::size_t>(i)], frame.landmarks[v].points.y[static_cast<std::size_t>(i)]);
      obs.pixels[static_cast<std::size_t>(k.ibug)] = m / static_cast<double>(k.imm.size());
      obs.weights[static_cast<std::size_t>(k.ibug)] = 1.0f;
    }
    const PinholeCamera& c = cameras[v];
    MonoCamera mono;
    mono.K = cv::Matx33d(c.fx, 0, c.cx, 0, c.fy, c.cy, 0, 0, 1);
    mono.distortion.assign(c.distortion.begin(), c.distortion.end());
    mono.R = c.R;
    mono.t = c.t;
    return expression->fit_2d(obs, mono);
  } catch (const Error& e) {
    metrics.count_drop("expression_fit_failed");
    expression->reset();
    return std::nullopt;
  }
}

// What the video and the window show: the view camera's image with its
// tracked landmarks | the render, and a status line.
cv::Mat StreamingPipeline::Impl::display_image(const PipelineFrame& frame, const std::string& status) const {
  const std::size_t v = static_cast<std::size_t>(config.view_camera);
  const auto& cam = frame.cameras[v];
  const ViewLandmarks none;
  cv::Mat out = stream::compose_side_by_side(cam ? cam->image : cv::Mat(), frame.landmarks.size() > v ? frame.landmarks[v] : none,
                                             frame.render_bgr);
  stream::draw_status(out, status);
  return out;
}

PipelineSummary StreamingPipeline::run(const std::atomic<bool>* stop) {
  Impl& s = *impl_;
  if (s.ran) precondition_failed("StreamingPipeline::run called twice");
  s.ran = true;
  s.build_and_run(stop);
  PipelineSummary sum;
  sum.sets_in = s.sets_in.load();
  sum.sets_done = s.sets_done.load();
  for (std::size_t c = 0; c < s.cameras.size(); ++c) {
    sum.frames_per_camera.push_back(s.frames_in[c].load());
    sum.tracked_per_camera.push_back(s.tracked[c].load());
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
    cams.push_back({{"id", s.cameras[c].id}, {"frames", s.frames_in[c].load()}, {"tracked", s.tracked[c].load()}});
  j["summary"] = {{"sets_in", s.sets_in.load()},
                  {"sets_done", s.sets_done.load()},
                  {"cameras", cams},
                  {"resample_updates", s.resample->updates()},
                  {"detector_runs", s.tracking->detector_runs()},
                  {"sigma_p_mm", s.resample->sigma_p_mm()},
                  {"splats", s.resample->latest() ? s.resample->latest()->splats.size() : 0},
                  {"seconds", s.seconds},
                  {"peak_rss_mib", peak_rss_mib()},
                  {"face_model", s.face_model},
                  {"gl_renderer", s.render->gl_renderer()}};
  j["config"] = {{"source", s.config.source.kind == PipelineConfig::Source::Kind::kReplay ? s.config.source.sequence.string() : "v4l2"},
                 {"mode", s.config.source.realtime ? "realtime" : "fast"},
                 {"loop", s.config.source.loop},
                 {"max_in_flight", s.config.max_in_flight},
                 {"model_points", s.config.model_points},
                 {"target_splats", s.config.target_splats},
                 {"render_method", std::string(to_string(s.config.render_method))},
                 {"fps_nominal", s.fps}};
  return j;
}

}  // namespace facestream
