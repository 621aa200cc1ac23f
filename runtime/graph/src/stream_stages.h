// The units the streaming graph is built from (internal to facestream_runtime).
// Each is a plain class with declared inputs and outputs and no knowledge of
// the graph: the set stages implement the interfaces of stream_graph.h,
// StreamGraph wires them into TBB nodes, and streaming_pipeline.cpp builds
// them from the config.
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
#include "facestream/aam/landmarks.h"
#include "facestream/avatar/expression_fitter.h"
#include "facestream/features/feature_regions.h"
#include "facestream/features/model_labels.h"
#include "facestream/geometry/camera.h"
#include "facestream/geometry/surfels.h"
#include "facestream/gpu/egl_context.h"
#include "facestream/gpu/image_blitter.h"
#include "facestream/avatar/deformable_face.h"
#include "facestream/gpu/render_config.h"
#include "facestream/gpu/splat_renderer.h"
#include "facestream/resample/spectral_sampler.h"
#include "facestream/runtime/frame_sync.h"
#include "facestream/runtime/metrics.h"
#include "facestream/runtime/stream_graph.h"
#include "facestream/runtime/sync_stage.h"
#include "facestream/runtime/streaming_pipeline.h"
#include "facestream/track/landmark_fusion.h"
#include "facestream/track/multiview_face_tracker.h"

namespace facestream::stream {

/// Replays a recorded sequence: every camera of it, interleaved by capture
/// time (ReplaySource). A fast replay is paced by the graph (paced()).
/// `stop` (outliving the source) also interrupts a replay that is waiting or catching up.
/// `busy` (optional, thread-safe): true while the graph would drop a new
/// set; realtime replay then skips frames without decoding them.
std::unique_ptr<FrameSource> make_replay_source(const std::filesystem::path& sequence, const PipelineConfig::Source& config,
                                                PipelineMetrics& metrics, const std::atomic<bool>& stop,
                                                std::function<bool()> busy = {});
/// One live V4L2 camera (stages/capture), camera index `camera`.
std::unique_ptr<FrameSource> make_v4l2_source(const std::filesystem::path& capture_config, std::size_t camera,
                                              std::uint64_t frame_limit, PipelineMetrics& metrics);

/// The network cameras of `config` (pipeline.source.network), received from
/// their capture hosts (stages/network): one source for all of them, frames
/// on the local clock, states and drops as for V4L2 cameras plus
/// "network_lost" (frames that never arrived or arrived incomplete) and
/// "network_unsynced" (before a sender's clock and reports were known).
/// Binds the ports here: a port in use throws now.
std::unique_ptr<FrameSource> make_network_source(const network::ReceiveConfig& config, std::uint64_t frame_limit,
                                                 PipelineMetrics& metrics);

/// Face tracking, in one of two ways:
///  * per camera: a 2D AAM tracker per camera (detection only when not
///    tracking), cameras in parallel;
///  * multi-view: one 3D face fitted in every camera at once
///    (MultiViewFaceTracker), which also gives the head pose and weights.
/// Input: the set's camera frames. Output: frame.landmarks, one per camera
/// (with the projected 3D face in the multi-view case) and frame.head.
class TrackingStage final : public SetStage {
 public:
  /// Multi-view: `tracker` fits all cameras. `metrics` (may be null) gets
  /// each camera's CPU time as "track_camera" and the 3D fits' as "track_3d".
  TrackingStage(std::unique_ptr<MultiViewFaceTracker> tracker, PipelineMetrics* metrics = nullptr);
  /// `max_gap_frames`: a camera whose previous tracked frame is more than
  /// this many frames back is re-detected (tracking assumes small motion).
  /// `metrics` (may be null) gets each camera frame's CPU time as "track_camera".
  TrackingStage(std::shared_ptr<const AamModel> model, const IcAamFitter::Config& fit, const FaceDetector::Config& detect,
                const AamTracker::Config& tracker, std::size_t cameras, std::uint64_t max_gap_frames,
                PipelineMetrics* metrics = nullptr);
  void process(Packet& set) override;
  /// MultiViewFaceTracker::warm_up() (the per-camera trackers have none).
  void warm_up();
  /// One result per camera; an absent frame gives an untracked view.
  std::vector<ViewLandmarks> track(const std::vector<std::optional<PipelineCameraFrame>>& frames);
  std::uint64_t detector_runs() const noexcept { return detector_runs_.load(); }
  /// Frames of camera `c` with a tracked face. Thread-safe.
  std::uint64_t tracked(std::size_t c) const { return tracked_[c].load(); }

