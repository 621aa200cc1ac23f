// LiveRecorder where no camera is needed: the record: block, the sequence
// description (nominal and file calibration), and the errors for cameras
// that cannot be opened. Recording itself is tested against the real vivid
// driver in vm/record_vm_test.cpp.
#include "facestream/capture/live_recorder.h"

#include <cmath>
#include <fstream>

#include <gtest/gtest.h>

#include "facestream/capture/capture_config.h"
#include "facestream/core/data_root.h"
#include "facestream/core/error.h"
#include "test_support.h"

namespace facestream::capture {
namespace {

V4l2Camera::Config camera(const std::string& id, const std::string& device) {
  V4l2Camera::Config c;
  c.id = id;
  c.device = device;
  return c;
}

GrantedFormat granted(PixelFormat format, std::uint32_t width, std::uint32_t height, FrameInterval interval) {
  GrantedFormat g;
  g.device_path = "/dev/video0";
  g.format = format;
  g.width = width;
  g.height = height;
  g.interval = interval;
  return g;
}

TEST(RecordConfig, ReadsEveryKeyAndRejectsOutOfRangeValues) {
  const ConfigNode root = ConfigNode::parse(
      "record: {flush_interval_ms: 250, encoder_threads: 2, queue_frames: 16, camera_open_failure: skip, "
      "calibration: /tmp/cal.yaml, nominal_fov_y_deg: 60}",
      "record.yaml");
  const RecordConfig c = read_record_config(root.child("record"));
  root.reject_unknown_keys();
  EXPECT_EQ(c.flush_interval_ms, 250);
  EXPECT_EQ(c.encoder_threads, 2);
  EXPECT_EQ(c.queue_frames, 16u);
  EXPECT_EQ(c.camera_open_failure, RecordConfig::CameraOpenFailure::kSkip);
  EXPECT_EQ(c.calibration, "/tmp/cal.yaml");
  EXPECT_EQ(c.nominal_fov_y_deg, 60.0);
  EXPECT_FACESTREAM_ERROR(read_record_config(ConfigNode::parse("record: {queue_frames: 0}", "r.yaml").child("record")),
                          ErrorCode::kConfig, "record.queue_frames: must be in [1, 1024], got 0");
  EXPECT_FACESTREAM_ERROR(
      read_record_config(ConfigNode::parse("record: {camera_open_failure: maybe}", "r.yaml").child("record")),
      ErrorCode::kConfig, "unknown value 'maybe' (accepted: fail, skip)");
  EXPECT_FACESTREAM_ERROR(
      read_record_config(ConfigNode::parse("record: {nominal_fov_y_deg: 180}", "r.yaml").child("record")),
      ErrorCode::kConfig, "nominal_fov_y_deg");
}

// The shipped configs/record.yaml is read completely: every key is used.
TEST(RecordConfig, ShippedConfigIsValid) {
  const ConfigNode root = ConfigNode::load_file(project_config_dir() / "record.yaml");
  const std::vector<V4l2Camera::Config> cams = read_capture_config(root.child("capture"));
  const RecordConfig c = read_record_config(root.child("record"));
  root.reject_unknown_keys();
  EXPECT_EQ(cams.size(), 2u);
  EXPECT_EQ(c.flush_interval_ms, RecordConfig{}.flush_interval_ms) << "the YAML and the struct disagree on a default";
  EXPECT_EQ(c.queue_frames, RecordConfig{}.queue_frames);
  EXPECT_EQ(c.nominal_fov_y_deg, RecordConfig{}.nominal_fov_y_deg);
}

// Nominal intrinsics: fy = (h / 2) / tan(fov / 2) -> 240 / tan(27.5 deg) =
// 461.0 px at 640x480 and 55 deg; principal point (w-1)/2, (h-1)/2.
// YUYV is stored as bgr24, MJPEG as mjpeg; fps from the granted interval
// (1/25 s -> 25), or the requested rate when the driver reports none.
TEST(RecordingDescription, NominalIntrinsicsFromTheGrantedSizeAreMarkedUncalibrated) {
  const SequenceDescription d = recording_description(
      {camera("cam0", "/dev/video0"), camera("cam1", "/dev/video1")},
      {granted(PixelFormat::kYuyv, 640, 480, {1, 25}), granted(PixelFormat::kMjpeg, 1280, 720, {0, 0})}, std::nullopt,
      "", 55.0, "facestream record test");
  ASSERT_EQ(d.cameras.size(), 2u);
  const PinholeCamera& c0 = d.cameras[0].camera;
  EXPECT_EQ(c0.id, "cam0");
  EXPECT_EQ(c0.width, 640);
  EXPECT_EQ(c0.height, 480);
  EXPECT_NEAR(c0.fy, 240.0 / std::tan(27.5 * M_PI / 180.0), 1e-9);
  EXPECT_NEAR(c0.fy, 461.0, 0.1);
  EXPECT_EQ(c0.fx, c0.fy);
  EXPECT_EQ(c0.cx, 319.5);
  EXPECT_EQ(c0.cy, 239.5);
  EXPECT_EQ(d.cameras[0].pixel_format, facestream::PixelFormat::kBgr24);
  EXPECT_EQ(d.cameras[0].fps, 25.0);
  EXPECT_EQ(d.cameras[1].pixel_format, facestream::PixelFormat::kMjpeg);
  EXPECT_EQ(d.cameras[1].fps, 30.0);
  EXPECT_EQ(d.cameras[1].video_file, "cam1.mkv");
  EXPECT_NE(d.source.find("facestream record test; uncalibrated"), std::string::npos) << d.source;
  // The description is one sequence.yaml accepts back.
  const SequenceDescription back = parse_sequence_yaml(ConfigNode::parse(sequence_to_yaml(d), "sequence.yaml"));
  EXPECT_EQ(back.source, d.source);
}

TEST(RecordingDescription, UsesTheCalibrationOfEachCameraAndRejectsAMismatch) {
  SequenceDescription cal;
  SequenceCamera c;
  c.camera.id = "cam0";
  c.camera.width = 640;
  c.camera.height = 480;
  c.camera.fx = 600;
  c.camera.fy = 601;
  c.camera.cx = 322;
  c.camera.cy = 241;
  c.camera.t = {0.1, 0, 0};
  cal.cameras.push_back(c);
  const SequenceDescription d = recording_description({camera("cam0", "/dev/video0")},
                                                      {granted(PixelFormat::kYuyv, 640, 480, {1, 30})}, cal,
                                                      "rig.yaml", 55.0, "rec");
  EXPECT_EQ(d.cameras[0].camera.fx, 600.0);
  EXPECT_EQ(d.cameras[0].camera.t.x, 0.1);
  EXPECT_EQ(d.source, "rec; calibration from rig.yaml");
  EXPECT_FACESTREAM_ERROR(recording_description({camera("cam0", "/dev/video0")},
                                                {granted(PixelFormat::kYuyv, 320, 240, {1, 30})}, cal, "rig.yaml",
                                                55.0, "rec"),
                          ErrorCode::kConfig, "rig.yaml: camera 'cam0' is calibrated at 640x480 but /dev/video0 granted 320x240");
  EXPECT_FACESTREAM_ERROR(recording_description({camera("cam5", "/dev/video0")},
                                                {granted(PixelFormat::kYuyv, 640, 480, {1, 30})}, cal, "rig.yaml",
                                                55.0, "rec"),
                          ErrorCode::kConfig, "rig.yaml: no camera 'cam5'");
}

// A calibration file in the sequence format is read with the sequence
// reader's parser, and a missing one is named.
TEST(LiveRecorder, CalibrationFileIsReadAndAMissingOneIsNamed) {
  const auto dir = test::temp_dir("live_recorder_calibration");
  RecordConfig config;
  config.calibration = dir / "no-such-calibration.yaml";
  LiveRecorder missing({camera("cam0", "/dev/video-facestream-none")}, config);
  EXPECT_FACESTREAM_ERROR(missing.open(), ErrorCode::kIo, "record.calibration: '" + (dir / "no-such-calibration.yaml").string() + "' does not exist");
  std::ofstream(dir / "broken.yaml") << "format_version: 1\ncameras:\n  - id: cam0\n    width: 640\n";
  config.calibration = dir / "broken.yaml";
  LiveRecorder broken({camera("cam0", "/dev/video-facestream-none")}, config);
  EXPECT_FACESTREAM_ERROR(broken.open(), ErrorCode::kConfig, "broken.yaml");
}

// A camera that never opens stops the recording before anything is written,
// and the error names every camera and device that failed.
TEST(LiveRecorder, CameraThatCannotOpenIsAnErrorNamingItsDevice) {
  LiveRecorder recorder({camera("cam0", "/dev/video-facestream-none0"), camera("cam1", "/dev/video-facestream-none1")},
                        RecordConfig{});
  EXPECT_FACESTREAM_ERROR(recorder.open(), ErrorCode::kDevice,
                          "2 of 2 cameras could not be opened, nothing recorded: capture.cam0: "
                          "/dev/video-facestream-none0 open failed: ENOENT");
  try {
    recorder.open();
  } catch (const Error& e) {
    EXPECT_NE(e.message().find("capture.cam1: /dev/video-facestream-none1 open failed"), std::string::npos) << e.message();
  }
}

// With `skip`, a missing camera is left out, but a recording needs one camera.
TEST(LiveRecorder, SkipStillNeedsOneCamera) {
  RecordConfig config;
  config.camera_open_failure = RecordConfig::CameraOpenFailure::kSkip;
  LiveRecorder recorder({camera("cam0", "/dev/video-facestream-none0")}, config);
  EXPECT_FACESTREAM_ERROR(recorder.open(), ErrorCode::kDevice, "1 of 1 cameras could not be opened");
  EXPECT_THROW(recorder.record(test::temp_dir("live_recorder_skip") / "seq", {}), std::invalid_argument)
      << "record() without a successful open()";
}

}  // namespace
}  // namespace facestream::capture
