// The units the streaming graph is built from (internal to facestream_runtime).
// Each is a plain class with declared inputs and outputs and no knowledge of
// the graph; streaming_pipeline.cpp wires them into TBB nodes.
#pragma once

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <future>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <thread>
#include <unordered_map>
#include <vector>

#include <opencv2/core/mat.hpp>
#include <opencv2/videoio.hpp>

#include "facestream/aam/aam_model.h"
#include "facestream/aam/aam_tracker.h"
#include "facestream/features/feature_regions.h"
#include "facestream/features/model_labels.h"
#include "facestream/geometry/camera.h"
#include "facestream/geometry/surfels.h"
#include "facestream/gpu/egl_context.h"
#include "facestream/gpu/image_blitter.h"
#include "facestream/replay/deformable_face.h"
#include "facestream/gpu/render_config.h"
#include "facestream/gpu/splat_renderer.h"
#include "facestream/resample/spectral_sampler.h"
#include "facestream/runtime/metrics.h"
#include "facestream/runtime/streaming_pipeline.h"

namespace facestream::stream {

/// A camera frame or the end of a camera's stream, as sources emit them.
struct SourceEvent {
  std::size_t camera = 0;
  std::optional<PipelineCameraFrame> frame;  ///< nullopt: end of stream
};

/// A frame source: one or more cameras fed by one thread. run() emits every
/// frame and finally one end event per camera, and returns; it returns
/// early (after the end events) once `stop` is set.
class FrameSource {
 public:
  virtual ~FrameSource() = default;
  virtual void run(const std::function<void(SourceEvent)>& emit, const std::atomic<bool>& stop) = 0;
  /// Cameras this source feeds (indices into the pipeline's cameras).
  virtual std::vector<std::size_t> cameras() const = 0;
};

/// Replays a recorded sequence: every camera of it, interleaved by capture
/// time (ReplaySource).
/// `stop` (outliving the source) also interrupts a replay that is waiting or catching up.
/// `busy` (optional, thread-safe): true while the graph would drop a new
/// set; realtime replay then skips frames without decoding them.
std::unique_ptr<FrameSource> make_replay_source(const std::filesystem::path& sequence, const PipelineConfig::Source& config,
                                                PipelineMetrics& metrics, const std::atomic<bool>& stop,
                                                std::function<bool()> busy = {});
/// One live V4L2 camera (stages/capture), camera index `camera`.
std::unique_ptr<FrameSource> make_v4l2_source(const std::filesystem::path& capture_config, std::size_t camera,
                                              std::uint64_t frame_limit, PipelineMetrics& metrics);

/// Per camera AAM tracking (detection only when not tracking), cameras in parallel.
class TrackingStage {
 public:
  /// `max_gap_frames`: a camera whose previous tracked frame is more than
  /// this many frames back is re-detected (tracking assumes small motion).
  TrackingStage(std::shared_ptr<const AamModel> model, const IcAamFitter::Config& fit, const FaceDetector::Config& detect,
                const AamTracker::Config& tracker, std::size_t cameras, std::uint64_t max_gap_frames);
  /// One result per camera; an absent frame gives an untracked view.
  std::vector<ViewLandmarks> track(const std::vector<std::optional<PipelineCameraFrame>>& frames);
  std::uint64_t detector_runs() const noexcept { return detector_runs_.load(); }

 private:
  std::vector<std::unique_ptr<AamTracker>> trackers_;
  std::vector<std::optional<std::uint64_t>> last_frame_;  // per camera: frame_index + loop_pass·2^32 of the last frame tracked
  std::uint64_t max_gap_frames_;
  std::atomic<std::uint64_t> detector_runs_{0};
};

/// Per-point feature weights of the head-frame model from fused landmarks.
/// Output: the points whose weight changed (only those go to the resampler).
class WeightStage {
 public:
  WeightStage(Surfels model, FeatureRegionConfig regions, ModelLabelConfig model_frame);
  /// Relabels the model from 58 model-frame landmarks and returns the
  /// indices whose weight changed; model().weights then holds them. With
  /// `deformed` (the model's points under the current expression, same
  /// order), labels are looked up at the deformed positions, so regions
  /// follow the face as it moves.
  std::vector<std::uint32_t> update(std::span<const glm::dvec3> landmarks, const Surfels* deformed = nullptr);
  const Surfels& model() const noexcept { return model_; }

