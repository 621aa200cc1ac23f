#include "stream_stages.h"

#include <algorithm>
#include <cmath>

#include <fmt/format.h>
#include <glm/gtc/matrix_transform.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <tbb/parallel_for.h>

#include "facestream/capture/capture_config.h"
#include "facestream/capture/frame_decoder.h"
#include "facestream/capture/v4l2_camera.h"
#include "facestream/core/clock.h"
#include "facestream/core/error.h"
#include "facestream/replay/replay_source.h"
#include "facestream/replay/sequence_reader.h"

namespace facestream::stream {

// ---------------------------------------------------------------- sources

namespace {

class ReplayFrameSource final : public FrameSource {
 public:
  ReplayFrameSource(const std::filesystem::path& sequence, const PipelineConfig::Source& config, PipelineMetrics& metrics,
                    const std::atomic<bool>& stop, std::function<bool()> busy)
      : reader_(sequence), metrics_(metrics) {
    ReplaySource::Config rc;
    rc.mode = config.realtime ? ReplayMode::kRealtime : ReplayMode::kFast;
    rc.loop = config.loop ? ReplayLoop::kLoop : ReplayLoop::kOnce;
    rc.frame_limit = config.frames;
    rc.prefetch_frames = config.prefetch_frames;
    rc.skip_late_ns = static_cast<std::int64_t>(config.max_lateness_ms * 1e6);
    rc.stop = &stop;
    rc.consumer_busy = std::move(busy);
    rc.on_skipped = [m = &metrics](std::size_t) { m->count_drop("source_skipped"); };
    realtime_ = config.realtime;
    source_ = std::make_unique<ReplaySource>(reader_, clock_, rc);
  }

  std::vector<std::size_t> cameras() const override {
    std::vector<std::size_t> c(reader_.camera_count());
    for (std::size_t i = 0; i < c.size(); ++i) c[i] = i;
    return c;
  }

  void run(const std::function<void(SourceEvent)>& emit, const std::atomic<bool>& stop) override {
    for (const auto& cam : reader_.description().cameras) metrics_.set_camera_state(cam.camera.id, "running");
    std::optional<std::int64_t> start_ns, first_capture_ns;
    try {
      while (!stop.load(std::memory_order_relaxed)) {
        std::optional<ReplayFrame> f = source_->next();
        if (!f) break;
        if (!start_ns) {
          start_ns = f->delivered_ns;
          first_capture_ns = f->capture_time_ns;
        }
        PipelineCameraFrame frame;
        frame.camera = f->camera;
        frame.frame_index = f->frame_index;
        frame.loop_pass = f->loop_pass;
        frame.capture_ns = f->capture_time_ns;
        // Realtime: the instant a live camera would have delivered it (the
        // recorded rhythm on the pipeline clock), so lateness counts as latency.
        frame.arrival_ns = realtime_ ? *start_ns + (f->capture_time_ns - *first_capture_ns) : f->delivered_ns;
        if (f->decode_cpu_ns > 0) metrics_.record_stage_cpu_ns("decode", f->decode_cpu_ns);
        frame.image = f->image.channels() == 3 ? f->image : cv::Mat();
        if (frame.image.empty()) cv::cvtColor(f->image, frame.image, cv::COLOR_GRAY2BGR);
        emit({frame.camera, std::move(frame)});
      }
    } catch (const std::exception& e) {
      // A corrupt frame ends the replay; what was processed stays processed.
      metrics_.record_stage_error("source", fmt::format("{}: {}", reader_.directory().string(), e.what()));
    }
    for (std::size_t c = 0; c < reader_.camera_count(); ++c) {
      metrics_.set_camera_state(reader_.description().cameras[c].camera.id, "stopped");
      emit({c, std::nullopt});
    }
  }

  bool paced() const override { return !realtime_; }

 private:
  SequenceReader reader_;
  SteadyReplayClock clock_;
  std::unique_ptr<ReplaySource> source_;
  PipelineMetrics& metrics_;
  bool realtime_ = true;
};

class V4l2FrameSource final : public FrameSource {
 public:
  V4l2FrameSource(capture::V4l2Camera::Config config, std::size_t camera, std::uint64_t frame_limit,
                  PipelineMetrics& metrics)
      : camera_(std::move(config)), index_(camera), limit_(frame_limit), metrics_(metrics) {}

  std::vector<std::size_t> cameras() const override { return {index_}; }

  void run(const std::function<void(SourceEvent)>& emit, const std::atomic<bool>& stop) override {
    const std::string id = camera_.config().id;
    try {
      camera_.start();
      std::uint64_t n = 0;
      while (!stop.load(std::memory_order_relaxed) && (limit_ == 0 || n < limit_)) {
        std::optional<capture::CapturedFrame> f = camera_.grab();
        metrics_.set_camera_state(id, camera_.state() == capture::CaptureState::kRunning ? "running" : "retrying");
        if (!f) continue;
        PipelineCameraFrame frame;
        frame.camera = index_;
        frame.frame_index = f->seq;
        frame.capture_ns = f->capture_time_ns;
        frame.arrival_ns = f->capture_time_ns;  // V4L2 stamps on CLOCK_MONOTONIC, the pipeline clock
        try {
          frame.image = capture::decode_to_bgr(*f);
        } catch (const std::exception& e) {
          metrics_.record_stage_error("decode", e.what());
          continue;
        }
        emit({index_, std::move(frame)});
        ++n;
      }
    } catch (const std::exception& e) {
      metrics_.record_stage_error("source", fmt::format("camera {}: {}", id, e.what()));
    }
    camera_.stop();
    metrics_.set_camera_state(id, "stopped");
    emit({index_, std::nullopt});
  }

