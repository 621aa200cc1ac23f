// The network camera's pieces that need no second host: frame-loss counting
// from RTP sequence numbers, the depayloaded-frame decoder, and one sender
// and one receiver over loopback (the netns tests cover real links).
#include "facestream/network/rtp_camera.h"

#include <chrono>
#include <condition_variable>
#include <functional>
#include <mutex>
#include <thread>

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include "facestream/core/clock.h"
#include "facestream/core/error.h"
#include "test_support.h"

namespace facestream::network {
namespace {

using Packet = RtpFrameLossCounter::Packet;
constexpr std::uint32_t kTicks = 3000;  // 90 kHz at 30 fps

TEST(RtpFrameLossCounter, CountsNothingForAnUnbrokenStream) {
  RtpFrameLossCounter c(kTicks);
  // Three frames of two packets each, sequence numbers wrapping at 2^16.
  std::uint16_t seq = 65534;
  for (std::uint32_t f = 0; f < 3; ++f) {
    EXPECT_EQ(c.observe({seq++, f * kTicks, false, true}), 0u);
    EXPECT_EQ(c.observe({seq++, f * kTicks, true, false}), 0u);
  }
  EXPECT_EQ(c.lost_frames(), 0u);
}

TEST(RtpFrameLossCounter, AGapInsideAFrameDamagesOnlyThatFrame) {
  RtpFrameLossCounter c(kTicks);
  c.observe({10, 0, false, true});
  EXPECT_EQ(c.observe({12, 0, true, false}), 1u);  // packet 11 lost
  EXPECT_TRUE(c.damaged(0));
  EXPECT_EQ(c.observe({13, kTicks, false, true}), 0u);
  EXPECT_FALSE(c.damaged(kTicks));
}

TEST(RtpFrameLossCounter, WholeFramesInAGapAreCountedFromTheirTimestamps) {
  RtpFrameLossCounter c(kTicks);
  c.observe({10, 0, true, true});  // frame 0 complete
  // Frames 1 and 2 vanished entirely; frame 3 lost its first packet.
  EXPECT_EQ(c.observe({20, 3 * kTicks, true, false}), 3u);
  EXPECT_TRUE(c.damaged(3 * kTicks));
  EXPECT_FALSE(c.damaged(0));
  // A gap that ends on a frame's first packet leaves that frame whole.
  EXPECT_EQ(c.observe({30, 5 * kTicks, false, true}), 1u);
  EXPECT_FALSE(c.damaged(5 * kTicks));
}

TEST(RtpFrameLossCounter, ResetForgetsTheOldNumbering) {
  RtpFrameLossCounter c(kTicks);
  c.observe({10, 0, true, true});
  c.reset();
  EXPECT_EQ(c.observe({40000, 123456, true, true}), 0u);
}

TEST(DepayloadedFrame, RawNeedsExactlyTheStreamsSize) {
  const StreamFormat f{RtpEncoding::kRaw, 4, 2, 30};
  std::vector<std::uint8_t> bytes(4 * 2 * 3, 7);
  const cv::Mat m = decode_depayloaded_frame(bytes, f, "cam0");
  EXPECT_EQ(m.cols, 4);
  EXPECT_EQ(m.rows, 2);
  EXPECT_EQ(m.at<cv::Vec3b>(1, 3)[2], 7);
  bytes.pop_back();
  EXPECT_THROW(decode_depayloaded_frame(bytes, f, "cam0"), Error);
}

TEST(DepayloadedFrame, JpegMustDecodeToTheStreamsSize) {
  cv::Mat image(48, 64, CV_8UC3, cv::Scalar(10, 200, 30));
  std::vector<std::uint8_t> jpeg;
  cv::imencode(".jpg", image, jpeg);
  EXPECT_EQ(decode_depayloaded_frame(jpeg, {RtpEncoding::kJpeg, 64, 48, 30}, "cam0").size(), image.size());
  EXPECT_THROW(decode_depayloaded_frame(jpeg, {RtpEncoding::kJpeg, 32, 48, 30}, "cam0"), Error);
  jpeg.resize(jpeg.size() / 2);
  EXPECT_THROW(decode_depayloaded_frame(jpeg, {RtpEncoding::kJpeg, 64, 48, 30}, "cam0"), Error);
  const std::vector<std::uint8_t> garbage{1, 2, 3, 4, 5};
  EXPECT_THROW(decode_depayloaded_frame(garbage, {RtpEncoding::kJpeg, 64, 48, 30}, "cam0"), Error);
}

/// Collects what a receiver delivers.
struct Collected {
  std::mutex mutex;
  std::condition_variable cv;
  std::vector<ReceivedFrame> frames;
  void add(ReceivedFrame&& f) {
    std::lock_guard lock(mutex);
    frames.push_back(std::move(f));
    cv.notify_all();
  }
  bool wait_for(std::size_t n, std::chrono::milliseconds timeout) {
    std::unique_lock lock(mutex);
    return cv.wait_for(lock, timeout, [&] { return frames.size() >= n; });
  }
};

// (1) Frames pushed at 30 fps arrive; (2) each one's sender time is a pushed
// stamp and its mapped capture time that stamp's true instant within 1 ms;
// (3) each carries the SourceFrame it was pushed with.
// With `retransmission` both ends run it (the receiver's RTCP to the
// sender's feedback port): frames arrive just the same, and over a lossless
// loopback nothing is resent.
void send_and_receive(RtpEncoding encoding, int base_port, bool retransmission = false) {
  const StreamFormat format{encoding, 160, 120, 30};
  ReceiveConfig rc;
  rc.cameras.push_back({"cam0", base_port, "127.0.0.1", base_port + 10, format, base_port + 20});
  rc.retransmission.enabled = retransmission;
  // Far more than loopback needs: on a machine loaded by a parallel ctest
  // (the VM tests take both cores), a 20 ms buffer dropped a raw frame.
  rc.jitter_latency_ms = 200;
  Collected got;
  RtpCameraReceiver receiver(rc, [&](ReceivedFrame&& f) { got.add(std::move(f)); });
  SendConfig sc;
  sc.first_port = base_port;
  sc.clock_port = base_port + 10;
  sc.encoding = encoding;
  sc.test_clock_offset_ms = 50;  // a sender clock 50 ms ahead: the mapping must take it out
  sc.retransmission.enabled = retransmission;
  sc.retransmission.first_feedback_port = base_port + 20;
  RtpCameraSender sender(sc, {format});
  std::vector<std::int64_t> true_capture;
  cv::Mat image(120, 160, CV_8UC3, cv::Scalar(40, 90, 160));
  const auto start = std::chrono::steady_clock::now();
  for (int i = 0; i < 60 && !got.wait_for(20, std::chrono::milliseconds(0)); ++i) {
    std::this_thread::sleep_until(start + std::chrono::milliseconds(33 * i));
    const std::int64_t now = monotonic_now_ns();
    true_capture.push_back(now);
    sender.push(0, image, sender.clock_at(now), {static_cast<std::uint32_t>(i) + 1000, 2});
  }
  const bool arrived = got.wait_for(10, std::chrono::seconds(3));
  const ReceiverStats st = receiver.stats(0);
  ASSERT_TRUE(arrived) << "received " << got.frames.size() << " frames; unsynced " << st.unsynced << ", lost "
                       << st.network_lost << ", undecodable " << st.undecodable << ", streams " << st.streams;
  std::lock_guard lock(got.mutex);
  for (const ReceivedFrame& f : got.frames) {
    EXPECT_EQ(f.image.size(), cv::Size(160, 120));
    // The sender time is one of the pushed stamps (RTP's 90 kHz: 11 µs, rounded twice),
    // and the mapped time that stamp's true instant, within 1 ms.
    std::int64_t sent_off = INT64_MAX, mapped_off = INT64_MAX;
    std::size_t sent_as = 0;
    for (std::size_t i = 0; i < true_capture.size(); ++i) {
      const std::int64_t t = true_capture[i];
      if (std::abs(sender.clock_at(t) - f.sender_capture_ns) < sent_off) {
        sent_off = std::abs(sender.clock_at(t) - f.sender_capture_ns);
        sent_as = i;
      }
      mapped_off = std::min(mapped_off, std::abs(t - f.capture_ns));
    }
    EXPECT_LT(sent_off, 50'000) << "the sender time is off by " << sent_off << " ns";
    // (3) and it carries the number it was pushed with (the RTP header extension).
    ASSERT_TRUE(f.source.has_value());
    EXPECT_EQ(*f.source, (SourceFrame{static_cast<std::uint32_t>(sent_as) + 1000, 2}));
    EXPECT_LT(mapped_off, 1'000'000) << "mapped capture time off by " << mapped_off << " ns";
    EXPECT_LE(f.capture_ns, f.arrival_ns);
  }
  EXPECT_EQ(receiver.stats(0).network_lost, 0u);
  EXPECT_EQ(receiver.stats(0).rtx_packets, 0u);
  EXPECT_EQ(receiver.rejected_packets(), 0u);
}

// The frame number's 8 bytes: big-endian loop pass, then index (by hand:
// pass 0x01020304, index 0xA0B0C0D0); any other length is not one.
TEST(SourceFrame, RoundTripsThroughItsEightBigEndianBytes) {
  const SourceFrame f{0xA0B0C0D0u, 0x01020304u};
  const std::array<std::uint8_t, 8> b = encode_source_frame(f);
  EXPECT_EQ(b, (std::array<std::uint8_t, 8>{0x01, 0x02, 0x03, 0x04, 0xA0, 0xB0, 0xC0, 0xD0}));
  EXPECT_EQ(decode_source_frame(b), f);
  EXPECT_FALSE(decode_source_frame(std::span(b).first(7)).has_value());
}

TEST(RtpCamera, RawFramesArriveWithTheirCaptureTimesOverLoopback) { send_and_receive(RtpEncoding::kRaw, 47200); }
TEST(RtpCamera, JpegFramesArriveWithTheirCaptureTimesOverLoopback) { send_and_receive(RtpEncoding::kJpeg, 47300); }
TEST(RtpCamera, JpegFramesArriveWithRetransmissionOnOverLoopback) { send_and_receive(RtpEncoding::kJpeg, 47800, true); }

/// Sends 30 fps frames of `format` for `duration` (or until `done`).
void stream_frames(RtpCameraSender& sender, const StreamFormat& format, std::chrono::milliseconds duration,
                   const std::function<bool()>& done) {
  cv::Mat image(format.height_px, format.width_px, CV_8UC3, cv::Scalar(40, 90, 160));
  const auto start = std::chrono::steady_clock::now();
  for (int i = 0; std::chrono::steady_clock::now() - start < duration && !done(); ++i) {
    std::this_thread::sleep_until(start + std::chrono::milliseconds(33 * i));
    sender.push(0, image, sender.clock_at(monotonic_now_ns()), {static_cast<std::uint32_t>(i), 0});
  }
}

// A capture host restarted with another format than the receiver's config
// (a caps change mid-stream): its frames are dropped and counted as
// format_mismatch with what it streams named, never delivered cropped,
// half-stale or as "undecodable"; when it streams the configured format
// again, frames are back.
void survive_a_format_change(const StreamFormat& configured, const StreamFormat& sent, int base_port,
                             const std::string& named) {
  ReceiveConfig rc;
  rc.cameras.push_back({"cam0", base_port, "127.0.0.1", base_port + 10, configured});
  Collected got;
  RtpCameraReceiver receiver(rc, [&](ReceivedFrame&& f) { got.add(std::move(f)); });
  SendConfig sc;
  sc.first_port = base_port;
  sc.clock_port = base_port + 10;
  {
    sc.encoding = sent.encoding;
    RtpCameraSender wrong(sc, {sent});
    stream_frames(wrong, sent, std::chrono::seconds(4), [&] { return receiver.stats(0).format_mismatch >= 10; });
  }
  const ReceiverStats st = receiver.stats(0);
  EXPECT_GE(st.format_mismatch, 10u) << "unsynced " << st.unsynced << ", lost " << st.network_lost << ", rejected "
                                     << receiver.rejected_packets();
  EXPECT_EQ(st.frames, 0u) << "a frame of the wrong format was delivered";
  EXPECT_EQ(st.undecodable, 0u);
  EXPECT_EQ(receiver.rejected_packets(), 0u) << "a sender of the other encoding is not garbage";
  EXPECT_NE(receiver.format_mismatch_reason(0).find(named), std::string::npos) << receiver.format_mismatch_reason(0);
  std::printf("[caps] %s: %llu frames format_mismatch: %s\n", named.c_str(), static_cast<unsigned long long>(st.format_mismatch),
              receiver.format_mismatch_reason(0).c_str());
  sc.encoding = configured.encoding;
  RtpCameraSender right(sc, {configured});
  stream_frames(right, configured, std::chrono::seconds(4), [&] { return got.wait_for(10, std::chrono::milliseconds(0)); });
  EXPECT_TRUE(got.wait_for(10, std::chrono::seconds(1))) << "the camera never came back in its configured format";
  std::lock_guard lock(got.mutex);
  for (const ReceivedFrame& f : got.frames) EXPECT_EQ(f.image.size(), cv::Size(configured.width_px, configured.height_px));
}

TEST(RtpCamera, AJpegSenderOfAnotherResolutionIsAFormatMismatch) {
  survive_a_format_change({RtpEncoding::kJpeg, 160, 120, 30}, {RtpEncoding::kJpeg, 320, 240, 30}, 47400, "320×240 jpeg");
}
TEST(RtpCamera, ALargerRawFrameIsAFormatMismatchNotACrop) {
  survive_a_format_change({RtpEncoding::kRaw, 160, 120, 30}, {RtpEncoding::kRaw, 200, 150, 30}, 47500, "200×150 raw");
}
TEST(RtpCamera, ASmallerRawFrameIsAFormatMismatchNotAHalfStaleImage) {
  survive_a_format_change({RtpEncoding::kRaw, 160, 120, 30}, {RtpEncoding::kRaw, 160, 96, 30}, 47600, "160×96 raw");
}
TEST(RtpCamera, ASenderOfTheOtherEncodingIsAFormatMismatch) {
  survive_a_format_change({RtpEncoding::kJpeg, 160, 120, 30}, {RtpEncoding::kRaw, 160, 120, 30}, 47700, "raw frames");
}

/// RFC 4175 payload of one line segment (BGR): extended sequence number, one line header, the pixels.
std::vector<std::uint8_t> raw_segment(int line, int offset_px, int pixels) {
  std::vector<std::uint8_t> p{0, 0, static_cast<std::uint8_t>((3 * pixels) >> 8), static_cast<std::uint8_t>(3 * pixels),
                              static_cast<std::uint8_t>(line >> 8), static_cast<std::uint8_t>(line),
                              static_cast<std::uint8_t>(offset_px >> 8), static_cast<std::uint8_t>(offset_px)};
  p.resize(p.size() + 3 * static_cast<std::size_t>(pixels));
  return p;
}

TEST(RtpFormatCheck, JudgesRawFramesByTheirLinesAndJpegByItsHeader) {
  RtpFormatCheck raw({RtpEncoding::kRaw, 8, 2, 30});
  // Right size: two lines of 8 pixels, the marker on the last.
  EXPECT_FALSE(raw.observe(0, false, raw_segment(0, 0, 8)));
  EXPECT_FALSE(raw.observe(0, true, raw_segment(1, 0, 8)));
  // Wider: a segment past the 8th pixel.
  EXPECT_FALSE(raw.observe(3000, false, raw_segment(0, 0, 10)));
  const auto wide = raw.observe(3000, true, raw_segment(1, 0, 10));
  ASSERT_TRUE(wide);
  EXPECT_EQ(wide->rtp_time, 3000u);
  EXPECT_NE(wide->what.find("10×2 raw"), std::string::npos) << wide->what;
  // Shorter: the marker comes on line 0.
  const auto short_frame = raw.observe(6000, true, raw_segment(0, 0, 8));
  ASSERT_TRUE(short_frame);
  EXPECT_NE(short_frame->what.find("8×1 raw"), std::string::npos) << short_frame->what;
  // A frame whose marker packet was lost is judged by what came, when the next begins.
  // A frame whose marker packet was lost is judged by what came, when the
  // next begins: not at all for one that fit so far, a mismatch for a wide one.
  EXPECT_FALSE(raw.observe(9000, false, raw_segment(0, 0, 8)));
  EXPECT_FALSE(raw.observe(12000, false, raw_segment(0, 0, 10)));
  const auto lost_marker = raw.observe(15000, false, raw_segment(0, 0, 8));
  ASSERT_TRUE(lost_marker);
  EXPECT_EQ(lost_marker->rtp_time, 12000u);

  RtpFormatCheck jpeg({RtpEncoding::kJpeg, 160, 120, 30});
  std::vector<std::uint8_t> header{0, 0, 0, 0, 1, 90, 160 / 8, 120 / 8};
  EXPECT_FALSE(jpeg.observe(0, true, header));
  header[6] = 320 / 8;
  header[7] = 240 / 8;
  const auto big = jpeg.observe(3000, true, header);
  ASSERT_TRUE(big);
  EXPECT_NE(big->what.find("320×240 jpeg"), std::string::npos) << big->what;
  EXPECT_FALSE(jpeg.observe(6000, true, std::vector<std::uint8_t>{1, 2}));  // too short to judge: the depayloader's to drop
}

}  // namespace
}  // namespace facestream::network

namespace facestream::network {
namespace {

TEST(NetworkConfig, ReadsTheCamerasWithTheirDefaultsAndRejectsOverlappingPorts) {
  const ConfigNode ok = ConfigNode::parse(
      "network:\n  encoding: raw\n  fps: 25\n  cameras:\n    - {id: a, port: 6000, clock_host: 10.0.0.2}\n"
      "    - {id: b, port: 6002, clock_host: 10.0.0.3, encoding: jpeg}\n",
      "net.yaml");
  const ReceiveConfig c = ReceiveConfig::from_config(ok.child("network"));
  ASSERT_EQ(c.cameras.size(), 2u);
  EXPECT_EQ(c.cameras[0].format.encoding, RtpEncoding::kRaw);
  EXPECT_EQ(c.cameras[1].format.encoding, RtpEncoding::kJpeg);
  EXPECT_EQ(c.cameras[1].format.fps, 25.0);
  const ConfigNode overlap = ConfigNode::parse(
      "network:\n  cameras:\n    - {id: a, port: 6000, clock_host: h}\n    - {id: b, port: 6001, clock_host: h}\n",
      "net.yaml");
  try {
    (void)ReceiveConfig::from_config(overlap.child("network"));
    FAIL() << "overlapping ports accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("net.yaml"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("port"), std::string::npos) << e.what();
  }
}

// Retransmission: each camera names the capture host's feedback port (an
// error naming the camera's entry and the key when it does not); the
// settings and the sender's port come through.
TEST(NetworkConfig, RetransmissionNeedsEachCamerasFeedbackPort) {
  const ConfigNode ok = ConfigNode::parse(
      "network:\n  retransmission: {enabled: true, request_delay_ms: 2, retry_timeout_ms: 8, feedback_interval_ms: 4}\n"
      "  cameras:\n    - {id: a, port: 6000, clock_host: h, feedback_port: 6200}\n",
      "net.yaml");
  const ReceiveConfig c = ReceiveConfig::from_config(ok.child("network"));
  EXPECT_TRUE(c.retransmission.enabled);
  EXPECT_EQ(c.retransmission.request_delay_ms, 2.0);
  EXPECT_EQ(c.retransmission.retry_timeout_ms, 8.0);
  EXPECT_EQ(c.retransmission.feedback_interval_ms, 4.0);
  EXPECT_EQ(c.cameras[0].feedback_port, 6200);
  const ConfigNode missing = ConfigNode::parse(
      "network:\n  retransmission: {enabled: true}\n  cameras:\n    - {id: a, port: 6000, clock_host: h}\n", "net.yaml");
  EXPECT_FACESTREAM_ERROR((void)ReceiveConfig::from_config(missing.child("network")), ErrorCode::kConfig, "feedback_port");
  const ConfigNode send = ConfigNode::parse(
      "send:\n  source:\n    sequence: a\n  retransmission: {enabled: true, buffer_ms: 50, first_feedback_port: 7000}\n",
      "send.yaml");
  const SendConfig sc = SendConfig::from_config(send);
  EXPECT_TRUE(sc.retransmission.enabled);
  EXPECT_EQ(sc.retransmission.buffer_ms, 50.0);
  EXPECT_EQ(sc.retransmission.first_feedback_port, 7000);
  const ConfigNode bad = ConfigNode::parse("send:\n  source:\n    sequence: a\n  retransmission: {buffer_ms: 0}\n", "send.yaml");
  EXPECT_THROW((void)SendConfig::from_config(bad), Error);
}

TEST(NetworkConfig, SendNeedsExactlyOneSource) {
  const ConfigNode both = ConfigNode::parse(
      "send:\n  source:\n    sequence: a\n    capture_config: b\n", "send.yaml");
  EXPECT_THROW((void)SendConfig::from_config(both), Error);
  const ConfigNode bad_encoding = ConfigNode::parse("send:\n  source:\n    sequence: a\n  encoding: h264\n", "send.yaml");
  EXPECT_THROW((void)SendConfig::from_config(bad_encoding), Error);
  const ConfigNode fine = ConfigNode::parse("send:\n  source:\n    sequence: a\n    cameras: [cam1]\n  encoding: raw\n", "send.yaml");
  EXPECT_EQ(SendConfig::from_config(fine).encoding, RtpEncoding::kRaw);
  EXPECT_EQ(SendConfig::from_config(fine).cameras, std::vector<std::string>{"cam1"});
  // A V4L2 host lists its cameras in its capture config, not here.
  const ConfigNode live_cameras = ConfigNode::parse("send:\n  source:\n    capture_config: b\n    cameras: [cam1]\n", "send.yaml");
  EXPECT_THROW((void)SendConfig::from_config(live_cameras), Error);
}

}  // namespace
}  // namespace facestream::network
