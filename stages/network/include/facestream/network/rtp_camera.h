// Cameras on other machines: each camera one RTP stream over UDP (GStreamer
// rtpbin), capture times carried on the sender's clock.
//
// The time path, end to end:
//  * The sender's pipeline runs on its capture clock (CLOCK_MONOTONIC, the
//    clock V4L2 stamps frames with) and serves that clock on the network
//    (GstNetTimeProvider, `clock_port`).
//  * Every frame goes out with its capture instant as its presentation
//    time, so its RTP timestamp is the capture instant (90 kHz). rtpbin's
//    RTCP sender reports (ntp-time-source clock-time, capture time not send
//    time) pair RTP timestamps with the sender's clock.
//  * The receiver's jitter buffer turns each frame's RTP timestamp back into
//    the sender's clock through the last sender report
//    (GstReferenceTimestampMeta "timestamp/x-ntp"), and a GstNetClientClock
//    following that sender's clock maps it onto the local CLOCK_MONOTONIC.
//    A sender whose clock is offset or drifting is therefore mapped right:
//    both the reports and the network clock speak its clock.
//
// Frame numbers: every packet carries its frame's number at the capture
// host (SourceFrame: the recording's frame index and loop pass when a
// sequence is replayed, the V4L2 sequence number live) in an RFC 8285
// one-byte RTP header extension (id kSourceFrameExtensionId, 8 bytes; a
// receiver that does not know it skips it). A recording's ground truth is
// matched by frame index, and this is what makes it match across RTP.
// Mapping the received capture time back onto the recording's timestamps
// instead would need an anchor no frame carries: a replayed frame's capture
// instant is when the sender's replay delivered it (its start instant on the
// sender's clock plus the recorded offset plus up to max_lateness_ms), so the
// receiver would have to guess which frame the first one it saw was, and
// the first frames are exactly those that go missing (network_unsynced
// until the first sender report, network_lost under loss); a live camera
// has no recording to map to at all. The number costs 16 bytes a packet
// (taken out of mtu_bytes, so packets stay within it).
//
// Frames that never arrived are found from RTP sequence-number gaps
// (RtpFrameLossCounter) and counted as `network_lost`; a frame that lost
// any of its packets is dropped whole, never shown torn.
//
// Retransmission (RFC 4588, optional on both ends): a JPEG frame is tens of
// packets, so one lost packet in a hundred loses a quarter of the frames.
// On a LAN the round trip (well under a millisecond) is far inside the
// jitter buffer's latency, so the receiver's jitter buffer asks for a
// missing packet the moment the next one shows the gap (an RTCP NACK,
// RFC 4585 AVPF early feedback, sent to the capture host's feedback port),
// and the sender resends it from the packets it keeps (rtprtxsend) as an
// RTX packet (its own payload type and SSRC); rtprtxreceive turns it back
// into the original packet before the jitter buffer, so the loss count
// only sees the packets that stayed lost. A lost packet that ends a frame
// is noticed only when the next frame starts, one frame period later:
// within the jitter buffer's latency only when that is longer than a frame
// period. Forward error correction (ULPFEC) was the other way; it costs its
// overhead on every packet whether lost or not, and repairs only one loss
// per group, where a resend costs one packet per loss.
#pragma once

#include <array>
#include <atomic>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include <opencv2/core/mat.hpp>

#include "facestream/core/config.h"

