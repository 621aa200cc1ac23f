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

  const SequenceReader& reader() const { return reader_; }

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

}  // namespace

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
                             std::uint64_t max_gap_frames)
    : last_frame_(cameras), max_gap_frames_(max_gap_frames) {
  for (std::size_t c = 0; c < cameras; ++c)
    trackers_.push_back(std::make_unique<AamTracker>(model, fit, FaceDetector(detect), tracker));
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
    const AamTracker::Frame r = trackers_[c]->track(frames[c]->image);
    if (r.detector_ran) detector_runs_.fetch_add(1, std::memory_order_relaxed);
    if (r.source == AamTracker::Source::kLost || r.fit.landmarks.size() != imm::kPointCount) return;
    out[c].tracked = true;
    out[c].points = r.fit.landmarks;
  });
  return out;
}

// ---------------------------------------------------------------- weights

WeightStage::WeightStage(Surfels model, FeatureRegionConfig regions, ModelLabelConfig model_frame)
    : model_(std::move(model)), regions_(regions), model_frame_(model_frame) {
  model_.labels.assign(model_.size(), static_cast<std::uint8_t>(FeatureLabel::kNone));
  model_.weights.assign(model_.size(), weight_for(FeatureLabel::kNone, regions_));
}

std::vector<std::uint32_t> WeightStage::update(std::span<const glm::dvec3> landmarks, const Surfels* deformed) {
  const std::vector<std::uint8_t> labels =
      label_model_points(deformed ? *deformed : model_, landmarks, regions_, model_frame_);
  return apply_labels(model_, labels, regions_);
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

void ResampleStage::post(std::span<const std::uint32_t> indices, std::span<const float> weights) {
  std::lock_guard lock(mutex_);
  for (std::size_t k = 0; k < indices.size(); ++k) pending_[indices[k]] = weights[k];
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
  sampler_->update_weights(idx, w);
  publish();
  updates_.fetch_add(1, std::memory_order_relaxed);
  return true;
}

void ResampleStage::publish() {
  auto set = std::make_shared<SampleSet>();
  const std::vector<std::uint32_t> samples = sampler_->samples();
  set->indices = samples;
  set->splats.positions.reserve(samples.size());
  for (std::uint32_t i : samples) {
    set->splats.positions.push_back(base_.positions[i]);
    set->splats.normals.push_back(base_.normals[i]);
    set->splats.colors.push_back(base_.colors[i]);
  }
  set->splats.radii = splat_radii(set->splats.positions, radius_);
  std::lock_guard lock(mutex_);
  set->version = (latest_ ? latest_->version : 0) + 1;
  latest_ = std::move(set);
}

std::shared_ptr<const SampleSet> ResampleStage::latest() const {
  std::lock_guard lock(mutex_);
  return latest_;
}

// ---------------------------------------------------------------- rendering

RenderWorker::RenderWorker(const Options& options) : options_(options) {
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

void RenderWorker::submit(std::function<void(RenderWorker&)> job) {
  {
    std::lock_guard lock(mutex_);
    jobs_.push_back(std::move(job));
  }
  cv_.notify_one();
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

void RenderWorker::apply_expression(const DeformableFaceModel& face, std::span<const float> weights) {
  if (!uploaded_ || uploaded_->indices.empty()) return;
  face.deform(weights, uploaded_->indices, deformed_);
  renderer_->update(deformed_, 0, deformed_.size());
}

std::size_t RenderWorker::uploaded_splats() const noexcept { return renderer_ ? renderer_->size() : 0; }

cv::Mat RenderWorker::render(const PinholeCamera& camera, const glm::dmat3& head_R, const glm::dvec3& head_t,
                             bool read_back) {
  // Draw the model frame directly: the camera sees the model through the
  // head pose, [R_c·R_h | R_c·t_h + t_c].
  PinholeCamera posed = camera;
  posed.R = camera.R * head_R;
  posed.t = camera.R * head_t + camera.t;
  renderer_->render(posed, options_.method);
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

cv::Mat RenderWorker::window_screenshot() const {
  if (!window_) return {};
  return screenshot_bgr(*window_);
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

void VideoSink::write(const cv::Mat& frame) {
  if (png_) {
    const auto file = out_ / fmt::format("frame_{:06d}.png", frames_);
    if (!cv::imwrite(file.string(), frame)) fail(ErrorCode::kIo, "cannot write {}", file.string());
  } else {
    if (!writer_.isOpened()) {
      const int fourcc = codec_ == "ffv1" ? cv::VideoWriter::fourcc('F', 'F', 'V', '1') : cv::VideoWriter::fourcc('M', 'J', 'P', 'G');
      if (!writer_.open(out_.string(), cv::CAP_FFMPEG, fourcc, fps_, frame.size(), true))
        fail(ErrorCode::kIo, "cannot open the video output {} ({} in Matroska through OpenCV's FFmpeg backend)",
             out_.string(), codec_);
    }
    writer_.write(frame);
  }
  ++frames_;
}

void VideoSink::close() {
  if (writer_.isOpened()) writer_.release();
}

cv::Mat compose_side_by_side(const cv::Mat& camera_bgr, const ViewLandmarks& landmarks, const cv::Mat& render_bgr) {
  cv::Mat left = camera_bgr.empty() ? cv::Mat(render_bgr.size(), CV_8UC3, cv::Scalar(0, 0, 0)) : camera_bgr.clone();
  if (landmarks.tracked) {
    for (const imm::Range& path : imm::kPaths)
      for (std::size_t i = path.begin; i < path.begin + path.count; ++i)
        cv::circle(left, {static_cast<int>(std::lround(landmarks.points.x[i])), static_cast<int>(std::lround(landmarks.points.y[i]))},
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

void draw_status(cv::Mat& image, const std::string& text) {
  const int band = 26;
  cv::Mat bottom = image(cv::Rect(0, image.rows - band, image.cols, band));
  bottom *= 0.35;
  cv::putText(image, text, {10, image.rows - 8}, cv::FONT_HERSHEY_SIMPLEX, 0.55, cv::Scalar(235, 235, 235), 1, cv::LINE_AA);
}

}  // namespace facestream::stream
