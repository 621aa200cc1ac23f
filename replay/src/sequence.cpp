#include "facestream/replay/sequence.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <limits>
#include <set>

#include <fmt/format.h>

#include "facestream/core/error.h"

namespace facestream {

std::string_view to_string(PixelFormat format) noexcept {
  switch (format) {
    case PixelFormat::kBgr24: return "bgr24";
    case PixelFormat::kGray8: return "gray8";
    case PixelFormat::kMjpeg: return "mjpeg";
  }
  return "?";
}

std::optional<std::size_t> SequenceDescription::find_camera(std::string_view id) const {
  for (std::size_t i = 0; i < cameras.size(); ++i)
    if (cameras[i].camera.id == id) return i;
  return std::nullopt;
}

namespace {

// Camera ids become file names ("<id>.mkv"), so they are restricted to a
// portable, unquoted set.
bool is_file_name_safe(std::string_view id) {
  if (id.empty() || id.size() > 64 || id.front() == '.' || id.front() == '-') return false;
  for (const char c : id)
    if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '-' || c == '.')) return false;
  return true;
}

// YAML double-quoted scalar.
std::string yaml_quoted(std::string_view text) {
  std::string out = "\"";
  for (const char c : text) {
    if (c == '"' || c == '\\') out += '\\';
    if (c == '\n') {
      out += "\\n";
      continue;
    }
    out += c;
  }
  return out + "\"";
}

// fmt's "{}" prints the shortest text that parses back to the same double.
std::string number_list(std::initializer_list<double> values) {
  std::string out = "[";
  for (const double v : values) out += fmt::format("{}{}", out.size() > 1 ? ", " : "", v);
  return out + "]";
}

}  // namespace

std::string camera_to_yaml(const PinholeCamera& camera, std::string_view indent) {
  const auto& d = camera.distortion;
  const auto& R = camera.R;  // glm is column-major: R[column][row]
  std::string out;
  out += fmt::format("{}id: {}\n", indent, yaml_quoted(camera.id));
  out += fmt::format("{}width: {}\n", indent, camera.width);
  out += fmt::format("{}height: {}\n", indent, camera.height);
  out += fmt::format("{}K: {}\n", indent,
                     number_list({camera.fx, 0.0, camera.cx, 0.0, camera.fy, camera.cy, 0.0, 0.0, 1.0}));
  out += fmt::format("{}distortion: {}\n", indent, number_list({d[0], d[1], d[2], d[3], d[4]}));
  out += fmt::format("{}R: {}\n", indent,
                     number_list({R[0][0], R[1][0], R[2][0], R[0][1], R[1][1], R[2][1], R[0][2], R[1][2], R[2][2]}));
  out += fmt::format("{}t: {}\n", indent, number_list({camera.t.x, camera.t.y, camera.t.z}));
  return out;
}

std::string sequence_to_yaml(const SequenceDescription& description) {
  std::string out =
      "# facestream recorded sequence; the format is specified in replay/FORMAT.md.\n"
      "# Calibration in OpenCV conventions: x_cam = R * x_world + t (metres), pixel = K * x_cam / z.\n";
  out += fmt::format("format_version: {}\n", kSequenceFormatVersion);
  out += fmt::format("source: {}\n", yaml_quoted(description.source));
  out += "cameras:\n";
  for (const SequenceCamera& cam : description.cameras) {
    std::string mapping = camera_to_yaml(cam.camera, "    ");
    mapping.replace(0, 4, "  - ");
    out += mapping;
    out += fmt::format("    pixel_format: {}\n", to_string(cam.pixel_format));
    out += fmt::format("    fps: {}\n", cam.fps);
    out += fmt::format("    video: {}\n", yaml_quoted(cam.video_file));
    out += fmt::format("    timestamps: {}\n", yaml_quoted(cam.timestamps_file));
  }
  if (description.ground_truth) {
    const GroundTruthSchema& gt = *description.ground_truth;
    out += "ground_truth:\n";
    out += fmt::format("  file: {}\n", yaml_quoted(kGroundTruthFileName));
    out += fmt::format("  landmark_scheme: {}\n", yaml_quoted(gt.landmark_scheme));
    out += fmt::format("  landmark_count: {}\n", gt.landmark_count);
    out += fmt::format("  head_pose: {}\n", yaml_quoted(gt.head_pose_frame));
    out += "  expressions: [";
    for (std::size_t i = 0; i < gt.expressions.size(); ++i)
      out += fmt::format("{}{}", i ? ", " : "", yaml_quoted(gt.expressions[i]));
    out += "]\n";
  }
  return out;
}

