// StreamingPipeline: the live loop, from cameras (or a recorded sequence
// replayed in their place) to the EGL splat renderer. It reads the config,
// builds the stages (runtime/graph/src/stream_stages.h: sync, tracking, the
// head (fusion + avatar fit), feature weights, re-sampling, rendering, the
// sink) and runs them in a StreamGraph (facestream/runtime/stream_graph.h),
// which documents the graph's semantics: backpressure, drops by reason,
// order, errors and shutdown.
#pragma once

#include <atomic>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <nlohmann/json_fwd.hpp>
#include <opencv2/core/mat.hpp>

#include "facestream/aam/landmarks.h"
#include "facestream/core/data_root.h"
#include "facestream/core/progress.h"
#include "facestream/runtime/metrics.h"
#include "facestream/runtime/pipeline_config.h"
#include "facestream/track/landmark_fusion.h"

namespace facestream {

/// One camera's frame inside a synchronised set.
struct PipelineCameraFrame {
  std::size_t camera = 0;
  std::uint64_t frame_index = 0;     ///< index in the recording (live: the camera's frame counter)
  std::uint64_t loop_pass = 0;
  std::int64_t capture_ns = 0;       ///< the source's capture time (recording clock for replay)
  std::int64_t arrival_ns = 0;       ///< pipeline clock: when a live camera would have delivered it
  cv::Mat image;                     ///< BGR
};

/// What the sink sees for every set that made it through the graph.
/// The head as the multi-view 3D tracker (pipeline.tracking.method:
/// multiview) sees it in one set.
struct TrackedHead {
  bool valid = false;         ///< a pose: fitted, or carried by the prediction (coasting)
  bool fitted = false;        ///< fitted to this set's images
  glm::dmat3 R{1.0};          ///< model → world
  glm::dvec3 t{0.0};
  std::vector<float> weights; ///< the face model's expression weights
  std::size_t views_used = 0; ///< cameras in the fit
};

struct PipelineFrame {
  std::uint64_t set_index = 0;                       ///< order of the set out of the sync, 0, 1, ...
  std::vector<std::optional<PipelineCameraFrame>> cameras;
  std::vector<ViewLandmarks> landmarks;              ///< per camera (tracked or not)
  TrackedHead head;                                  ///< the multi-view tracker's head (invalid with the per-camera tracker)
  FusedLandmarks fused;
  /// Avatar mode: the fitted expression weights (in the face model's
  /// expression order) and head pose drawn for this set; `expression_fitted`
  /// is false when the face was lost and the avatar froze at the last fit.
  std::vector<float> expression_weights;
  bool expression_fitted = false;
  glm::dmat3 avatar_R{1.0};
  glm::dvec3 avatar_t{0.0};
  std::size_t changed_points = 0;                    ///< points whose weight this set changed
  std::uint64_t sample_version = 0;                  ///< the sample set the render drew (0: none yet)
  std::size_t splats = 0;                            ///< splats drawn
  cv::Mat render_bgr;                                ///< the render (when video/hooks ask for it)
  cv::Mat window_bgr;                                ///< the window's pixels (PipelineHooks::want_window_screenshots)
  std::int64_t end_to_end_ns = 0;                    ///< arrival → render complete (GL fence)
};

/// Test and embedding hooks; every member optional. Called from graph threads.
struct PipelineHooks {
  /// Called before `stage` ("track", "head", "weights", "render", "sink") runs on a
  /// set; throwing from it makes that stage fail on that set.
  std::function<void(std::string_view stage, std::uint64_t set_index)> before_stage;
  /// Called by the sink for every completed set, in set order.
  std::function<void(const PipelineFrame&)> on_frame;
  /// Called by the sync for every camera frame before it enters the graph;
  /// may alter the image (tests blank frames to take the face away).
  std::function<void(PipelineCameraFrame&)> on_camera_frame;
  /// Read the render back for on_frame even without a video output.
  bool want_render_images = false;
  /// With a window: read the window's pixels back after every present
  /// (PipelineFrame::window_bgr), as the X server shows them.
  bool want_window_screenshots = false;
};

/// Command-line choices on top of the config.
struct PipelineRunOptions {
  std::optional<bool> realtime;          ///< --realtime / --fast
  std::optional<bool> loop;              ///< --loop
  std::optional<std::uint64_t> frames;   ///< --frames N
  bool window = false;                   ///< --window: show the render (needs a display)
  std::filesystem::path video_out;       ///< --out FILE.mkv (Matroska) or DIR/ (PNG per set); empty: none
};

/// What a run did.
struct PipelineSummary {
  std::uint64_t sets_in = 0;             ///< sets out of the sync
  std::uint64_t sets_done = 0;           ///< sets through the sink
  std::vector<std::uint64_t> frames_per_camera;   ///< frames the sources delivered
  std::vector<std::uint64_t> tracked_per_camera;  ///< frames with a tracked face
  std::uint64_t resample_updates = 0;
  std::uint64_t stage_errors = 0;
  double seconds = 0.0;
  double peak_rss_mib = 0.0;
  std::string face_model;
  std::string gl_renderer;
};

class StreamingPipeline {
 public:
  /// Loads the AAM model, the face model, opens the sources and starts the
  /// render thread (GL context). Throws Error naming what is missing (a
  /// sequence, a model, a camera, a GL context).
  StreamingPipeline(const PipelineConfig& config, const PipelineRunOptions& options, const DataRoot& data,
                    PipelineHooks hooks = {}, const ProgressFn& progress = {});
  ~StreamingPipeline();
  StreamingPipeline(const StreamingPipeline&) = delete;
  StreamingPipeline& operator=(const StreamingPipeline&) = delete;

  /// Runs until every source ended, or `stop` (may be null; polled, so a
  /// signal handler may set it) or request_stop() asks to stop. Returns the
  /// summary; metrics() holds the figures. Call once.
  PipelineSummary run(const std::atomic<bool>* stop = nullptr);
  /// Thread-safe.
  void request_stop() noexcept;

  const PipelineMetrics& metrics() const noexcept;
  std::size_t camera_count() const noexcept;
  /// The face model's expression names (ICT/ARKit order, as the rig's ground truth).
  const std::vector<std::string>& expression_names() const noexcept;
  /// {"summary": {...}, "config": {...}} + metrics().to_json() fields at the top level.
  nlohmann::json report() const;

  struct Impl;

 private:
  std::unique_ptr<Impl> impl_;
};

/// Peak resident set size of this process, MiB (VmHWM), and the current one (VmRSS).
double peak_rss_mib();
double current_rss_mib();

}  // namespace facestream