 private:
  void track_multiview(PipelineFrame& frame);

  std::vector<std::unique_ptr<AamTracker>> trackers_;
  std::unique_ptr<MultiViewFaceTracker> multiview_;
  std::vector<cv::Mat> images_;  // multi-view: this set's images, one per camera
  std::vector<std::optional<std::uint64_t>> last_frame_;  // per camera: frame_index + loop_pass·2^32 of the last frame tracked
  std::vector<std::atomic<std::uint64_t>> tracked_;
  std::uint64_t max_gap_frames_;
  PipelineMetrics* metrics_;
  std::atomic<std::uint64_t> detector_runs_{0};
};

/// The head: landmark fusion (triangulation / PnP) and, for the avatar, the
/// expression weights and pose fitted to the fused landmarks.
/// Input: frame.landmarks. Output: frame.fused, and the pose and weights to
/// draw with (this set's, or the last ones while the face is lost: the
/// model freezes), in the set and in frame.avatar_* / expression_weights.
class HeadStage final : public SetStage {
 public:
  /// `expression`: the per-camera path's avatar fit; null without an avatar
  /// (the pose comes from the fusion alone) or when the multi-view tracker
  /// already fitted the pose and weights (frame.head), which are then drawn
  /// if avatar.enabled.
  /// `cameras`: the calibration, for the one-camera (pixel) fit.
  HeadStage(std::unique_ptr<LandmarkFusion> fusion, std::unique_ptr<ExpressionFitter> expression,
            std::size_t expression_count, const PipelineConfig::Avatar& avatar, std::vector<PinholeCamera> cameras,
            PipelineMetrics& metrics);
  void process(Packet& set) override;

 private:
  std::optional<ExpressionFit> fit_expression(const PipelineFrame& frame);
  void process_tracked_head(Packet& p);
  void publish(Packet& p) const;

  std::unique_ptr<LandmarkFusion> fusion_;
  std::unique_ptr<ExpressionFitter> expression_;
  PipelineConfig::Avatar avatar_;
  std::vector<LandmarkCorrespondence> fitted_;  // imm_to_ibug68 less avatar.ignore_ibug
  std::vector<PinholeCamera> cameras_;
  PipelineMetrics& metrics_;
  std::optional<RigidTransform> last_pose_;
  std::vector<float> last_expression_;
};

class ResampleStage;

/// Per-point feature weights of the head-frame model from fused landmarks.
/// Input: frame.fused (and, for the avatar, the set's pose and weights).
/// Output: frame.changed_points; the points whose weight changed go to the
/// resampler (only those).
///
/// Only the points that can take a feature label are looked at: those
/// whose (deformed) position lies inside the bounds of the set's eye, brow
/// and lip raster pixels, found through a cell index of the fixed model or,
/// for the avatar, by deforming only the mesh triangles that reach those
/// bounds, and the points in a feature at the last set. Every other point
/// weighs skin before and after (kSkin and kNone weigh the same), so the
/// weights and changed points are those of labelling every point
/// (Labelling::kEveryPoint, the reference the tests compare with). Only
/// that reference keeps the labels themselves (model().labels).
class WeightStage final : public SetStage {
 public:
  enum class Labelling {
    kCandidates,  ///< the points inside the feature bounds and those in a feature before (the stage's own)
    kEveryPoint,  ///< every point of the model, deformed whole: the reference
  };
  /// `face` (may be null: a neutral model) deforms the model by the set's
  /// expression before labelling, so regions follow the face as it moves.
  /// `model` needs positions and normals.
  WeightStage(Surfels model, FeatureRegionConfig regions, ModelLabelConfig model_frame, const DeformableFaceModel* face,
              ResampleStage* resample, Labelling labelling = Labelling::kCandidates);
  void process(Packet& set) override;
  /// Relabels the model from 58 model-frame landmarks and returns the
  /// indices whose weight changed, ascending; model().weights then holds
  /// them. With `expression` (the face's weights; needs `face`), labels are
  /// looked up where that expression puts the points.
  std::vector<std::uint32_t> update(std::span<const glm::dvec3> landmarks, std::span<const float> expression = {});
  /// One-time warm start before the sources' clock: labels the model at
  /// `landmarks` (58 IMM, model frame: the face model's own) and has the
  /// resampler fold the change in now, so that the first sets move only the
  /// regions' borders instead of paying the pass that gives every eye, brow
  /// and lip point its weight inside the first second.
  void prime(std::span<const glm::dvec3> landmarks);
  const Surfels& model() const noexcept { return model_; }
  /// How many points the last update() looked up (all of them for kEveryPoint).
  std::size_t visited() const noexcept { return visited_count_; }