 private:
  Surfels model_;
  FeatureRegionConfig regions_;
  ModelLabelConfig model_frame_;
};

/// The simplified model the renderer draws.
struct SampleSet {
  std::uint64_t version = 0;
  std::vector<std::uint32_t> indices;  ///< into the dense model, ascending
  Surfels splats;  ///< positions, normals, colours, radii (model frame, neutral expression)
};

/// Incremental spectral re-sampling at its own rate: post() queues weight
/// changes (the newest weight per point wins), process() folds everything
/// queued into the sampler and publishes a new SampleSet.
class ResampleStage {
 public:
  /// Runs the first full pass: sigma_p chosen so that the uniform-weight model
  /// gives `target` samples.
  ResampleStage(const Surfels& model, const SpectralSamplerConfig& config, std::size_t target, std::uint32_t halo_cells,
                const RenderConfig::Radius& radius);
  void post(std::span<const std::uint32_t> indices, std::span<const float> weights);
  /// True if changes are queued.
  bool has_pending() const;
  /// Processes everything queued; false if nothing was. Not reentrant.
  bool process();
  std::shared_ptr<const SampleSet> latest() const;
  std::uint64_t updates() const noexcept { return updates_.load(); }
  float sigma_p_mm() const noexcept { return sigma_p_mm_; }

 private:
  void publish();

  Surfels base_;  ///< positions, normals and colours of the model (its own copy: the weight stage writes the model's weights)
  RenderConfig::Radius radius_;
  float sigma_p_mm_ = 0;
  std::unique_ptr<IncrementalSpectralSampler> sampler_;
  mutable std::mutex mutex_;
  std::unordered_map<std::uint32_t, float> pending_;
  std::shared_ptr<const SampleSet> latest_;
  std::atomic<std::uint64_t> updates_{0};
};

/// The GL thread: owns the context (headless, or a window), the renderer,
/// and draws the newest sample set posed by the fused head pose from the
/// view camera. Jobs run in submission order.
class RenderWorker {
 public:
  struct Options {
    RenderConfig config;
    SplatMethod method = SplatMethod::kSplat;
    bool window = false;
    int window_width = 1280, window_height = 480;
  };
  /// Starts the thread and creates the context on it; throws (on this
  /// thread) what the context or renderer creation threw.
  explicit RenderWorker(const Options& options);
  ~RenderWorker();

  /// Runs `job(renderer)` on the GL thread.
  void submit(std::function<void(RenderWorker&)> job);
  /// On the GL thread only: uploads `set` if it is newer than the uploaded one.
  void ensure_uploaded(const std::shared_ptr<const SampleSet>& set);
  /// On the GL thread only: moves the uploaded samples to `face` under
  /// `weights` (positions and normals of every sample re-uploaded; a few
  /// hundred kB for ≤ 100k splats).
  void apply_expression(const DeformableFaceModel& face, std::span<const float> weights);
  /// On the GL thread only: renders the uploaded set from `camera` posed by
  /// (R, t) model → world; returns the BGR image when `read_back`.
  cv::Mat render(const PinholeCamera& camera, const glm::dmat3& head_R, const glm::dvec3& head_t, bool read_back);
  /// On the GL thread only, with a window: shows `image` (BGR, letterboxed)
  /// or, if empty, the last render; polls events. Returns false when the
  /// window asks to close.
  bool present(const cv::Mat& image, const std::string& title);
  /// On the GL thread only: the window's pixels (BGR), empty without a window.
  cv::Mat window_screenshot() const;
  std::uint64_t uploaded_version() const noexcept { return uploaded_version_; }
  std::size_t uploaded_splats() const noexcept;
  const std::string& gl_renderer() const noexcept { return gl_renderer_; }

 private:
  void loop(std::promise<void>* started);

  Options options_;
  std::unique_ptr<EglContext> context_;
  std::unique_ptr<EglWindow> window_;
  std::unique_ptr<SplatRenderer> renderer_;
  std::unique_ptr<ImageBlitter> blitter_;
  std::shared_ptr<const SampleSet> uploaded_;
  Surfels deformed_;
  std::uint64_t uploaded_version_ = 0;
  std::string gl_renderer_;
  std::mutex mutex_;
  std::condition_variable cv_;
  std::deque<std::function<void(RenderWorker&)>> jobs_;
  bool quit_ = false;
  std::thread thread_;
};

/// Writes the output video: Matroska (MJPEG or FFV1) for a .mkv path, else
/// one PNG per set into the directory.
class VideoSink {
 public:
  VideoSink(std::filesystem::path out, const std::string& codec, double fps);
  void write(const cv::Mat& frame);
  void close();
  std::uint64_t frames() const noexcept { return frames_; }

 private:
  std::filesystem::path out_;
  std::string codec_;
  double fps_;
  bool png_ = false;
  cv::VideoWriter writer_;
  std::uint64_t frames_ = 0;
};

/// The camera image with its tracked landmarks, next to the render.
cv::Mat compose_side_by_side(const cv::Mat& camera_bgr, const ViewLandmarks& landmarks, const cv::Mat& render_bgr);
/// Writes `text` on a dark band along the bottom of `image` (BGR).
void draw_status(cv::Mat& image, const std::string& text);

}  // namespace facestream::stream
