// Recorded multi-camera sequences: the description shared by the writer, the
// reader, the replay source and the virtual capture rig.
//
// A sequence is a directory (replay/FORMAT.md is the full specification):
//   sequence.yaml            cameras (calibration in OpenCV conventions), pixel
//                            formats, frame rates, file names, ground-truth schema
//   <cam>.mkv                Matroska video per camera: FFV1 (lossless) or MJPEG
//                            packets passed through untouched
//   <cam>.timestamps.csv     one line per frame: index, monotonic capture time (ns),
//                            device sequence number, flags; append-only
//   ground_truth.jsonl       optional, one JSON object per frame; append-only
#pragma once

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <glm/mat3x3.hpp>
#include <glm/vec2.hpp>
#include <glm/vec3.hpp>

#include "facestream/core/config.h"
#include "facestream/geometry/camera.h"

namespace facestream {

/// Version written into and required from sequence.yaml (`format_version`).
inline constexpr int kSequenceFormatVersion = 1;

/// File names inside a sequence directory.
inline constexpr std::string_view kSequenceFileName = "sequence.yaml";
inline constexpr std::string_view kGroundTruthFileName = "ground_truth.jsonl";

/// How a camera's frames are stored and delivered.
enum class PixelFormat {
  kBgr24,  ///< 8-bit BGR, delivered as CV_8UC3; stored as FFV1 (bgr0), lossless
  kGray8,  ///< 8-bit grey, delivered as CV_8UC1; stored as FFV1 (gray), lossless
  kMjpeg,  ///< JPEG per frame as the camera sent it, stored untouched; delivered decoded as CV_8UC3 BGR
};

/// "bgr24", "gray8" or "mjpeg" (the names used in sequence.yaml).
std::string_view to_string(PixelFormat format) noexcept;

/// Bits of FrameTimestamp::flags. 0 is the normal case.
enum FrameFlags : std::uint32_t {
  kFrameSequenceGap = 1u << 0,    ///< the device's sequence number jumped: frames were lost before this one
  kFrameDeviceError = 1u << 1,    ///< the device marked the buffer as possibly corrupt (V4L2_BUF_FLAG_ERROR)
  kFrameSynthetic = 1u << 2,      ///< rendered by the virtual rig, not captured by a sensor
  kKnownFrameFlags = kFrameSequenceGap | kFrameDeviceError | kFrameSynthetic,
};

/// Largest capture time a sequence may hold, nanoseconds (2^62, about 146
/// years of CLOCK_MONOTONIC or CLOCK_REALTIME). Capture times lie in
/// [0, kMaxCaptureTimeNs], so differences, loop shifts and clock offsets of
/// them stay far from int64 overflow.
inline constexpr std::int64_t kMaxCaptureTimeNs = std::int64_t{1} << 62;

/// One line of a camera's timestamp file.
struct FrameTimestamp {
  std::uint64_t frame_index = 0;      ///< 0, 1, 2, ... per camera, no gaps
  /// CLOCK_MONOTONIC at exposure (or the driver's buffer time), strictly
  /// increasing, in [0, kMaxCaptureTimeNs].
  std::int64_t capture_time_ns = 0;
  std::uint64_t device_sequence = 0;  ///< the device's own frame counter (V4L2 sequence); may skip
  std::uint32_t flags = 0;            ///< FrameFlags bits
  bool operator==(const FrameTimestamp&) const = default;
};

/// One camera of a sequence.
struct SequenceCamera {
  PinholeCamera camera;                   ///< id, size, K, distortion, R|t (OpenCV conventions)
  PixelFormat pixel_format = PixelFormat::kBgr24;
  double fps = 30.0;                      ///< nominal frame rate, frames per second (> 0)
  std::string video_file;                 ///< relative to the sequence directory, default "<id>.mkv"
  std::string timestamps_file;            ///< relative to the sequence directory, default "<id>.timestamps.csv"
};

/// What ground_truth.jsonl holds, declared once in sequence.yaml.
struct GroundTruthSchema {
  std::string landmark_scheme;            ///< e.g. "multipie68" (iBUG 68 points)
  std::size_t landmark_count = 0;         ///< points per camera per frame
  std::vector<std::string> expressions;   ///< names of the expression weights, in file order (ARKit names)
  std::string head_pose_frame;            ///< what head_pose maps, e.g. "head->world"
};

/// The content of sequence.yaml.
struct SequenceDescription {
  std::vector<SequenceCamera> cameras;    ///< at least one; ids unique
  std::string source;                     ///< free text: "rig configs/rig-2cam.yaml", "capture", ...
  std::optional<GroundTruthSchema> ground_truth;