 private:
  capture::V4l2Camera camera_;
  std::size_t index_;
  std::uint64_t limit_;
  PipelineMetrics& metrics_;
};

/// The network cameras (see make_network_source). GStreamer's streaming
/// threads queue frames here; run() hands them to the graph. A camera whose
/// consumer falls behind keeps only its newest frames (latest-frame
/// semantics, as a V4L2 driver with few buffers does).
class NetworkFrameSource final : public FrameSource {
 public:
  NetworkFrameSource(const network::ReceiveConfig& config, std::uint64_t frame_limit, PipelineMetrics& metrics)
      : config_(config), limit_(frame_limit), metrics_(metrics), counted_(config.cameras.size()),
        last_mismatch_ns_(config.cameras.size()), emitted_(config.cameras.size(), 0) {
    receiver_ = std::make_unique<network::RtpCameraReceiver>(config, [this](network::ReceivedFrame&& f) { queue(std::move(f)); });
  }

  std::vector<std::size_t> cameras() const override {
    std::vector<std::size_t> c(config_.cameras.size());
    for (std::size_t i = 0; i < c.size(); ++i) c[i] = i;
    return c;
  }

  void run(const std::function<void(SourceEvent)>& emit, const std::atomic<bool>& stop) override {
    std::vector<std::string> state(config_.cameras.size());
    while (!stop.load(std::memory_order_relaxed) && !all_done()) {
      std::deque<network::ReceivedFrame> ready;
      {
        std::unique_lock lock(mutex_);
        cv_.wait_for(lock, std::chrono::milliseconds(50), [&] { return !queue_.empty(); });
        ready.swap(queue_);
      }
      for (network::ReceivedFrame& f : ready) {
        if (limit_ != 0 && emitted_[f.camera] >= limit_) continue;
        PipelineCameraFrame frame;
        frame.camera = f.camera;
        // The capture host's numbering (a replayed recording's frame index
        // and pass), as a local replay numbers its frames: frames lost on
        // the way are gaps to the tracker, and a recording's ground truth
        // matches; else the frames as they came.
        frame.frame_index = f.source ? f.source->index : f.frame_index;
        frame.loop_pass = f.source ? f.source->loop_pass : 0;
        frame.capture_ns = f.capture_ns;
        // The capture instant on this host's clock, as V4L2 frames have it:
        // the network's delay then counts as latency.
        frame.arrival_ns = f.capture_ns;
        frame.image = std::move(f.image);
        ++emitted_[f.camera];
        emit({frame.camera, std::move(frame)});
      }
      update_states(state);
    }
    receiver_.reset();  // no more callbacks from here on
    for (std::size_t c = 0; c < config_.cameras.size(); ++c) {
      metrics_.set_camera_state(config_.cameras[c].id, "stopped");
      emit({c, std::nullopt});
    }
  }

 private:
  static constexpr std::size_t kQueuedPerCamera = 2;

  void queue(network::ReceivedFrame&& f) {
    std::lock_guard lock(mutex_);
    std::size_t same = 0;
    for (const network::ReceivedFrame& q : queue_) same += q.camera == f.camera;
    if (same >= kQueuedPerCamera) {
      const auto oldest = std::find_if(queue_.begin(), queue_.end(), [&](const auto& q) { return q.camera == f.camera; });
      queue_.erase(oldest);
      metrics_.count_drop("source_skipped");
    }
    queue_.push_back(std::move(f));
    cv_.notify_one();
  }

  bool all_done() const {
    if (limit_ == 0) return false;
    return std::all_of(emitted_.begin(), emitted_.end(), [&](std::uint64_t n) { return n >= limit_; });
  }

  // Camera states as for V4L2 ("running" while frames come, "retrying"
  // while a capture host is silent for stall_timeout_ms), "wrong_format"
  // while its host streams frames of another size or encoding than
  // configured (a caps change: they are dropped, with one stage error
  // naming both formats per episode), and the receiver's counters as drops.
  void update_states(std::vector<std::string>& state) {
    const std::int64_t now = monotonic_now_ns();
    for (std::size_t c = 0; c < config_.cameras.size(); ++c) {
      const std::optional<std::int64_t> last = receiver_->last_frame_ns(c);
      const bool fresh = last && static_cast<double>(now - *last) < config_.stall_timeout_ms * 1e6;
      const network::ReceiverStats st = receiver_->stats(c);
      network::ReceiverStats& was = counted_[c];
      if (st.format_mismatch > was.format_mismatch) last_mismatch_ns_[c] = now;
      const bool mismatching = last_mismatch_ns_[c] && static_cast<double>(now - *last_mismatch_ns_[c]) < config_.stall_timeout_ms * 1e6;
      const std::string s = fresh ? "running" : mismatching ? "wrong_format" : "retrying";
      if (s != state[c]) {
        metrics_.set_camera_state(config_.cameras[c].id, s);
        if (s == "wrong_format")
          metrics_.record_stage_error("source", fmt::format("network camera {}: its host streams {}; frames dropped (network_format_mismatch) "
                                                            "until it streams the configured format",
                                                            config_.cameras[c].id, receiver_->format_mismatch_reason(c)));
        state[c] = s;
      }
      if (st.network_lost > was.network_lost) metrics_.count_drop("network_lost", st.network_lost - was.network_lost);
      if (st.unsynced > was.unsynced) metrics_.count_drop("network_unsynced", st.unsynced - was.unsynced);
      if (st.format_mismatch > was.format_mismatch)
        metrics_.count_drop("network_format_mismatch", st.format_mismatch - was.format_mismatch);
      for (std::uint64_t i = was.undecodable; i < st.undecodable; ++i)
        metrics_.record_stage_error("decode", fmt::format("network camera {}: a frame that does not decode", config_.cameras[c].id));
      was = st;
    }
  }

