// Board views from a recorded sequence, and the calibration file
// (sequence_calibration.h).
#include "facestream/replay/sequence_calibration.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <vector>

#include <fmt/format.h>

#include "facestream/core/error.h"

namespace facestream {

SequenceViewsConfig SequenceViewsConfig::from_config(const ConfigNode& node) {
  SequenceViewsConfig c;
  std::uint64_t step = c.frame_step;
  node.read("frame_step", step);
  if (step < 1 || step > 100000) node.fail("frame_step", fmt::format("must be in [1, 100000], got {}", step));
  c.frame_step = static_cast<std::size_t>(step);
  node.read("sync_tolerance_ms", c.sync_tolerance_ms);
  if (!(c.sync_tolerance_ms > 0 && c.sync_tolerance_ms <= 10000))
    node.fail("sync_tolerance_ms", fmt::format("must be in (0, 10000] milliseconds, got {}", c.sync_tolerance_ms));
  return c;
}

CalibrateSettings CalibrateSettings::load(const std::filesystem::path& file) {
  const ConfigNode root = ConfigNode::load_file(file);
  const ConfigNode node = root.child("calibrate");
  CalibrateSettings s;
  if (const auto source = node.optional_child("source")) {
    source->read_enum("kind", s.source, {{"sequence", Source::kSequence}, {"v4l2", Source::kV4l2}});
    source->read("sequence", s.sequence);
    s.views = SequenceViewsConfig::from_config(*source);
    source->read("capture_config", s.capture_config);
    s.live = capture::LiveViewsConfig::from_config(*source);
  }
  s.board = CalibrationBoard::from_config(node.child("board"));
  s.solver = RigCalibrator::Config::from_config(node);
  root.reject_unknown_keys();
  return s;
}

namespace {

// Index of the timestamp nearest `time_ns` within `tolerance_ns`, or −1.
std::int64_t nearest_frame(const std::vector<FrameTimestamp>& ts, std::int64_t time_ns, double tolerance_ns) {
  const auto it = std::lower_bound(ts.begin(), ts.end(), time_ns,
                                   [](const FrameTimestamp& a, std::int64_t t) { return a.capture_time_ns < t; });
  std::int64_t best = -1;
  double best_dt = tolerance_ns;
  for (auto c = it == ts.begin() ? it : it - 1; c != ts.end() && c <= it; ++c) {
    const double dt = std::abs(static_cast<double>(c->capture_time_ns) - static_cast<double>(time_ns));
    if (dt <= best_dt) {
      best_dt = dt;
      best = c - ts.begin();
    }
  }
  return best;
}

}  // namespace

std::size_t add_sequence_views(const SequenceReader& reader, const SequenceViewsConfig& config, RigCalibrator& calibrator,
                               const ProgressFn& progress) {
  const std::size_t cameras = reader.camera_count();
  const double tolerance_ns = config.sync_tolerance_ms * 1e6;
  std::vector<CameraFrameReader> decoders;
  for (std::size_t c = 0; c < cameras; ++c) decoders.push_back(reader.open_camera(c));
  std::vector<std::int64_t> last_index(cameras, -1);
  std::vector<cv::Mat> last_image(cameras);
  const std::uint64_t frames = reader.frame_count(0);
  std::size_t added = 0;
  for (std::uint64_t f = 0; f < frames; f += config.frame_step) {
    const std::int64_t t0 = reader.timestamps(0)[f].capture_time_ns;
    std::vector<cv::Mat> images(cameras);
    for (std::size_t c = 0; c < cameras; ++c) {
      const std::int64_t index = c == 0 ? static_cast<std::int64_t>(f) : nearest_frame(reader.timestamps(c), t0, tolerance_ns);
      if (index < 0) continue;  // no frame of this camera close enough: it is missing from this view
      if (index != last_index[c]) {
        CameraFrameReader& d = decoders[c];
        std::vector<std::uint8_t> skipped;
        // Every stored frame is a key frame (FFV1 GOP 1, or JPEG), so frames
        // between views are skipped without decoding.
        while (d.next_frame_index() < static_cast<std::uint64_t>(index) && d.read_stored(skipped)) {
        }
        cv::Mat image;
        if (!d.read(image)) continue;
        last_index[c] = index;
        last_image[c] = image;
      }
      images[c] = last_image[c];
    }
    calibrator.add_view(images, fmt::format("frame {}", f));
    ++added;
    report(progress, static_cast<double>(f + 1) / static_cast<double>(frames), "detecting the board");
  }
  return added;
}

std::string calibration_to_yaml(const RigCalibration& rig, const SequenceDescription& recorded, const std::string& board,
                                const std::string& source_label) {
  SequenceDescription d;
  d.source = source_label;
  std::string header = fmt::format(
      "# Rig calibration written by `facestream calibrate` (sequence calibration format, replay/FORMAT.md).\n"
      "# board: {}\n# rms_reprojection_px: {:.4f}   (all cameras, {} views)\n",
      board, rig.rms_px, rig.views_total);
  for (const CameraCalibration& c : rig.cameras) {
    SequenceCamera sc;
    sc.camera = c.camera;
    sc.video_file = c.camera.id + ".mkv";
    sc.timestamps_file = c.camera.id + ".timestamps.csv";
    if (const auto k = recorded.find_camera(c.camera.id)) {
      sc.pixel_format = recorded.cameras[*k].pixel_format;
      sc.fps = recorded.cameras[*k].fps;
    }
    d.cameras.push_back(sc);
    header += fmt::format("# {}: rms_reprojection_px {:.4f} over {} views ({} corners); board found in {}, {} views and {} "
                          "corners rejected as outliers",
                          c.camera.id, c.rms_px, c.views_used, c.corners_used, c.views_detected, c.views_rejected,
                          c.corners_rejected);
    if (!c.stereo_reference.empty())
      header += fmt::format("; pose vs {}: stereo_rms_px {:.4f} over {} views", c.stereo_reference, c.stereo_rms_px,
                            c.stereo_views);
    header += "\n";
  }
  return header + sequence_to_yaml(d);
}

}  // namespace facestream