 private:
  Surfels model_;
  FeatureRegionConfig regions_;
  ModelLabelConfig model_frame_;
  const DeformableFaceModel* face_;
  ResampleStage* resample_;
  Labelling labelling_;
  FrontalPointIndex index_;                // the neutral model's points that can face the front
  std::vector<std::uint32_t> all_points_;  // 0 … N−1, to deform the whole model (kEveryPoint)
  std::vector<std::uint32_t> featured_;    // every point whose weight is not the skin weight
  std::vector<std::uint32_t> visited_;     // this set's candidates
  std::vector<std::uint8_t> labels_;       // their labels
  std::size_t visited_count_ = 0;
  Surfels deformed_;
  std::vector<glm::dvec3> model_landmarks_;
};

/// The simplified model the renderer draws.
struct SampleSet {
  std::uint64_t version = 0;
  std::vector<std::uint32_t> indices;  ///< into the dense model, ascending
  Surfels splats;  ///< positions, normals, colours, radii (model frame, neutral expression)
  /// positions: surface (the splats are new points on the surface): each
  /// splat's offset from its dense point indices[k] at the neutral
  /// expression, which a deformed frame adds to the deformed dense point.
  /// Empty when the splats are the dense points.
  std::vector<glm::vec3> offsets;
};

/// Incremental spectral re-sampling at its own rate: post() queues weight
/// changes (the newest weight per point wins), process() folds everything
/// queued into the sampler and publishes a new SampleSet. post(), latest()
/// and age_frames() are thread-safe; process() runs on one thread at a time.
class ResampleStage final : public BackgroundStage {
 public:
  /// Runs the first full pass: sigma_p chosen so that the uniform-weight model
  /// gives `target` samples.
  ResampleStage(const Surfels& model, const SpectralSamplerConfig& config, std::size_t target, std::uint32_t halo_cells,
                const RenderConfig::Radius& radius);
  /// Queues the weight changes set `set_index` made.
  void post(std::span<const std::uint32_t> indices, std::span<const float> weights, std::uint64_t set_index);
  bool has_pending() const override;
  bool process() override;
  std::shared_ptr<const SampleSet> latest() const;
  /// How many sets old the newest published samples are at set `set_index`:
  /// 0 when every change posted so far is in them, else `set_index` minus
  /// the oldest set whose changes are not.
  std::uint64_t age_frames(std::uint64_t set_index) const;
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
  std::optional<std::uint64_t> oldest_pending_;  // the oldest set whose changes wait in pending_
  std::optional<std::uint64_t> oldest_in_pass_;                    // the oldest set of the pass running now
  std::shared_ptr<const SampleSet> latest_;
  std::atomic<std::uint64_t> updates_{0};
};

/// The render stage: the GL thread owns the context (headless, or a
/// window) and the renderer, and draws each set: the newest published
/// sample set, deformed by the set's expression (avatar), posed by its head
/// pose, from the view camera. Input: the set's pose and weights. Output:
/// frame.splats, sample_version, render_bgr (when read back), window_bgr.
/// Jobs run in submission order.
class RenderWorker final : public AsyncSetStage {
 public:
  struct Options {
    RenderConfig config;
    SplatMethod method = SplatMethod::kSplat;
    bool window = false;
    int window_width = 1280, window_height = 480;
    PinholeCamera view;              ///< the view camera at the render size
    bool read_back = false;          ///< frame.render_bgr for every set (video, hooks, side-by-side window)
    bool side_by_side = true;        ///< the window shows camera | render (else the render alone)
    std::size_t view_camera = 0;     ///< whose image the side-by-side view shows
    bool window_screenshots = false; ///< frame.window_bgr after every present
    std::atomic<bool>* stop_on_close = nullptr;  ///< set when the window asks to close (the run's stop flag)
  };
  /// Starts the thread and creates the context on it; throws (on this
  /// thread) what the context or renderer creation threw. `samples` and
  /// `face` (null: no avatar) outlive the worker.
  RenderWorker(const Options& options, const ResampleStage& samples, const DeformableFaceModel* face,
               PipelineMetrics& metrics);
  ~RenderWorker() override;