namespace facestream::network {

/// How a camera's frames travel: lossless raw BGR (rtpvrawpay, ~221 Mbit/s
/// for 640×480 at 30 fps) or JPEG (rtpjpegpay, a few Mbit/s).
enum class RtpEncoding { kRaw, kJpeg };
/// "raw" or "jpeg".
std::string_view to_string(RtpEncoding encoding) noexcept;

/// What one camera stream carries. Sender and receiver must agree (the
/// receiver's RTP caps are built from it: RTP carries no SDP here).
struct StreamFormat {
  RtpEncoding encoding = RtpEncoding::kJpeg;
  int width_px = 640;
  int height_px = 480;
  double fps = 30.0;
};

/// The BGR image of one depayloaded frame: raw bytes must be exactly
/// width·height·3; JPEG must decode to the format's size. Throws
/// Error(kFormat) naming `camera` otherwise (the receiver counts such a frame
/// as dropped, never crashes on it).
cv::Mat decode_depayloaded_frame(std::span<const std::uint8_t> bytes, const StreamFormat& format, std::string_view camera);

/// Frames lost on the network, from RTP sequence numbers (RFC 3550), for one
/// stream. Each frame is the packets that share an RTP timestamp; the last
/// has the marker bit. A sequence gap damages the frame it interrupts and the
/// frame it resumes in (unless the packet after the gap starts a frame), and
/// loses every frame whose timestamps fall wholly inside it (counted from the
/// timestamp distance and the frame period).
class RtpFrameLossCounter {
 public:
  struct Packet {
    std::uint16_t sequence = 0;
    std::uint32_t rtp_time = 0;
    bool marker = false;       ///< last packet of its frame
    bool frame_start = false;  ///< the payload header says the frame begins here
  };
  /// `ticks_per_frame`: RTP clock ticks per frame period (90000 / fps), ≥ 1.
  explicit RtpFrameLossCounter(std::uint32_t ticks_per_frame);
  /// Records a packet as it leaves the jitter buffer (in order). Returns the
  /// frames newly counted lost: damaged ones plus those that never arrived.
  std::uint32_t observe(const Packet& packet);
  /// True when the frame with this RTP timestamp lost packets (its
  /// depayloaded output must be dropped: it is counted already).
  bool damaged(std::uint32_t rtp_time) const;
  /// Forgets the stream (a new sender: new SSRC, new numbering).
  void reset();
  std::uint64_t lost_frames() const noexcept { return lost_frames_; }

 private:
  void mark_damaged(std::uint32_t rtp_time);
  std::uint32_t ticks_per_frame_;
  std::optional<Packet> last_;
  std::vector<std::uint32_t> damaged_;  // the last few damaged frames' RTP times
  std::uint64_t lost_frames_ = 0;
};

/// A frame's number at its capture host, carried in every RTP packet of it
/// (see the file comment).
struct SourceFrame {
  std::uint32_t index = 0;      ///< a replayed recording's frame index, or the V4L2 sequence number
  std::uint32_t loop_pass = 0;  ///< a looped replay's pass (0 on the first; always 0 live)
  bool operator==(const SourceFrame&) const = default;
};
/// RFC 8285 one-byte header extension element id of SourceFrame (1..14;
/// both ends are facestream's, no SDP negotiates it).
inline constexpr std::uint8_t kSourceFrameExtensionId = 1;
/// What the extension adds to a packet: the 4-byte extension header, the
/// element's 1-byte header and 8 bytes of data, padded to 32-bit words.
inline constexpr int kSourceFrameExtensionBytes = 16;
/// The element's 8 data bytes (big-endian loop_pass, then index), and back.
std::array<std::uint8_t, 8> encode_source_frame(const SourceFrame& frame) noexcept;
/// nullopt unless `bytes` is exactly 8 long.
std::optional<SourceFrame> decode_source_frame(std::span<const std::uint8_t> bytes) noexcept;

/// RTP payload type of an encoding: 26 for JPEG (RFC 3551's static type),
/// 96 (dynamic) for raw. Distinct, so that a receiver tells a sender that
/// switched encodings from one that did not.
std::uint8_t payload_type(RtpEncoding encoding) noexcept;
/// RTP payload type of an encoding's retransmissions (RFC 4588's RTX):
/// 97 for JPEG, 98 for raw (dynamic; both ends are facestream's).
std::uint8_t retransmission_payload_type(RtpEncoding encoding) noexcept;

/// Whether a stream's frames have the format the receiver expects, from
/// the RTP payload headers alone (before the depayloader makes a frame of
/// them): RFC 2435's width and height for JPEG, RFC 4175's line numbers and
/// offsets for raw (a larger frame has lines or pixels outside the stream,
/// a smaller one ends before its last pixel). A raw frame of another size
/// would otherwise depayload silently into a cropped or half-stale image.
class RtpFormatCheck {
 public:
  explicit RtpFormatCheck(StreamFormat expected);
  /// A frame that is not of the expected format.
  struct Mismatch {
    std::uint32_t rtp_time = 0;
    std::string what;  ///< what the sender streams, e.g. "a 320×240 jpeg frame"
  };
  /// Records a packet's payload as it leaves the jitter buffer (in order).
  /// Returns the verdict on a frame that ended (marker bit, or a new
  /// timestamp after a frame whose marker was lost) and was not of the
  /// expected format; nullopt otherwise.
  std::optional<Mismatch> observe(std::uint32_t rtp_time, bool marker, std::span<const std::uint8_t> payload);