  network::ReceiveConfig config_;
  std::uint64_t limit_;
  PipelineMetrics& metrics_;
  std::vector<network::ReceiverStats> counted_;  // what was already counted into metrics_
  std::vector<std::optional<std::int64_t>> last_mismatch_ns_;  // when each camera's format_mismatch last grew
  std::vector<std::uint64_t> emitted_;
  std::mutex mutex_;
  std::condition_variable cv_;
  std::deque<network::ReceivedFrame> queue_;
  std::unique_ptr<network::RtpCameraReceiver> receiver_;
};

}  // namespace

std::unique_ptr<FrameSource> make_network_source(const network::ReceiveConfig& config, std::uint64_t frame_limit,
                                                 PipelineMetrics& metrics) {
  return std::make_unique<NetworkFrameSource>(config, frame_limit, metrics);
}

std::unique_ptr<FrameSource> make_replay_source(const std::filesystem::path& sequence, const PipelineConfig::Source& config,
                                                PipelineMetrics& metrics, const std::atomic<bool>& stop,
                                                std::function<bool()> busy) {
  return std::make_unique<ReplayFrameSource>(sequence, config, metrics, stop, std::move(busy));
}

std::unique_ptr<FrameSource> make_v4l2_source(const std::filesystem::path& capture_config, std::size_t camera,
                                              std::uint64_t frame_limit, PipelineMetrics& metrics) {
  const ConfigNode root = ConfigNode::load_file(capture_config);
  auto cams = capture::read_capture_config(root.child("capture"));
  if (camera >= cams.size())
    fail(ErrorCode::kConfig, "{}: capture.cameras has {} cameras, camera {} requested", capture_config.string(),
         cams.size(), camera);
  return std::make_unique<V4l2FrameSource>(cams[camera], camera, frame_limit, metrics);
}

// ---------------------------------------------------------------- tracking

TrackingStage::TrackingStage(std::shared_ptr<const AamModel> model, const IcAamFitter::Config& fit,
                             const FaceDetector::Config& detect, const AamTracker::Config& tracker, std::size_t cameras,
                             std::uint64_t max_gap_frames, PipelineMetrics* metrics)
    : last_frame_(cameras), tracked_(cameras), max_gap_frames_(max_gap_frames), metrics_(metrics) {
  for (std::size_t c = 0; c < cameras; ++c)
    trackers_.push_back(std::make_unique<AamTracker>(model, fit, FaceDetector(detect), tracker));
}

TrackingStage::TrackingStage(std::unique_ptr<MultiViewFaceTracker> tracker, PipelineMetrics* metrics)
    : multiview_(std::move(tracker)),
      last_frame_(multiview_->camera_count()),
      tracked_(multiview_->camera_count()),
      max_gap_frames_(0),
      metrics_(metrics) {}

void TrackingStage::process(Packet& set) {
  if (multiview_) track_multiview(set.frame);
  else set.frame.landmarks = track(set.frame.cameras);
}

void TrackingStage::warm_up() {
  if (multiview_) multiview_->warm_up();
}

void TrackingStage::track_multiview(PipelineFrame& frame) {
  const std::size_t n = multiview_->camera_count();
  images_.assign(n, cv::Mat());
  std::uint64_t at = 0;
  for (std::size_t c = 0; c < n && c < frame.cameras.size(); ++c) {
    if (!frame.cameras[c]) continue;
    images_[c] = frame.cameras[c]->image;
    at = std::max(at, frame.cameras[c]->frame_index + (frame.cameras[c]->loop_pass << 32));
  }
  const MultiViewFrame r = multiview_->track(images_, at);
  frame.landmarks.assign(n, ViewLandmarks{});
  for (std::size_t c = 0; c < n; ++c) {
    const MultiViewView& v = r.views[c];
    if (v.detector_ran) detector_runs_.fetch_add(1, std::memory_order_relaxed);
    if (metrics_ && v.outcome != MultiViewView::Outcome::kNoFrame) metrics_->record_stage_cpu_ns("track_camera", v.cpu_ns);
    frame.landmarks[c].model_px = v.model_px;
    if (v.outcome != MultiViewView::Outcome::kUsed || !r.fitted()) continue;
    frame.landmarks[c].tracked = true;
    if (v.fit.landmarks.size() == imm::kPointCount) {
      frame.landmarks[c].points = v.fit.landmarks;
    } else {
      // A 68-point AAM: the fusion and the feature regions read IMM contours.
      const Landmarks& l = v.fit.landmarks;
      const auto imm = imm58_from_ibug68([&](std::size_t i) { return glm::dvec2(l.x[i], l.y[i]); });
      Landmarks& out = frame.landmarks[c].points;
      out.x.resize(imm.size());
      out.y.resize(imm.size());
      for (std::size_t i = 0; i < imm.size(); ++i) {
        out.x[i] = static_cast<float>(imm[i].x);
        out.y[i] = static_cast<float>(imm[i].y);
      }
    }
    tracked_[c].fetch_add(1, std::memory_order_relaxed);
  }
  if (metrics_) metrics_->record_stage_cpu_ns("track_3d", r.fit_3d_cpu_ns);
  frame.head.valid = r.state != MultiViewFrame::State::kLost;
  frame.head.fitted = r.fitted();
  frame.head.R = r.head_R;
  frame.head.t = r.head_t;
  frame.head.weights = r.weights;
  frame.head.views_used = r.views_used;
}

std::vector<ViewLandmarks> TrackingStage::track(const std::vector<std::optional<PipelineCameraFrame>>& frames) {
  std::vector<ViewLandmarks> out(trackers_.size());
  tbb::parallel_for(std::size_t{0}, std::min(frames.size(), trackers_.size()), [&](std::size_t c) {
    if (!frames[c] || frames[c]->image.empty()) return;
    // Dropped frames in between mean more motion than a tracked fit
    // converges over: start again from a detection.
    const std::uint64_t at = frames[c]->frame_index + (frames[c]->loop_pass << 32);
    if (last_frame_[c] && (at < *last_frame_[c] || at - *last_frame_[c] > max_gap_frames_)) trackers_[c]->reset();
    last_frame_[c] = at;
    const std::int64_t cpu0 = thread_cpu_now_ns();
    const AamTracker::Frame r = trackers_[c]->track(frames[c]->image);
    if (metrics_) metrics_->record_stage_cpu_ns("track_camera", thread_cpu_now_ns() - cpu0);
    if (r.detector_ran) detector_runs_.fetch_add(1, std::memory_order_relaxed);
    if (r.source == AamTracker::Source::kLost || r.fit.landmarks.size() != imm::kPointCount) return;
    out[c].tracked = true;
    out[c].points = r.fit.landmarks;
    tracked_[c].fetch_add(1, std::memory_order_relaxed);
  });
  return out;
}

// ---------------------------------------------------------------- head

HeadStage::HeadStage(std::unique_ptr<LandmarkFusion> fusion, std::unique_ptr<ExpressionFitter> expression,
                     std::size_t expression_count, const PipelineConfig::Avatar& avatar, std::vector<PinholeCamera> cameras,
                     PipelineMetrics& metrics)
    : fusion_(std::move(fusion)),
      expression_(std::move(expression)),
      avatar_(avatar),
      cameras_(std::move(cameras)),
      metrics_(metrics),
      last_expression_(expression_count, 0.0f) {
  // The fused landmarks are IMM points: their jaw contour is not the
  // model's jaw vertices (LandmarkCorrespondence::at_the_ibug_point).
  for (const LandmarkCorrespondence& k : imm_to_ibug68())
    if (k.at_the_ibug_point &&
        std::find(avatar_.ignore_ibug.begin(), avatar_.ignore_ibug.end(), k.ibug) == avatar_.ignore_ibug.end())
      fitted_.push_back(k);
}

void HeadStage::process(Packet& p) {
  if (p.frame.head.valid) {
    process_tracked_head(p);
    return;
  }
  p.frame.fused = fusion_->fuse(p.frame.landmarks);
  const bool found = p.frame.fused.source != FusedLandmarks::Source::kLost;
  if (found) last_pose_ = RigidTransform{p.frame.fused.head_R, p.frame.fused.head_t};
  if (expression_) {
    if (found) {
      if (const auto fit = fit_expression(p.frame)) {
        last_pose_ = RigidTransform{fit->head_R, fit->head_t};
        last_expression_ = fit->output_weights;  // what to show (Config::output_prior_scale)
        p.frame.expression_fitted = true;
      }
    } else {
      expression_->reset();  // tracking resumes from a detection: no temporal prior across the gap
    }
  }
  publish(p);
}

// The pose and weights to draw with: this set's, or the last ones while the
// face is lost (the model freezes at its last pose and expression).
void HeadStage::publish(Packet& p) const {
  if (avatar_.enabled) {
    p.expression = last_expression_;
    p.frame.expression_weights = last_expression_;
  }
  if (last_pose_) {
    p.pose_valid = true;
    p.pose_R = last_pose_->R;
    p.pose_t = last_pose_->t;
    p.frame.avatar_R = last_pose_->R;
    p.frame.avatar_t = last_pose_->t;
  }
}

// The multi-view tracker fitted the pose and weights already: the fusion
// only places the landmarks in the model frame at that pose (for the
// feature weights), and a coasting tracker's prediction is drawn but not
// counted as a fit.
void HeadStage::process_tracked_head(Packet& p) {
  const TrackedHead& head = p.frame.head;
  const RigidTransform pose{head.R, head.t};
  if (head.fitted) {
    p.frame.fused = fusion_->fuse(p.frame.landmarks, &pose);
    last_pose_ = pose;
    if (avatar_.enabled && head.weights.size() == last_expression_.size()) {
      last_expression_ = head.weights;
      p.frame.expression_fitted = true;
    }
  }
  publish(p);
}

// The 53 expression weights and pose from this set's landmarks: with two or
// more tracked views from the fused 3D landmarks, with one from its pixels.
// Landmarks: the ICT-68 points that have IMM partners, the others missing.
// A fit that throws (degenerate landmarks) counts as lost.
std::optional<ExpressionFit> HeadStage::fit_expression(const PipelineFrame& frame) {
  const std::size_t L = 68;
  const double nan = std::numeric_limits<double>::quiet_NaN();
  try {
    if (frame.fused.views >= 2 && avatar_.fit_from == PipelineConfig::Avatar::FitFrom::kWorld) {
      Landmarks3d obs;
      obs.points.assign(L, glm::dvec3(nan));
      obs.weights.assign(L, 0.0f);
      for (const LandmarkCorrespondence& k : fitted_) {
        obs.points[static_cast<std::size_t>(k.ibug)] = ibug_from_imm(k, [&](std::size_t i) { return frame.fused.world_points[i]; });
        obs.weights[static_cast<std::size_t>(k.ibug)] = 1.0f;
      }
      return expression_->fit_3d(obs);
    }
    std::size_t v = 0;
    while (v < frame.landmarks.size() && !frame.landmarks[v].tracked) ++v;
    if (v == frame.landmarks.size()) return std::nullopt;
    const Landmarks& tracked = frame.landmarks[v].points;
    Landmarks2d obs;
    obs.pixels.assign(L, glm::dvec2(nan));
    obs.weights.assign(L, 0.0f);
    for (const LandmarkCorrespondence& k : fitted_) {
      obs.pixels[static_cast<std::size_t>(k.ibug)] = ibug_from_imm(k, [&](std::size_t i) { return glm::dvec2(tracked.x[i], tracked.y[i]); });
      obs.weights[static_cast<std::size_t>(k.ibug)] = 1.0f;
    }
    return expression_->fit_2d(obs, mono_camera(cameras_[v]));
  } catch (const Error& e) {
    metrics_.count_drop("expression_fit_failed");
    expression_->reset();
    return std::nullopt;
  }
}

// ---------------------------------------------------------------- weights

WeightStage::WeightStage(Surfels model, FeatureRegionConfig regions, ModelLabelConfig model_frame,
                         const DeformableFaceModel* face, ResampleStage* resample, Labelling labelling)
    : model_(std::move(model)),
      regions_(regions),
      model_frame_(model_frame),
      face_(face),
      resample_(resample),
      labelling_(labelling),
      index_(model_, model_frame_) {
  // Only the weights are kept (kSkin and kNone weigh the same, and only
  // weights reach the resampler); the reference also keeps the labels.
  model_.labels.clear();
  if (labelling_ == Labelling::kEveryPoint) model_.labels.assign(model_.size(), static_cast<std::uint8_t>(FeatureLabel::kNone));
  model_.weights.assign(model_.size(), weight_for(FeatureLabel::kNone, regions_));
  if (face_ && labelling_ == Labelling::kEveryPoint) {
    all_points_.resize(model_.size());
    for (std::uint32_t i = 0; i < all_points_.size(); ++i) all_points_[i] = i;
  }
  // The candidates never outnumber the front-facing points; reserving them
  // keeps the first sets from growing these buffers on the frame path.
  visited_.reserve(index_.size());
  labels_.reserve(index_.size());
  featured_.reserve(index_.size());
  if (face_) {
    deformed_.positions.reserve(model_.size() / 2);
    deformed_.normals.reserve(model_.size() / 2);
  }
}

void WeightStage::process(Packet& p) {
  if (p.frame.fused.source == FusedLandmarks::Source::kLost) return;
  std::vector<std::uint32_t> changed;
  if (face_ && !p.expression.empty()) {
    // Regions follow the deformed face: label the model's points where the
    // current expression puts them, with the landmarks taken from the world
    // into the frame of the pose drawn with (model = Rᵀ·(world − t)).
    const std::vector<glm::dvec3>& world = p.frame.fused.world_points;
    model_landmarks_.resize(world.size());
    const glm::dmat3 Rt = glm::transpose(p.pose_R);
    for (std::size_t i = 0; i < world.size(); ++i) model_landmarks_[i] = Rt * (world[i] - p.pose_t);
    changed = update(model_landmarks_, p.expression);
  } else {
    changed = update(p.frame.fused.model_points);
  }
  p.frame.changed_points = changed.size();
  if (!changed.empty() && resample_) {
    std::vector<float> w(changed.size());
    for (std::size_t k = 0; k < changed.size(); ++k) w[k] = model_.weights[changed[k]];
    resample_->post(changed, w, p.frame.set_index);
  }
}

void WeightStage::prime(std::span<const glm::dvec3> landmarks) {
  const std::vector<std::uint32_t> changed = update(landmarks);
  if (changed.empty() || !resample_) return;
  std::vector<float> w(changed.size());
  for (std::size_t k = 0; k < changed.size(); ++k) w[k] = model_.weights[changed[k]];
  resample_->post(changed, w, 0);
  resample_->process();
}

std::vector<std::uint32_t> WeightStage::update(std::span<const glm::dvec3> landmarks, std::span<const float> expression) {
  if (!expression.empty() && !face_) precondition_failed("WeightStage::update: an expression without a face model");
  const bool deform = !expression.empty();
  if (labelling_ == Labelling::kEveryPoint) {
    if (deform) face_->deform(expression, all_points_, deformed_);
    const std::vector<std::uint8_t> labels =
        label_model_points(deform ? deformed_ : model_, landmarks, regions_, model_frame_);
    visited_count_ = labels.size();
    return apply_labels(model_, labels, regions_);
  }
  const FrontalLabelRaster raster(landmarks, regions_, model_frame_);
  if (deform) {
    face_->deform_within(expression, raster.feature_bounds(), model_frame_.min_facing, visited_, deformed_);
    labels_.resize(visited_.size());
    for (std::size_t k = 0; k < visited_.size(); ++k) labels_[k] = raster.label(deformed_.positions[k], deformed_.normals[k]);
  } else {
    index_.points_within(raster.feature_bounds(), visited_);
    labels_.resize(visited_.size());
    for (std::size_t k = 0; k < visited_.size(); ++k) {
      const std::uint32_t i = visited_[k];
      labels_[k] = raster.label(model_.positions[i], model_.normals[i]);
    }
  }
  visited_count_ = visited_.size();
  return apply_partial_weights(model_.weights, visited_, labels_, featured_, regions_);
}

// ---------------------------------------------------------------- resampling

ResampleStage::ResampleStage(const Surfels& model, const SpectralSamplerConfig& config, std::size_t target,
                             std::uint32_t halo_cells, const RenderConfig::Radius& radius)
    : radius_(radius) {
  base_.positions = model.positions;
  base_.normals = model.normals;
  base_.colors = model.colors;
  Surfels uniform = model;
  uniform.weights.clear();
  uniform.labels.clear();
  SampleTarget t;
  t.count = std::min(target, model.size());
  const SpectralSampling first = SpectralSampler(config)(uniform, t);
  sigma_p_mm_ = first.sigma_p_mm;
  sampler_ = std::make_unique<IncrementalSpectralSampler>(uniform, config, sigma_p_mm_, halo_cells);
  publish();
}

void ResampleStage::post(std::span<const std::uint32_t> indices, std::span<const float> weights, std::uint64_t set_index) {
  std::lock_guard lock(mutex_);
  for (std::size_t k = 0; k < indices.size(); ++k) pending_[indices[k]] = weights[k];
  if (!oldest_pending_) oldest_pending_ = set_index;
}

std::uint64_t ResampleStage::age_frames(std::uint64_t set_index) const {
  std::lock_guard lock(mutex_);
  std::optional<std::uint64_t> oldest = oldest_in_pass_;
  if (oldest_pending_ && (!oldest || *oldest_pending_ < *oldest)) oldest = oldest_pending_;
  return oldest && set_index > *oldest ? set_index - *oldest : 0;
}

bool ResampleStage::has_pending() const {
  std::lock_guard lock(mutex_);
  return !pending_.empty();
}

bool ResampleStage::process() {
  std::unordered_map<std::uint32_t, float> work;
  {
    std::lock_guard lock(mutex_);
    work.swap(pending_);
    oldest_in_pass_ = oldest_pending_;
    oldest_pending_.reset();
  }
  if (work.empty()) return false;
  std::vector<std::uint32_t> idx;
  std::vector<float> w;
  idx.reserve(work.size());
  w.reserve(work.size());
  for (const auto& [i, wi] : work) {
    idx.push_back(i);
    w.push_back(wi);
  }
  try {
    sampler_->update_weights(idx, w);
  } catch (...) {
    std::lock_guard lock(mutex_);
    oldest_in_pass_.reset();
    throw;
  }
  publish();
  updates_.fetch_add(1, std::memory_order_relaxed);
  return true;
}

void ResampleStage::publish() {
  auto set = std::make_shared<SampleSet>();
  set->indices = sampler_->samples();
  if (std::vector<glm::vec3> on_surface = sampler_->sample_positions(); !on_surface.empty()) {
    // positions: surface: the samples are new points on the surface, coloured
    // by the surface fit that placed them (eq. 5 over the whole set on every
    // update would cost more than the update itself; the start point's
    // colour lies up to half a spacing away). Each rides on its start point
    // when the face deforms (the offset).
    set->offsets.resize(set->indices.size());
    for (std::size_t k = 0; k < set->indices.size(); ++k)
      set->offsets[k] = on_surface[k] - base_.positions[set->indices[k]];
    set->splats.positions = std::move(on_surface);
    set->splats.normals = sampler_->sample_normals();
    set->splats.colors = sampler_->sample_colors();
  } else {
    set->splats = base_.select(set->indices);
  }
  set->splats.radii = splat_radii(set->splats.positions, radius_);
  std::lock_guard lock(mutex_);
  set->version = (latest_ ? latest_->version : 0) + 1;
  latest_ = std::move(set);
  oldest_in_pass_.reset();
}

std::shared_ptr<const SampleSet> ResampleStage::latest() const {
  std::lock_guard lock(mutex_);
  return latest_;
}

// ---------------------------------------------------------------- rendering

RenderWorker::RenderWorker(const Options& options, const ResampleStage& samples, const DeformableFaceModel* face,
                           PipelineMetrics& metrics)
    : options_(options), samples_(samples), face_(face), metrics_(metrics) {
  std::promise<void> started;
  std::future<void> ready = started.get_future();
  thread_ = std::thread([this, &started] { loop(&started); });
  try {
    ready.get();
  } catch (...) {
    thread_.join();
    throw;
  }
}

RenderWorker::~RenderWorker() {
  {
    std::lock_guard lock(mutex_);
    quit_ = true;
  }
  cv_.notify_all();
  if (thread_.joinable()) thread_.join();
}

void RenderWorker::run_on_gl_thread(std::function<void(RenderWorker&)> job) {
  {
    std::lock_guard lock(mutex_);
    jobs_.push_back(std::move(job));
  }
  cv_.notify_one();
}

void RenderWorker::warm_up() {
  std::promise<void> drawn;
  std::future<void> done = drawn.get_future();
  run_on_gl_thread([&drawn](RenderWorker& worker) {
    try {
      worker.ensure_uploaded(worker.samples_.latest());
      if (worker.face_ && worker.uploaded_) {
        const std::vector<float> neutral(worker.face_->expression_names().size(), 0.0f);
        worker.apply_expression(neutral);
      }
      worker.render(glm::dmat3(1.0), glm::dvec3(0.0), worker.options_.read_back);
      drawn.set_value();
    } catch (...) {
      drawn.set_exception(std::current_exception());
    }
  });
  done.get();
}

void RenderWorker::submit(PacketPtr set, Done done) {
  run_on_gl_thread([set = std::move(set), done = std::move(done)](RenderWorker& worker) mutable {
    const std::int64_t t0 = monotonic_now_ns();
    const std::int64_t cpu0 = thread_cpu_now_ns();
    std::exception_ptr error;
    try {
      worker.draw(*set);
    } catch (...) {
      error = std::current_exception();
    }
    if (!error) worker.metrics_.record_stage_cpu_ns("render", thread_cpu_now_ns() - cpu0);
    done(std::move(set), monotonic_now_ns() - t0, error);
  });
}

void RenderWorker::draw(Packet& p) {
  ensure_uploaded(samples_.latest());
  metrics_.record_count("sample_age_frames", samples_.age_frames(p.frame.set_index));
  if (face_ && !p.expression.empty()) apply_expression(p.expression);
  if (p.pose_valid) {
    p.frame.render_bgr = render(p.pose_R, p.pose_t, options_.read_back);
    p.frame.splats = uploaded_splats();
  } else if (options_.read_back) {
    p.frame.render_bgr = cv::Mat(options_.view.height, options_.view.width, CV_8UC3, cv::Scalar(0, 0, 0));
  }
  p.frame.sample_version = uploaded_version_;
  if (options_.window) {
    const std::string status = fmt::format("{:.1f} fps  {} splats  latency {:.0f} ms", metrics_.fps(), p.frame.splats,
                                           (monotonic_now_ns() - p.arrival_ns) * 1e-6);
    cv::Mat shown;
    if (options_.side_by_side) shown = display_image(p.frame, options_.view_camera, status);
    if (!present(shown, "facestream - " + status) && options_.stop_on_close) options_.stop_on_close->store(true);
    if (options_.window_screenshots) p.frame.window_bgr = screenshot_bgr(*window_);
  }
}

void RenderWorker::loop(std::promise<void>* started) {
  try {
    if (options_.window) {
      WindowOptions w;
      w.width = options_.window_width;
      w.height = options_.window_height;
      w.title = "facestream";
      window_ = std::make_unique<EglWindow>(w);
      gl_renderer_ = window_->info().gl_renderer;
      renderer_ = std::make_unique<SplatRenderer>(options_.config, window_->info());
      blitter_ = std::make_unique<ImageBlitter>(window_->info());
    } else {
      HeadlessOptions h;
      h.device_index = options_.config.egl_device_index;
      context_ = std::make_unique<EglContext>(h);
      gl_renderer_ = context_->info().gl_renderer;
      renderer_ = std::make_unique<SplatRenderer>(options_.config, context_->info());
    }
    started->set_value();
  } catch (...) {
    started->set_exception(std::current_exception());
    return;
  }
  for (;;) {
    std::function<void(RenderWorker&)> job;
    {
      std::unique_lock lock(mutex_);
      cv_.wait(lock, [&] { return quit_ || !jobs_.empty(); });
      if (jobs_.empty()) break;  // quit with nothing left
      job = std::move(jobs_.front());
      jobs_.pop_front();
    }
    job(*this);  // jobs catch their own errors
  }
  blitter_.reset();
  renderer_.reset();
  window_.reset();
  context_.reset();
}

void RenderWorker::ensure_uploaded(const std::shared_ptr<const SampleSet>& set) {
  if (!set || set->version == uploaded_version_) return;
  // A new sample set is a new cloud (samples come and go), so it is one
  // upload of ≤ 100k × 24 bytes; the frames in between reuse the buffers.
  renderer_->upload(set->splats);
  uploaded_version_ = set->version;
  uploaded_ = set;
}

void RenderWorker::apply_expression(std::span<const float> weights) {
  if (!uploaded_ || uploaded_->indices.empty()) return;
  face_->deform(weights, uploaded_->indices, deformed_);
  // Samples off the dense points ride on their start point: the offset is a
  // fraction of the sample spacing, over which the face moves almost rigidly.
  for (std::size_t k = 0; k < uploaded_->offsets.size(); ++k) deformed_.positions[k] += uploaded_->offsets[k];
  renderer_->update(deformed_, 0, deformed_.size());
}

std::size_t RenderWorker::uploaded_splats() const noexcept { return renderer_ ? renderer_->size() : 0; }

cv::Mat RenderWorker::render(const glm::dmat3& head_R, const glm::dvec3& head_t, bool read_back) {
  const PinholeCamera& camera = options_.view;
  // Draw the model frame directly: the camera sees the model through the
  // head pose, [R_c·R_h | R_c·t_h + t_c].
  PinholeCamera posed = camera;
  posed.R = camera.R * head_R;
  posed.t = camera.R * head_t + camera.t;
  renderer_->render(posed, options_.method, ReadBack::kColor);  // only colour is ever read back or shown
  if (!read_back) {
    renderer_->finish();
    return {};
  }
  const RenderImages images = renderer_->read_images(ReadBack::kColor);
  cv::Mat rgba(images.height, images.width, CV_8UC4, const_cast<glm::u8vec4*>(images.color.data()));
  cv::Mat bgr;
  cv::cvtColor(rgba, bgr, cv::COLOR_RGBA2BGR);
  return bgr;
}

bool RenderWorker::present(const cv::Mat& image, const std::string& title) {
  if (!window_) return true;
  const WindowEvents events = window_->poll_events();
  if (image.empty()) renderer_->blit_to_window(window_->width(), window_->height());
  else blitter_->draw(image, window_->width(), window_->height());
  window_->swap_buffers();
  window_->set_title(title);
  return !events.close_requested;
}

// ---------------------------------------------------------------- output

VideoSink::VideoSink(std::filesystem::path out, const std::string& codec, double fps)
    : out_(std::move(out)), codec_(codec), fps_(fps) {
  png_ = out_.extension() != ".mkv";
  if (png_) {
    std::error_code ec;
    std::filesystem::create_directories(out_, ec);
    if (ec) fail(ErrorCode::kIo, "cannot create the output directory {}: {}", out_.string(), ec.message());
  } else if (out_.has_parent_path()) {
    std::error_code ec;
    std::filesystem::create_directories(out_.parent_path(), ec);
  }
}

void VideoSink::open(cv::Size size) {
  if (png_ || (writer_.isOpened() && size == size_)) return;
  if (writer_.isOpened()) writer_.release();
  const int fourcc = codec_ == "ffv1" ? cv::VideoWriter::fourcc('F', 'F', 'V', '1') : cv::VideoWriter::fourcc('M', 'J', 'P', 'G');
  if (!writer_.open(out_.string(), cv::CAP_FFMPEG, fourcc, fps_, size, true))
    fail(ErrorCode::kIo, "cannot open the video output {} ({} in Matroska through OpenCV's FFmpeg backend)", out_.string(),
         codec_);
  size_ = size;
}

void VideoSink::write(const cv::Mat& frame) {
  if (png_) {
    const auto file = out_ / fmt::format("frame_{:06d}.png", frames_);
    if (!cv::imwrite(file.string(), frame)) fail(ErrorCode::kIo, "cannot write {}", file.string());
  } else {
    if (frames_ == 0 || !writer_.isOpened()) open(frame.size());  // open() keeps a writer warm_up opened at this size
    writer_.write(frame);
  }
  ++frames_;
}

void VideoSink::close() {
  if (writer_.isOpened()) writer_.release();
}

cv::Mat compose_side_by_side(const cv::Mat& camera_bgr, const ViewLandmarks& landmarks, const cv::Mat& render_bgr,
                             int height_px) {
  cv::Mat left;
  double s = 1.0;  // camera pixels -> left-half pixels
  if (camera_bgr.empty()) {
    const cv::Size size = height_px > 0 && !render_bgr.empty()
                              ? cv::Size(std::max(1, static_cast<int>(std::lround(static_cast<double>(render_bgr.cols) * height_px / render_bgr.rows))), height_px)
                              : render_bgr.size();
    left = cv::Mat(size, CV_8UC3, cv::Scalar(0, 0, 0));
  } else if (height_px > 0 && height_px != camera_bgr.rows) {
    s = static_cast<double>(height_px) / camera_bgr.rows;
    cv::resize(camera_bgr, left, cv::Size(std::max(1, static_cast<int>(std::lround(camera_bgr.cols * s))), height_px), 0, 0,
               s < 1 ? cv::INTER_AREA : cv::INTER_LINEAR);
  } else {
    left = camera_bgr.clone();
  }
  if (landmarks.tracked) {
    for (const imm::Range& path : imm::kPaths)
      for (std::size_t i = path.begin; i < path.begin + path.count; ++i)
        cv::circle(left, {static_cast<int>(std::lround(landmarks.points.x[i] * s)), static_cast<int>(std::lround(landmarks.points.y[i] * s))},
                   2, cv::Scalar(40, 230, 40), cv::FILLED, cv::LINE_AA);
  } else {
    cv::putText(left, "no face", {12, 28}, cv::FONT_HERSHEY_SIMPLEX, 0.8, cv::Scalar(40, 40, 230), 2, cv::LINE_AA);
  }
  cv::Mat right = render_bgr;
  if (right.empty()) right = cv::Mat(left.size(), CV_8UC3, cv::Scalar(0, 0, 0));
  if (right.size() != left.size()) cv::resize(right, right, left.size());
  cv::Mat out;
  cv::hconcat(left, right, out);
  return out;
}

cv::Mat display_image(const PipelineFrame& frame, std::size_t view_camera, const std::string& status, int height_px) {
  const auto& cam = frame.cameras.at(view_camera);
  const ViewLandmarks none;
  cv::Mat out = compose_side_by_side(cam ? cam->image : cv::Mat(),
                                     frame.landmarks.size() > view_camera ? frame.landmarks[view_camera] : none,
                                     frame.render_bgr, height_px);
  draw_status(out, status);
  return out;
}

SinkStage::SinkStage(std::unique_ptr<VideoSink> video, bool side_by_side, std::size_t view_camera, int video_height_px,
                     std::function<void(const PipelineFrame&)> on_frame)
    : video_(std::move(video)),
      side_by_side_(side_by_side),
      view_camera_(view_camera),
      video_height_px_(video_height_px),
      on_frame_(std::move(on_frame)) {}

void SinkStage::process(Packet& p) {
  if (video_) {
    video_->write(side_by_side_ ? display_image(p.frame, view_camera_,
                                                fmt::format("latency {:.0f} ms  {} splats", p.frame.end_to_end_ns * 1e-6,
                                                            p.frame.splats),
                                                video_height_px_)
                                : p.frame.render_bgr);
  }
  if (on_frame_) on_frame_(p.frame);
  sets_done_.fetch_add(1, std::memory_order_relaxed);
}

void SinkStage::warm_up(cv::Size camera, cv::Size render) {
  if (!video_) return;
  if (!side_by_side_) {
    video_->open(render);
    return;
  }
  PipelineFrame blank;
  blank.cameras.resize(view_camera_ + 1);
  blank.cameras[view_camera_].emplace();
  blank.cameras[view_camera_]->image = cv::Mat(camera, CV_8UC3, cv::Scalar(0, 0, 0));
  blank.landmarks.resize(view_camera_ + 1);
  blank.render_bgr = cv::Mat(render, CV_8UC3, cv::Scalar(0, 0, 0));
  video_->open(display_image(blank, view_camera_, "", video_height_px_).size());
}

void SinkStage::close() {
  if (video_) video_->close();
}

void draw_status(cv::Mat& image, const std::string& text) {
  const int band = 26;
  cv::Mat bottom = image(cv::Rect(0, image.rows - band, image.cols, band));
  bottom *= 0.35;
  cv::putText(image, text, {10, image.rows - 8}, cv::FONT_HERSHEY_SIMPLEX, 0.55, cv::Scalar(235, 235, 235), 1, cv::LINE_AA);
}

}  // namespace facestream::stream
