// Live board views: feeds a RigCalibrator (rig_calibration.h) from running
// V4L2 cameras, taking a synchronised view every grab_interval_s when every
// camera sees the whole board — what `facestream calibrate` does with
// `calibrate.source.kind: v4l2`.
//
// One thread per camera grabs continuously and keeps only its latest frame
// (so no driver buffer waits on detection); the calling thread, once the
// interval has passed, takes the latest frame of every camera, requires their
// capture times to lie within sync_tolerance_ms of each other (free-running
// webcams differ by up to a frame period, so hold the board still and allow
// about half a period, 17 ms at 30 fps), decodes them, and adds the view if
// the board is found in all of them; otherwise it tries again 100 ms later.
//
// YAML (the `calibrate.source:` mapping of configs/calibrate.yaml, kind v4l2):
//   grab_interval_s: 2       seconds between accepted views (move the board meanwhile)
//   views: 20                stop after this many views
//   timeout_s: 600           or after this long
#pragma once

#include <atomic>
#include <cstddef>
#include <vector>

#include "facestream/capture/rig_calibration.h"
#include "facestream/capture/v4l2_camera.h"
#include "facestream/core/config.h"
#include "facestream/core/progress.h"

namespace facestream::capture {

struct LiveViewsConfig {
  double grab_interval_s = 2.0;     ///< calibrate.source.grab_interval_s: seconds between views, [0, 3600]
  std::size_t views = 20;           ///< calibrate.source.views: views to collect, [1, 10000]
  double timeout_s = 600.0;         ///< calibrate.source.timeout_s: give up collecting after this long, seconds, > 0
  double sync_tolerance_ms = 20.0;  ///< calibrate.source.sync_tolerance_ms: largest capture-time spread in a view, ms, > 0
  /// Reads the keys above from `node`; errors name file, line, key.
  static LiveViewsConfig from_config(const ConfigNode& node);
};

/// What add_live_views did.
struct LiveViewsReport {
  std::size_t views = 0;            ///< views added to the calibrator
  std::size_t attempts = 0;         ///< synchronised frame sets examined
  std::size_t not_synchronised = 0; ///< sets whose capture times spread beyond sync_tolerance_ms
  std::size_t board_missing = 0;    ///< sets where some camera did not see the board
  std::size_t decode_failures = 0;  ///< sets with a frame that did not decode (a torn MJPEG frame)
  bool timed_out = false;           ///< stopped by timeout_s before `views` views
  bool interrupted = false;         ///< stopped by `stop`
};

/// Starts `cameras` (their order = the calibrator's camera order), collects
/// views as the file comment says until `config.views` were added, timeout_s
/// passed or `stop` became true, then stops the cameras. `detector` decides
/// "the board is seen" (its board must be the calibrator's). Returns the
/// report. Throws Error(kDevice) naming the camera if one cannot be started;
/// faults while streaming are recovered by V4l2Camera (a camera in Retrying
/// simply delivers no frames for a while).
LiveViewsReport add_live_views(std::vector<V4l2Camera>& cameras, const LiveViewsConfig& config,
                               const BoardDetector& detector, RigCalibrator& calibrator, const std::atomic<bool>& stop,
                               const ProgressFn& progress = {});

}  // namespace facestream::capture