 private:
  /// The verdict on the frame seen so far; `by_marker`: its last packet came.
  std::optional<Mismatch> finish(bool by_marker);
  StreamFormat expected_;
  std::optional<std::uint32_t> frame_;  // the RTP time of the frame being seen
  bool bad_ = false;                    // a packet of it lay outside the expected format
  int width_seen_px_ = 0;               // raw: the frame's extent so far
  int height_seen_px_ = 0;
  bool ended_at_last_pixel_ = false;    // raw: the last segment seen ended at the stream's last pixel
};

/// `send:` of configs/send.yaml: the capture host.
struct SendConfig {
  /// Where frames come from: a recorded sequence replayed in realtime as if
  /// live (`sequence`), or V4L2 cameras (`capture_config`, its `capture:`
  /// section). Exactly one is set.
  std::filesystem::path sequence;
  std::filesystem::path capture_config;
  /// sequence: the ids of its cameras this host sends (in this order:
  /// camera k goes to first_port + 2k); empty = every camera.
  std::vector<std::string> cameras;
  bool loop = false;            ///< sequence: start again at the end
  /// sequence: replay speed, (0, 1]: 1 = the recorded rhythm; 0.25 = a
  /// quarter of it (a 30 fps recording as a 7.5 fps camera, which the
  /// receiving host must then configure as its fps). For measurements on a
  /// machine too loaded to track every frame in time (`bench network`'s
  /// accuracy case); the capture times are the real instants of sending.
  double speed = 1.0;
  /// sequence: a frame this late (milliseconds past its recorded time) is
  /// skipped, as a live camera overruns; 0 = send every frame however late.
  double max_lateness_ms = 66;
  std::uint64_t frames = 0;     ///< frames per camera, 0 = all (live: until stopped)
  std::string receiver_host = "127.0.0.1";  ///< the processing host
  /// Camera k of this host goes to RTP port first_port + 2k, its RTCP to the
  /// next port. [1024, 65000].
  int first_port = 5000;
  int clock_port = 5100;        ///< GstNetTimeProvider of this host's clock (UDP); 0 = serve none
  RtpEncoding encoding = RtpEncoding::kJpeg;
  int jpeg_quality = 90;        ///< [1, 100]
  int mtu_bytes = 1400;         ///< RTP packet size limit, [576, 65000]
  /// Minimum interval between RTCP sender reports, milliseconds (≥ 10): a
  /// restarted sender is mapped to the shared clock after its first report.
  double rtcp_interval_ms = 100;
  /// For tests (a capture host whose clock is off): this host's clock runs
  /// test_clock_offset_ms ahead of CLOCK_MONOTONIC and test_clock_drift_ppm
  /// fast. Both 0 on a real host, whose clock is simply its own.
  double test_clock_offset_ms = 0;
  double test_clock_drift_ppm = 0;
  /// send.retransmission: resending the packets a receiver reports lost
  /// (see the file comment). Off unless the config turns it on.
  struct Retransmission {
    bool enabled = false;
    /// Sent packets kept for resending, milliseconds, [1, 1000]: a request
    /// for an older one goes unanswered. A LAN's requests come within a
    /// few milliseconds; the receiver's jitter latency bounds them anyway.
    double buffer_ms = 100;
    /// Camera k listens for its receiver's RTCP (NACKs and receiver
    /// reports) on UDP port first_feedback_port + k of this host. [1024, 65000].
    int first_feedback_port = 5200;
  } retransmission;

