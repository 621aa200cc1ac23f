// LiveRecorder: records live V4L2 cameras into the sequence format
// (replay/FORMAT.md), what `facestream record CONFIG --out DIR` runs.
//
// What it does
//   open(): starts every camera of the capture config (V4l2Camera), so the
//   granted modes are known (and logged by the caller) before anything is
//   written. record(): writes sequence.yaml from the granted sizes and the
//   calibration, then runs one thread per camera that grabs frames and hands
//   each delivered one to a SequenceRecorder (bounded queue, one encoder
//   thread): YUYV converted to BGR and stored as lossless FFV1 (bgr24), MJPEG
//   passed through untouched (mjpeg), with the driver's capture time, its
//   sequence number and the FrameFlags below. It stops on the stop flag
//   (SIGINT/SIGTERM in the CLI), after `duration_s`, or when every camera
//   has delivered `frames` frames, and closes the files properly.
//
// Faults (the rules, implemented by V4l2Camera and recorded here)
//   - a buffer with V4L2_BUF_FLAG_ERROR is dropped and counted by the camera;
//     its number is then missing from the recorded device sequence, and the
//     next frame recorded carries kFrameSequenceGap | kFrameDeviceError;
//   - frames the driver dropped (a jump in v4l2_buffer.sequence), short
//     buffers, and frames the recorder had to drop (queue full, a corrupt
//     JPEG, a frame whose size changed at a reopen): the next frame recorded
//     carries kFrameSequenceGap;
//   - ENODEV, EIO, POLLERR or a stall close the device; the camera goes
//     Retrying and reopens with back-off; recording resumes into the same
//     file, the first frame after the outage carries kFrameSequenceGap and
//     the driver's count starts again at 0 (device_sequence is the driver's
//     own number; capture times stay strictly increasing);
//   - each camera has its own thread and queue, so the others keep recording;
//   - a camera that cannot be opened at all is an Error(kDevice) naming the
//     camera and its device before anything is recorded, unless
//     record.camera_open_failure is `skip` (then it is left out of the
//     sequence and reported; at least one camera must open).
//   Whatever happens, what was written stays readable: the writer flushes
//   every flush_interval_ms and a failed write or a camera error never
//   deletes anything.
//
// Calibration in sequence.yaml
//   From record.calibration (a sequence.yaml-style file, or a directory
//   holding one, with a camera of the same id and size per camera), else
//   nominal intrinsics (pinhole, vertical field of view nominal_fov_y_deg,
//   principal point at the image centre, no distortion, every camera at the
//   world origin) with "uncalibrated" in the sequence's `source` (the format
//   has no calibration-quality key; replay/FORMAT.md says so).
//
// YAML (the `record:` block of the config; configs/record.yaml):
//   record:
//     flush_interval_ms: 500        # crash guarantee: all but this + 1 frame survive
//     encoder_threads: 1            # FFV1 encoder threads
//     queue_frames: 8               # frames per camera waiting for the encoder
//     camera_open_failure: fail     # fail | skip
//     calibration: ""               # sequence.yaml-style file; "" = nominal
//     nominal_fov_y_deg: 55         # for uncalibrated cameras
//
// Threads: record() starts one thread per camera plus the encoder thread and
// joins them before it returns; the class itself is used from one thread.
#pragma once

#include <atomic>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "facestream/capture/v4l2_camera.h"
#include "facestream/core/config.h"
#include "facestream/replay/sequence.h"
#include "facestream/replay/sequence_recorder.h"