SequenceDescription parse_sequence_yaml(const ConfigNode& root) {
  int version = 0;
  root.require("format_version", version);
  if (version != kSequenceFormatVersion)
    root.fail("format_version",
              fmt::format("this facestream reads version {}, the file is version {}", kSequenceFormatVersion, version));
  SequenceDescription description;
  root.read("source", description.source);
  std::set<std::string, std::less<>> ids;
  for (const ConfigNode& node : root.children("cameras")) {
    SequenceCamera cam;
    cam.camera = PinholeCamera::from_config(node);
    if (!node.has("id")) node.fail("id", "every camera of a sequence needs an id");
    if (!is_file_name_safe(cam.camera.id))
      node.fail("id", fmt::format("'{}' is not a usable id (letters, digits, '_', '-', '.'; at most 64)",
                                  cam.camera.id));
    if (!ids.insert(cam.camera.id).second) node.fail("id", fmt::format("duplicate camera id '{}'", cam.camera.id));
    node.read_enum("pixel_format", cam.pixel_format,
                   {{"bgr24", PixelFormat::kBgr24}, {"gray8", PixelFormat::kGray8}, {"mjpeg", PixelFormat::kMjpeg}});
    if (!node.has("pixel_format")) node.fail("pixel_format", "required (bgr24, gray8 or mjpeg)");
    node.require("fps", cam.fps);
    if (!(cam.fps > 0 && cam.fps < 10000)) node.fail("fps", fmt::format("must be in (0, 10000), got {}", cam.fps));
    cam.video_file = cam.camera.id + ".mkv";
    cam.timestamps_file = cam.camera.id + ".timestamps.csv";
    node.read("video", cam.video_file);
    node.read("timestamps", cam.timestamps_file);
    for (const auto& [key, file] : {std::pair{"video", &cam.video_file}, std::pair{"timestamps", &cam.timestamps_file}})
      if (file->empty() || file->find('/') != std::string::npos || *file == "." || *file == "..")
        node.fail(key, fmt::format("'{}' must be a plain file name inside the sequence directory", *file));
    description.cameras.push_back(std::move(cam));
  }
  if (description.cameras.empty()) root.fail("cameras", "a sequence needs at least one camera");
  if (const auto gt_node = root.optional_child("ground_truth")) {
    GroundTruthSchema gt;
    std::string file;
    gt_node->require("file", file);
    if (file != kGroundTruthFileName)
      gt_node->fail("file", fmt::format("must be '{}' in format version {}", kGroundTruthFileName,
                                        kSequenceFormatVersion));
    gt_node->require("landmark_scheme", gt.landmark_scheme);
    int count = 0;
    gt_node->require("landmark_count", count);
    if (count < 0 || count > 100000) gt_node->fail("landmark_count", fmt::format("must be in [0, 100000], got {}", count));
    gt.landmark_count = static_cast<std::size_t>(count);
    gt_node->read("head_pose", gt.head_pose_frame);
    gt_node->read("expressions", gt.expressions);
    description.ground_truth = std::move(gt);
  }
  root.reject_unknown_keys();
  return description;
}

namespace {

// b − a for b > a (capture times strictly increase), in nanoseconds. The
// int64 difference overflows for times far apart (the reader accepts any
// int64; "-9e18, 9e18" was found by fuzz_sequence); the unsigned one is exact.
double elapsed_ns(std::int64_t a, std::int64_t b) {
  return static_cast<double>(static_cast<std::uint64_t>(b) - static_cast<std::uint64_t>(a));
}

}  // namespace

TimestampStats summarize_timestamps(const std::vector<FrameTimestamp>& timestamps) {
  TimestampStats stats;
  stats.frames = timestamps.size();
  if (timestamps.size() < 2) return stats;
  stats.duration_s = elapsed_ns(timestamps.front().capture_time_ns, timestamps.back().capture_time_ns) * 1e-9;
  stats.mean_fps = stats.duration_s > 0 ? static_cast<double>(timestamps.size() - 1) / stats.duration_s : 0;
  double sum = 0, sum_sq = 0;
  stats.period_min_ms = std::numeric_limits<double>::infinity();
  for (std::size_t i = 1; i < timestamps.size(); ++i) {
    const double period_ms = elapsed_ns(timestamps[i - 1].capture_time_ns, timestamps[i].capture_time_ns) * 1e-6;
    sum += period_ms;
    sum_sq += period_ms * period_ms;
    stats.period_min_ms = std::min(stats.period_min_ms, period_ms);
    stats.period_max_ms = std::max(stats.period_max_ms, period_ms);
    const std::uint64_t expected = timestamps[i - 1].device_sequence + 1;
    if (timestamps[i].device_sequence > expected) {
      ++stats.sequence_gaps;
      stats.frames_lost += timestamps[i].device_sequence - expected;
    } else if (timestamps[i].device_sequence < expected) {
      ++stats.stream_restarts;
    }
  }
  for (const FrameTimestamp& t : timestamps)
    if (t.flags & kFrameDeviceError) ++stats.device_errors;
  const auto n = static_cast<double>(timestamps.size() - 1);
  stats.period_mean_ms = sum / n;
  stats.period_stddev_ms = std::sqrt(std::max(0.0, sum_sq / n - stats.period_mean_ms * stats.period_mean_ms));
  return stats;
}

SequenceDescription load_sequence_description(const std::filesystem::path& directory) {
  std::error_code ec;
  // A calibration file (`facestream calibrate --out FILE.yaml`) is a
  // sequence.yaml of its own, read the same way.
  const bool is_file = std::filesystem::is_regular_file(directory, ec);
  const std::filesystem::path file = is_file ? directory : directory / kSequenceFileName;
  if (!std::filesystem::is_regular_file(file, ec))
    fail(ErrorCode::kIo, "'{}' is missing: not a recorded sequence directory", file.string());
  return parse_sequence_yaml(ConfigNode::load_file(file));
}

}  // namespace facestream