  /// Reads `send:` from `root`; relative paths against the project root.
  static SendConfig from_config(const ConfigNode& root);
};

/// One remote camera as the processing host sees it (pipeline.source.network.cameras[]).
struct RemoteCamera {
  std::string id;             ///< matches the calibration's camera id
  int port = 5000;            ///< RTP port here; RTCP on port + 1
  std::string clock_host;     ///< the capture host serving its clock
  int clock_port = 5100;
  StreamFormat format;
  /// With retransmission: the capture host's UDP port (on clock_host) that
  /// takes this camera's RTCP feedback (send.retransmission.first_feedback_port + k).
  int feedback_port = 0;
};

/// pipeline.source.network: the processing host.
struct ReceiveConfig {
  std::vector<RemoteCamera> cameras;
  /// rtpbin jitter buffer, milliseconds, [0, 1000]: reordering and jitter
  /// this large is absorbed; it adds as much latency. Never seconds.
  double jitter_latency_ms = 20;
  /// No frame for this long: the camera is "retrying" (a camera host gone),
  /// milliseconds, ≥ 1.
  double stall_timeout_ms = 500;
  /// Frames are delivered only while the sender's clock is known this well,
  /// milliseconds, (0, 100]: half the shortest round trip of its clock's
  /// answers (a loaded link or host starting up answers late, and the
  /// offset of a slow answer is uncertain by half its round trip).
  double clock_max_error_ms = 0.5;
  /// network.retransmission: ask the capture hosts to resend lost packets
  /// (see the file comment); every camera's sender must have it on too.
  struct Retransmission {
    bool enabled = false;
    /// After a gap shows, wait this long before asking, milliseconds
    /// [0, 100] (rtpjitterbuffer rtx-delay): time for a reordered packet
    /// to arrive by itself. 0 on a LAN, which does not reorder.
    double request_delay_ms = 0;
    /// Ask again after this long without the packet, milliseconds [0, 1000]
    /// (rtx-retry-timeout); 0: from the measured round trip.
    double retry_timeout_ms = 0;
    /// Least time between two RTCP packets of this host per camera,
    /// milliseconds [1, 1000]: a NACK rides on the next one. AVPF lets one
    /// go early once per such interval, so it must be well inside the
    /// jitter latency; each is ~70 bytes (at 5 ms: ~0.1 Mbit/s a camera).
    double feedback_interval_ms = 5;
  } retransmission;

  /// Reads `network:` below pipeline.source.
  static ReceiveConfig from_config(const ConfigNode& network);
};

/// Publishes frames of one or more cameras as RTP streams to one receiver
/// (see the file comment). push() is thread-safe per camera.
class RtpCameraSender {
 public:
  /// Builds and starts the pipeline; throws Error(kDevice) naming the
  /// element that GStreamer lacks or that fails to start.
  RtpCameraSender(const SendConfig& config, std::vector<StreamFormat> cameras);
  ~RtpCameraSender();
  RtpCameraSender(const RtpCameraSender&) = delete;
  RtpCameraSender& operator=(const RtpCameraSender&) = delete;