  /// Queues `draw(set)` on the GL thread, then `done`.
  void submit(PacketPtr set, Done done) override;
  /// Runs `job` on the GL thread (tests, screenshots).
  void run_on_gl_thread(std::function<void(RenderWorker&)> job);
  /// Draws the newest sample set once, off screen, and waits: llvmpipe
  /// compiles its shaders and the first upload happens here instead of
  /// during the first frames, which would otherwise be late and dropped.
  /// Rethrows what the draw threw.
  void warm_up();
  /// On the GL thread only: draws one set (see the class comment). A window
  /// that asks to close sets options.stop_on_close.
  void draw(Packet& set);
  std::uint64_t uploaded_version() const noexcept { return uploaded_version_; }
  std::size_t uploaded_splats() const noexcept;
  const std::string& gl_renderer() const noexcept { return gl_renderer_; }

 private:
  void loop(std::promise<void>* started);
  void ensure_uploaded(const std::shared_ptr<const SampleSet>& set);
  void apply_expression(std::span<const float> weights);
  cv::Mat render(const glm::dmat3& head_R, const glm::dvec3& head_t, bool read_back);
  bool present(const cv::Mat& image, const std::string& title);

  Options options_;
  const ResampleStage& samples_;
  const DeformableFaceModel* face_;
  PipelineMetrics& metrics_;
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
  /// Opens the writer for frames of `size` now (else the first write does);
  /// a first frame of another size reopens it at that size.
  void open(cv::Size size);
  void write(const cv::Mat& frame);
  void close();
  std::uint64_t frames() const noexcept { return frames_; }

 private:
  std::filesystem::path out_;
  std::string codec_;
  double fps_;
  bool png_ = false;
  cv::VideoWriter writer_;
  cv::Size size_;  // what writer_ was opened for
  std::uint64_t frames_ = 0;
};

/// The sink: the output video and the embedder's per-set hook, in set
/// order, for every set that made it through. Input: the whole frame.
class SinkStage final : public SetStage {
 public:
  /// `video` may be null; `view_camera` is whose image the side-by-side video shows.
  /// `video_height_px`: the video frames' height (PipelineConfig::video_height_px).
  SinkStage(std::unique_ptr<VideoSink> video, bool side_by_side, std::size_t view_camera, int video_height_px,
            std::function<void(const PipelineFrame&)> on_frame);
  void process(Packet& set) override;
  /// One-time warm-up before the sources' clock: opens the video output
  /// (FFmpeg's encoder set-up, 5-10 ms) for the frames a `camera`-sized
  /// image and a `render`-sized render compose into, instead of at the
  /// first set, whose slot it would hold.
  void warm_up(cv::Size camera, cv::Size render);
  void close();
  std::uint64_t sets_done() const noexcept { return sets_done_.load(); }

 private:
  std::unique_ptr<VideoSink> video_;
  bool side_by_side_;
  std::size_t view_camera_;
  int video_height_px_;
  std::function<void(const PipelineFrame&)> on_frame_;
  std::atomic<std::uint64_t> sets_done_{0};
};

/// The camera image with its tracked landmarks, next to the render.
/// `height_px` > 0 scales both halves to that height (0: the camera image's).
cv::Mat compose_side_by_side(const cv::Mat& camera_bgr, const ViewLandmarks& landmarks, const cv::Mat& render_bgr,
                             int height_px = 0);
/// compose_side_by_side of `frame`'s camera `view_camera`, with `status` written along its bottom.
cv::Mat display_image(const PipelineFrame& frame, std::size_t view_camera, const std::string& status, int height_px = 0);
/// Writes `text` on a dark band along the bottom of `image` (BGR).
void draw_status(cv::Mat& image, const std::string& text);

}  // namespace facestream::stream