namespace facestream::capture {

/// The `record:` block. Every field is a key with the same name.
struct RecordConfig {
  int flush_interval_ms = 500;      ///< SequenceWriter flush cadence, ms, [0, 60000]; 0 = every frame
  int encoder_threads = 1;          ///< FFV1 encoder threads, [1, 16]
  std::size_t queue_frames = 8;     ///< per camera, [1, 1024]
  /// What a camera that cannot be opened at the start does: kFail stops
  /// before recording; kSkip leaves it out of the sequence.
  enum class CameraOpenFailure { kFail, kSkip } camera_open_failure = CameraOpenFailure::kFail;
  std::filesystem::path calibration;  ///< "" = nominal intrinsics; relative paths are relative to the project root
  double nominal_fov_y_deg = 55.0;    ///< uncalibrated cameras' vertical field of view, degrees, (1, 179)
};

/// Reads the `record:` block (absent keys keep RecordConfig's defaults).
/// Throws Error(kConfig) naming file, line and key for a wrong type or range.
RecordConfig read_record_config(const ConfigNode& record);

/// The sequence description of a recording: one camera per granted mode, in
/// that order, pixel format bgr24 for YUYV and mjpeg for MJPEG, fps from the
/// granted interval (else the requested rate), and the calibration as the
/// file comment says (`calibration`: the parsed calibration file, or
/// nullopt for nominal intrinsics). `source` goes into sequence.yaml, with
/// "; uncalibrated: ..." appended for nominal intrinsics.
/// Throws Error(kConfig) naming `calibration_name` if a camera is missing
/// from the calibration or its size differs from the granted one.
SequenceDescription recording_description(const std::vector<V4l2Camera::Config>& cameras,
                                          const std::vector<GrantedFormat>& granted,
                                          const std::optional<SequenceDescription>& calibration,
                                          const std::string& calibration_name, double nominal_fov_y_deg,
                                          const std::string& source);

/// A state change a camera went through while recording.
struct CameraStateChange {
  std::int64_t time_ns = 0;  ///< CLOCK_MONOTONIC
  CaptureState from = CaptureState::kStopped;
  CaptureState to = CaptureState::kStopped;
  std::string reason;        ///< the camera's last_error when it left Running ("" otherwise)
};

/// One camera's part of a recording.
struct CameraRecording {
  std::string id;
  std::string device;                    ///< as configured
  std::optional<GrantedFormat> granted;  ///< at the first open; nullopt if it never opened
  std::string open_error;                ///< why it never opened ("" if it did)
  std::optional<std::size_t> sequence_camera;  ///< its index in sequence.yaml (nullopt: left out)
  CaptureStats capture;                  ///< the camera's counters at the end
  RecorderCameraStats recorder;          ///< what the recorder did with the frames
  std::uint64_t frames_delivered = 0;    ///< frames grab() returned while recording
  std::uint64_t dropped_format_changed = 0;  ///< delivered after a reopen in another size/format: not recordable
  std::vector<CameraStateChange> state_changes;
  std::uint64_t outages = 0;             ///< Running -> Retrying -> first frame again, completed
  double longest_outage_ms = 0;          ///< last frame before a fault to the first after the reconnect
  double total_outage_ms = 0;
};

struct RecordingSummary {
  std::filesystem::path directory;
  std::vector<CameraRecording> cameras;  ///< capture config order
  double seconds = 0;                    ///< wall time from the first write to the close
  bool stopped_by_flag = false;          ///< ended by Options::stop (not by duration or frames)
};

class LiveRecorder {
 public:
  struct Options {
    double duration_s = 0;       ///< stop after this long, seconds; 0 = no limit
    std::uint64_t frames = 0;    ///< stop a camera after this many delivered frames; 0 = no limit
    const std::atomic<bool>* stop = nullptr;  ///< set (e.g. by a signal handler) to stop; may be null
    std::string source = "facestream record";  ///< sequence.yaml `source` text
    /// Called from the camera threads when a camera changes state (must be
    /// thread-safe; may be empty).
    std::function<void(const std::string& camera_id, const CameraStateChange&)> on_state_change;
  };

  /// Checks the configs (std::invalid_argument on a violated range); opens nothing.
  LiveRecorder(std::vector<V4l2Camera::Config> cameras, RecordConfig config);
  ~LiveRecorder();
  LiveRecorder(const LiveRecorder&) = delete;
  LiveRecorder& operator=(const LiveRecorder&) = delete;

  /// Starts every camera and loads the calibration.
  /// Returns one entry per camera (granted mode, or open_error with skip).
  /// Throws Error(kDevice) naming every camera and device that failed
  /// (camera_open_failure fail, or no camera opened at all), having stopped
  /// the ones that did open; Error(kConfig)/kIo for a bad calibration file.
  const std::vector<CameraRecording>& open();

  /// Records into `directory` (must not exist, or be empty) until a stop
  /// condition of `options`, then stops the cameras; open() must have
  /// succeeded, and it may be called once. Returns the
  /// per-camera figures. Throws Error(kIo) naming the file if writing failed
  /// (everything written before the failure stays readable).
  RecordingSummary record(const std::filesystem::path& directory, const Options& options);

  struct Impl;

 private:
  std::unique_ptr<Impl> impl_;
};

}  // namespace facestream::capture
