// SequenceRecorder: frames from several producer threads, written by one
// writer thread, read back with SequenceReader.
#include "facestream/replay/sequence_recorder.h"

#include <atomic>
#include <thread>

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include "facestream/replay/sequence_reader.h"
#include "sequence_fixtures.h"
#include "test_support.h"

namespace facestream {
namespace {

SequenceDescription bgr_and_mjpeg(int width = 96, int height = 64) {
  SequenceDescription d;
  d.source = "tests/replay/sequence_recorder_test";
  d.cameras.push_back(test::synthetic_camera("cam0", width, height, PixelFormat::kBgr24, 30, -20));
  d.cameras.push_back(test::synthetic_camera("cam1", width, height, PixelFormat::kMjpeg, 30, 20));
  return d;
}

std::vector<std::uint8_t> jpeg_of(const cv::Mat& image) {
  std::vector<std::uint8_t> bytes;
  cv::imencode(".jpg", image, bytes, {cv::IMWRITE_JPEG_QUALITY, 90});
  return bytes;
}

RecorderFrame frame_for(const SequenceDescription& d, std::size_t camera, std::uint64_t index) {
  RecorderFrame f;
  f.camera = camera;
  f.capture_time_ns = test::synthetic_capture_ns(camera, index, 30);
  f.device_sequence = index;
  const SequenceCamera& cam = d.cameras[camera];
  const cv::Mat image = test::synthetic_frame(camera, index, cam.camera.width, cam.camera.height, CV_8UC3);
  if (cam.pixel_format == PixelFormat::kMjpeg)
    f.jpeg = jpeg_of(image);
  else
    f.image = image;
  return f;
}

// (1) Two producer threads, one per camera, as `facestream record` runs
// them: every frame is written in order, FFV1 bit-exact, JPEG untouched.
// (2) Sequence numbers and flags go through unchanged.
TEST(SequenceRecorder, WritesEveryFrameFromConcurrentProducers) {
  const auto dir = test::temp_dir("sequence_recorder_concurrent");
  const SequenceDescription d = bgr_and_mjpeg();
  constexpr std::uint64_t kFrames = 40;
  SequenceRecorder::Config config;
  config.queue_frames = kFrames;  // nothing may be dropped in this test
  std::vector<std::vector<std::uint8_t>> jpegs(kFrames);
  {
    SequenceRecorder recorder(dir / "seq", d, SequenceWriter::Config{}, config);
    std::thread bgr([&] {
      for (std::uint64_t i = 0; i < kFrames; ++i) {
        RecorderFrame f = frame_for(d, 0, i);
        f.device_sequence = 2 * i;  // the device lost every other frame
        f.flags = i % 2 ? std::uint32_t{kFrameSequenceGap} : 0u;
        EXPECT_TRUE(recorder.submit(std::move(f)));
      }
    });
    for (std::uint64_t i = 0; i < kFrames; ++i) {
      RecorderFrame f = frame_for(d, 1, i);
      jpegs[i] = f.jpeg;
      EXPECT_TRUE(recorder.submit(std::move(f)));
    }
    bgr.join();
    recorder.close();
    for (std::size_t c = 0; c < 2; ++c) {
      const RecorderCameraStats s = recorder.stats(c);
      EXPECT_EQ(s.frames_submitted, kFrames);
      EXPECT_EQ(s.frames_written, kFrames);
      EXPECT_EQ(s.dropped_total(), 0u);
    }
    EXPECT_EQ(recorder.stats(0).gaps_flagged, kFrames / 2);
  }
  SequenceReader reader(dir / "seq");
  ASSERT_EQ(reader.frame_count(0), kFrames);
  ASSERT_EQ(reader.frame_count(1), kFrames);
  EXPECT_TRUE(reader.recovery(0).closed_cleanly);
  CameraFrameReader bgr = reader.open_camera(0);
  CameraFrameReader mjpeg = reader.open_camera(1);
  for (std::uint64_t i = 0; i < kFrames; ++i) {
    const FrameTimestamp& t = reader.timestamps(0)[i];
    EXPECT_EQ(t.capture_time_ns, test::synthetic_capture_ns(0, i, 30));
    EXPECT_EQ(t.device_sequence, 2 * i);
    EXPECT_EQ(t.flags, i % 2 ? std::uint32_t{kFrameSequenceGap} : 0u);
    cv::Mat image;
    ASSERT_TRUE(bgr.read(image));
    EXPECT_EQ(cv::norm(image, test::synthetic_frame(0, i, 96, 64, CV_8UC3), cv::NORM_INF), 0.0) << "frame " << i;
    std::vector<std::uint8_t> stored;
    ASSERT_TRUE(mjpeg.read_stored(stored));
    EXPECT_EQ(stored, jpegs[i]) << "JPEG " << i << " was not stored untouched";
  }
}

// A capture time that does not increase (a clock step, a driver bug) cannot
// go into the file: the frame is dropped, counted, and the next frame that
// is written says frames are missing before it.
TEST(SequenceRecorder, DropsANonIncreasingTimeAndFlagsTheNextFrame) {
  const auto dir = test::temp_dir("sequence_recorder_order");
  const SequenceDescription d = bgr_and_mjpeg();
  {
    SequenceRecorder recorder(dir / "seq", d, SequenceWriter::Config{}, SequenceRecorder::Config{});
    EXPECT_TRUE(recorder.submit(frame_for(d, 0, 0)));
    EXPECT_TRUE(recorder.submit(frame_for(d, 0, 1)));
    RecorderFrame late = frame_for(d, 0, 2);
    late.capture_time_ns = test::synthetic_capture_ns(0, 1, 30);  // equal to the previous one
    EXPECT_FALSE(recorder.submit(std::move(late)));
    EXPECT_TRUE(recorder.submit(frame_for(d, 0, 3)));
    recorder.close();
    const RecorderCameraStats s = recorder.stats(0);
    EXPECT_EQ(s.frames_submitted, 4u);
    EXPECT_EQ(s.frames_written, 3u);
    EXPECT_EQ(s.dropped_not_increasing, 1u);
    EXPECT_EQ(s.gaps_flagged, 1u);
  }
  SequenceReader reader(dir / "seq");
  ASSERT_EQ(reader.frame_count(0), 3u);
  EXPECT_EQ(reader.frame_count(1), 0u);
  EXPECT_EQ(reader.timestamps(0)[1].flags, 0u);
  EXPECT_EQ(reader.timestamps(0)[2].flags, kFrameSequenceGap);
  EXPECT_EQ(reader.timestamps(0)[2].device_sequence, 3u);
}

// A queue of one frame and a producer far faster than the FFV1 encoder:
// frames are dropped, but every submitted frame is accounted for, and every
// frame written right after a drop carries the gap flag.
TEST(SequenceRecorder, FullQueueDropsAreCountedAndFlagged) {
  const auto dir = test::temp_dir("sequence_recorder_full");
  const SequenceDescription d = bgr_and_mjpeg(640, 480);
  SequenceRecorder::Config config;
  config.queue_frames = 1;
  constexpr std::uint64_t kFrames = 30;
  std::vector<bool> queued(kFrames);
  RecorderCameraStats s;
  {
    SequenceRecorder recorder(dir / "seq", d, SequenceWriter::Config{}, config);
    const cv::Mat image = test::synthetic_frame(0, 0, 640, 480, CV_8UC3);
    for (std::uint64_t i = 0; i < kFrames; ++i) {
      RecorderFrame f;
      f.camera = 0;
      f.capture_time_ns = test::synthetic_capture_ns(0, i, 30);
      f.device_sequence = i;
      f.image = image;  // shared, read-only
      queued[i] = recorder.submit(std::move(f));
    }
    recorder.close();
    s = recorder.stats(0);
  }
  EXPECT_EQ(s.frames_submitted, kFrames);
  EXPECT_EQ(s.frames_written + s.dropped_queue_full, kFrames);
  EXPECT_GT(s.dropped_queue_full, 0u) << "30 VGA frames submitted at once into a queue of 1: some must be dropped";
  EXPECT_LE(s.queue_high_water, 1u);
  SequenceReader reader(dir / "seq");
  ASSERT_EQ(reader.frame_count(0), s.frames_written);
  // Expected flags, derived from which submits were refused.
  std::size_t row = 0;
  bool dropped_before = false;
  for (std::uint64_t i = 0; i < kFrames; ++i) {
    if (!queued[i]) {
      dropped_before = true;
      continue;
    }
    const FrameTimestamp& t = reader.timestamps(0)[row++];
    EXPECT_EQ(t.device_sequence, i);
    EXPECT_EQ(t.flags, dropped_before ? std::uint32_t{kFrameSequenceGap} : 0u) << "frame " << i;
    dropped_before = false;
  }
}

// A camera's corrupt JPEG (no frame header, or another size) cannot be
// stored: it is dropped and counted, the recording goes on, and the next
// frame written carries the gap flag.
TEST(SequenceRecorder, CorruptJpegIsDroppedAndTheRecordingGoesOn) {
  const auto dir = test::temp_dir("sequence_recorder_corrupt_jpeg");
  const SequenceDescription d = bgr_and_mjpeg();
  RecorderCameraStats s;
  {
    SequenceRecorder recorder(dir / "seq", d, SequenceWriter::Config{}, SequenceRecorder::Config{});
    EXPECT_TRUE(recorder.submit(frame_for(d, 1, 0)));
    RecorderFrame garbage = frame_for(d, 1, 1);
    garbage.jpeg.assign(100, 0x55);  // not a JPEG
    EXPECT_TRUE(recorder.submit(std::move(garbage))) << "queued; the writer refuses it";
    RecorderFrame wrong_size = frame_for(d, 1, 2);
    wrong_size.jpeg = jpeg_of(cv::Mat(32, 48, CV_8UC3, cv::Scalar(10, 20, 30)));
    EXPECT_TRUE(recorder.submit(std::move(wrong_size)));
    EXPECT_TRUE(recorder.submit(frame_for(d, 1, 3)));
    recorder.close();  // no error: nothing failed to be written
    s = recorder.stats(1);
  }
  EXPECT_EQ(s.frames_written, 2u);
  EXPECT_EQ(s.dropped_rejected, 2u);
  SequenceReader reader(dir / "seq");
  ASSERT_EQ(reader.frame_count(1), 2u);
  EXPECT_EQ(reader.timestamps(1)[0].flags, 0u);
  EXPECT_EQ(reader.timestamps(1)[1].flags, kFrameSequenceGap);
  EXPECT_EQ(reader.timestamps(1)[1].device_sequence, 3u);
}

TEST(SequenceRecorder, RejectsAPayloadThatDoesNotMatchTheCamera) {
  const auto dir = test::temp_dir("sequence_recorder_payload");
  const SequenceDescription d = bgr_and_mjpeg();
  SequenceRecorder recorder(dir / "seq", d, SequenceWriter::Config{}, SequenceRecorder::Config{});
  RecorderFrame wrong_size = frame_for(d, 0, 0);
  wrong_size.image = cv::Mat(10, 10, CV_8UC3);
  EXPECT_THROW(recorder.submit(std::move(wrong_size)), std::invalid_argument);
  RecorderFrame no_jpeg = frame_for(d, 1, 0);
  no_jpeg.jpeg.clear();
  EXPECT_THROW(recorder.submit(std::move(no_jpeg)), std::invalid_argument);
  RecorderFrame out_of_range = frame_for(d, 0, 0);
  out_of_range.camera = 2;
  EXPECT_THROW(recorder.submit(std::move(out_of_range)), std::invalid_argument);
}

}  // namespace
}  // namespace facestream