  /// Index of the camera with `id`, or nullopt.
  std::optional<std::size_t> find_camera(std::string_view id) const;
};

/// Ground truth for one frame (all cameras at once: the rig renders them together).
struct FrameGroundTruth {
  std::uint64_t frame_index = 0;
  /// Head pose: head (model) coordinates → world, x_w = R·x_h + t, metres.
  glm::dmat3 head_R{1.0};
  glm::dvec3 head_t{0.0};
  /// Expression weights in GroundTruthSchema::expressions order, each in [0, 1].
  std::vector<float> expression_weights;
  /// 3D landmarks in world coordinates, metres (landmark_count of them).
  std::vector<glm::dvec3> landmarks_world;
  /// Per camera (SequenceDescription::cameras order): projected 2D landmarks
  /// in pixels (OpenCV convention, distortion applied) and visibility
  /// (1 = the landmark's surface is the one seen at that pixel, 0 = occluded
  /// or outside the image).
  std::vector<std::vector<glm::dvec2>> landmarks_px;
  std::vector<std::vector<std::uint8_t>> landmarks_visible;
};

/// Summary of one camera's timestamps, for inspection and reports.
struct TimestampStats {
  std::uint64_t frames = 0;
  double duration_s = 0;        ///< last − first capture time, seconds
  double mean_fps = 0;          ///< (frames − 1) / duration_s
  double period_mean_ms = 0;    ///< mean, min, max and standard deviation of the
  double period_min_ms = 0;     ///< intervals between consecutive capture times,
  double period_max_ms = 0;     ///< milliseconds (0 with fewer than two frames)
  double period_stddev_ms = 0;
  std::uint64_t sequence_gaps = 0;   ///< frames whose device sequence skipped (lost frames before them)
  std::uint64_t frames_lost = 0;     ///< sum of the skips
  /// Frames whose device sequence went backwards: the device was reopened
  /// (a reconnect restarts V4L2's count), so how many frames the outage cost
  /// is not in the sequence numbers; the capture times show its length.
  std::uint64_t stream_restarts = 0;
  std::uint64_t device_errors = 0;   ///< frames flagged kFrameDeviceError
};

/// Computes TimestampStats over `timestamps` (in frame order; may be empty).
TimestampStats summarize_timestamps(const std::vector<FrameTimestamp>& timestamps);

/// Serialises a camera as the YAML mapping PinholeCamera::from_config reads
/// (id, width, height, K, distortion, R, t), each key on its own line
/// prefixed by `indent`; numbers with 17 significant digits so a round trip
/// is exact. Returns the text, ending with a newline.
std::string camera_to_yaml(const PinholeCamera& camera, std::string_view indent);

/// Serialises the whole description as sequence.yaml text.
std::string sequence_to_yaml(const SequenceDescription& description);

/// Reads sequence.yaml text (`source_name` names it in messages). Checks
/// format_version, camera ids (unique, non-empty, file-name safe), pixel
/// formats, fps > 0, and rejects unknown keys. Throws Error(kConfig) naming
/// file, line and key.
SequenceDescription parse_sequence_yaml(const ConfigNode& root);

/// Loads `directory/sequence.yaml`, or `directory` itself if it is a file (a
/// calibration file written by `facestream calibrate`, which has the same
/// format). Throws Error(kIo) naming the path if it is missing,
/// Error(kConfig) as parse_sequence_yaml.
SequenceDescription load_sequence_description(const std::filesystem::path& directory);

}  // namespace facestream
