// Calibrating a rig from a recorded sequence of board views, and writing the
// result in the sequence calibration format (replay/FORMAT.md): the glue
// between SequenceReader and RigCalibrator (capture/rig_calibration.h) that
// `facestream calibrate` runs.
//
// Synchronised views: every frame_step-th frame of camera 0, each matched to
// the frame of every other camera nearest in capture time, within
// sync_tolerance_ms (a camera without such a frame is missing from that view;
// rig recordings share capture times exactly, live ones differ by the
// cameras' phase).
//
// YAML: the `calibrate.source:` mapping of configs/calibrate.yaml:
//   sequence: DIR            the recording (--sequence replaces it; read by the CLI)
//   frame_step: 1            use every Nth frame of camera 0, ≥ 1
//   sync_tolerance_ms: 20    nearest-in-time match limit, milliseconds, > 0
#pragma once

#include <cstddef>
#include <filesystem>
#include <string>

#include "facestream/capture/live_board_views.h"
#include "facestream/capture/rig_calibration.h"
#include "facestream/core/config.h"
#include "facestream/core/progress.h"
#include "facestream/replay/sequence.h"
#include "facestream/replay/sequence_reader.h"

namespace facestream {

struct SequenceViewsConfig {
  std::size_t frame_step = 1;      ///< calibrate.source.frame_step: every Nth frame of camera 0, [1, 100000]
  double sync_tolerance_ms = 20.0; ///< calibrate.source.sync_tolerance_ms: largest capture-time difference in a view, (0, 10000]
  /// Reads frame_step and sync_tolerance_ms from `node` (the caller reads
  /// `sequence`); errors name file, line, key.
  static SequenceViewsConfig from_config(const ConfigNode& node);
};

/// configs/calibrate.yaml as a whole.
struct CalibrateSettings {
  /// calibrate.source.kind: sequence (a recording) | v4l2 (live cameras, capture/live_board_views.h).
  enum class Source { kSequence, kV4l2 } source = Source::kSequence;
  std::filesystem::path sequence;  ///< calibrate.source.sequence: the recording (relative paths as written)
  SequenceViewsConfig views;       ///< calibrate.source: frame_step, sync_tolerance_ms (sequence)
  std::filesystem::path capture_config = "configs/capture.yaml";  ///< calibrate.source.capture_config (v4l2): its `capture:` cameras
  capture::LiveViewsConfig live;   ///< calibrate.source: grab_interval_s, views, timeout_s, sync_tolerance_ms (v4l2)
  CalibrationBoard board;          ///< calibrate.board
  RigCalibrator::Config solver;    ///< calibrate (min_views, max_views, max_view_rms_px, flags, detection)
  /// Loads `file`'s `calibrate:` section and rejects unknown keys; errors name file, line, key.
  static CalibrateSettings load(const std::filesystem::path& file);
};

/// Decodes the synchronised views of `reader` (see the file comment) and
/// feeds each to `calibrator` (whose camera ids must be the sequence's, in
/// order), labelled "frame N" by camera 0's frame index. Frames between views
/// are skipped undecoded. Returns the number of views added. Throws
/// std::invalid_argument if the camera ids differ, Error(kFormat) from a
/// frame that does not decode (naming file and frame), Error from add_view.
std::size_t add_sequence_views(const SequenceReader& reader, const SequenceViewsConfig& config, RigCalibrator& calibrator,
                               const ProgressFn& progress = {});

/// The calibration as sequence.yaml text: format_version, `source_label`,
/// one camera entry per calibrated camera (pixel_format and fps taken from
/// the camera of the same id in `recorded`, else bgr24 at 30), preceded by
/// comment lines giving the board, the RMS reprojection error overall and
/// per camera, and the views used. Readable by parse_sequence_yaml /
/// load_sequence_description, so `pipeline.source.calibration` can name it.
std::string calibration_to_yaml(const RigCalibration& rig, const SequenceDescription& recorded, const std::string& board,
                                const std::string& source_label);

}  // namespace facestream