  /// This host's clock (offset and drift applied in test builds) at
  /// CLOCK_MONOTONIC instant `monotonic_ns`: stamp frames with it.
  std::int64_t clock_at(std::int64_t monotonic_ns) const;
  /// Sends `bgr` (CV_8UC3 of the camera's size) captured at `capture_ns` on
  /// this host's clock (clock_at of the capture instant), every packet of it
  /// numbered `source` (see SourceFrame). Capture times must differ from
  /// frame to frame of a camera (they tell the frames' packets apart).
  void push(std::size_t camera, const cv::Mat& bgr, std::int64_t capture_ns, SourceFrame source);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/// Counters of a receiver, per camera.
struct ReceiverStats {
  std::uint64_t frames = 0;          ///< delivered to on_frame
  std::uint64_t network_lost = 0;    ///< never arrived or arrived incomplete
  std::uint64_t undecodable = 0;     ///< depayloaded but not a valid frame (decode_depayloaded_frame threw)
  /// Frames of another format than the configured one (a sender
  /// restarted with another resolution or encoding), dropped whole.
  std::uint64_t format_mismatch = 0;
  std::uint64_t unsynced = 0;        ///< arrived while the capture time could not be mapped (no sender report yet, or the clock not within clock_max_error_ms)
  std::uint64_t streams = 0;         ///< sender streams (SSRCs) seen: 1 + reconnections (+ forged ones)
  /// Local CLOCK_MONOTONIC of the first RTP packet after the last silence of
  /// stall_timeout_ms or more: when the sender (re)appeared on the wire. 0: never.
  std::int64_t packets_resumed_ns = 0;
  std::uint64_t rtp_bytes = 0;       ///< RTP payload bytes received (headers included, UDP/IP not), retransmissions included
  std::uint64_t rtx_bytes = 0;       ///< of those, retransmission (RTX) packets'
  std::uint64_t rtx_packets = 0;     ///< retransmission packets received
  std::uint64_t rtx_requests = 0;    ///< packets asked for again (NACKs sent), retries included
};

/// One received frame, on the local clock.
struct ReceivedFrame {
  std::size_t camera = 0;
  std::uint64_t frame_index = 0;     ///< counts this camera's delivered frames
  std::int64_t capture_ns = 0;       ///< capture instant on local CLOCK_MONOTONIC
  std::int64_t sender_capture_ns = 0;///< the same instant on the sender's clock
  std::int64_t arrival_ns = 0;       ///< local CLOCK_MONOTONIC when it was delivered
  /// Its number at the capture host (nullopt: the sender numbers no frames).
  std::optional<SourceFrame> source;
  cv::Mat image;                     ///< BGR, the stream's size
};

/// Receives the configured cameras (see the file comment). Frames are
/// handed to `on_frame` on GStreamer's streaming threads (one per camera)
/// as soon as they are complete: latest-frame semantics are the consumer's.
class RtpCameraReceiver {
 public:
  using OnFrame = std::function<void(ReceivedFrame&&)>;
  /// Starts listening. Throws Error(kDevice) when a port cannot be bound.
  RtpCameraReceiver(const ReceiveConfig& config, OnFrame on_frame);
  ~RtpCameraReceiver();
  RtpCameraReceiver(const RtpCameraReceiver&) = delete;
  RtpCameraReceiver& operator=(const RtpCameraReceiver&) = delete;

  /// Thread-safe snapshot.
  ReceiverStats stats(std::size_t camera) const;
  /// Local CLOCK_MONOTONIC of the camera's last delivered frame (nullopt: none yet).
  std::optional<std::int64_t> last_frame_ns(std::size_t camera) const;
  /// What the camera's sender streams instead of its configured format,
  /// as of its last mismatched frame (e.g. "a 320×240 jpeg frame, the
  /// stream is 160×120 jpeg"); empty when none was ever seen. Thread-safe.
  std::string format_mismatch_reason(std::size_t camera) const;
  /// UDP datagrams the ports received that were not RTP/RTCP of a camera
  /// (garbage), dropped. Thread-safe.
  std::uint64_t rejected_packets() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace facestream::network
