#include <algorithm>
#include <cmath>
#include <map>
#include <mutex>
#include <utility>

#include <fmt/format.h>
#include <gst/app/gstappsink.h>
#include <gst/rtp/gstrtcpbuffer.h>
#include <gst/rtp/gstrtpbuffer.h>
#include <gst/rtp/gstrtpdefs.h>
#include <spdlog/spdlog.h>

#include "facestream/core/clock.h"
#include "facestream/core/error.h"
#include "facestream/network/rtp_camera.h"
#include "clock_follower.h"
#include "gst_support.h"

namespace facestream::network {
namespace {

using detail::make_element;

constexpr std::size_t kFramesRemembered = 8;    // RTP time → sender time pairs kept per stream
constexpr std::size_t kStreamsRemembered = 4;   // SSRCs followed per camera

/// RFC 4175 (raw): the first line header after the extended sequence
/// number says line 0, offset 0. RFC 2435 (JPEG): fragment offset 0.
bool payload_starts_frame(RtpEncoding encoding, const std::uint8_t* payload, std::size_t size) {
  if (encoding == RtpEncoding::kRaw) {
    if (size < 8) return false;
    const unsigned line = ((payload[4] & 0x7Fu) << 8) | payload[5];
    const unsigned offset = ((payload[6] & 0x7Fu) << 8) | payload[7];
    return line == 0 && offset == 0;
  }
  if (size < 4) return false;
  return payload[1] == 0 && payload[2] == 0 && payload[3] == 0;
}

GstCaps* rtp_caps(const StreamFormat& f) {
  if (f.encoding == RtpEncoding::kJpeg)
    return gst_caps_new_simple("application/x-rtp", "media", G_TYPE_STRING, "video", "clock-rate", G_TYPE_INT, 90000,
                               "encoding-name", G_TYPE_STRING, "JPEG", "payload", G_TYPE_INT, int{payload_type(f.encoding)}, nullptr);
  const std::string w = std::to_string(f.width_px), h = std::to_string(f.height_px);
  return gst_caps_new_simple("application/x-rtp", "media", G_TYPE_STRING, "video", "clock-rate", G_TYPE_INT, 90000,
                             "encoding-name", G_TYPE_STRING, "RAW", "payload", G_TYPE_INT, int{payload_type(f.encoding)}, "sampling",
                             G_TYPE_STRING, "BGR", "depth", G_TYPE_STRING, "8", "width", G_TYPE_STRING, w.c_str(),
                             "height", G_TYPE_STRING, h.c_str(), nullptr);
}

}  // namespace

struct RtpCameraReceiver::Impl {
  struct Channel {
    RemoteCamera camera;
    std::size_t index = 0;
    const detail::ClockFollower* clock = nullptr;  // the sender's clock (owned by Impl::clocks)
    GstElement* funnel = nullptr;
    Impl* owner = nullptr;
    /// One sender stream (SSRC): a restarted sender is a new one, and
    /// packets of a stale or forged SSRC never disturb the live one's count.
    struct Stream {
      std::uint32_t ssrc = 0;
      RtpFrameLossCounter loss;
      RtpFormatCheck format;
      struct Frame {
        std::uint32_t rtp_time = 0;
        std::int64_t sender_ns = 0;         // its capture time on the sender's clock
        std::optional<SourceFrame> source;  // its number at the sender (the packets' extension)
      };
      std::vector<Frame> recent;  // the last few frames' packets seen
    };
    mutable std::mutex mutex;   // the fields below: the probe and the sink run on different streaming threads
    std::vector<Stream> streams;                // the last few SSRCs seen, newest last
    std::vector<std::int64_t> damaged_ns;       // sender capture times of damaged frames
    std::vector<std::int64_t> mismatched_ns;    // sender capture times of frames of another format
    std::string mismatch_reason;                // the last one's
    ReceiverStats stats;
    std::optional<std::int64_t> last_frame_ns;
    std::optional<std::int64_t> last_packet_ns;
    /// With retransmission (else null): its rtprtxreceive (a reference of
    /// ours; its payload type is then let through), and the bin holding it
    /// until rtpbin asks for it (request-aux-receiver, a C callback that
    /// must not throw).
    GstElement* rerequester = nullptr;
    GstElement* rerequester_bin = nullptr;
    GObject* session = nullptr;  // its RTPSession (a reference of ours), for the NACK count

    explicit Channel(const RemoteCamera& c) : camera(c) {}
    ~Channel() {
      if (rerequester_bin) gst_object_unref(gst_object_ref_sink(rerequester_bin));
      if (rerequester) gst_object_unref(rerequester);
      if (session) g_object_unref(session);
    }
    Channel(const Channel&) = delete;
    Channel& operator=(const Channel&) = delete;
    std::uint32_t ticks_per_frame() const { return static_cast<std::uint32_t>(std::lround(90000.0 / camera.format.fps)); }
  };

  ReceiveConfig config;
  OnFrame on_frame;
  GstCaps* ntp_caps = nullptr;
  detail::PipelinePtr pipeline;
  std::map<std::string, std::unique_ptr<detail::ClockFollower>> clocks;  // "host:port" → its follower
  std::vector<std::unique_ptr<Channel>> channels;
  std::atomic<std::uint64_t> rejected{0};

  void build();
  void add_channel(GstElement* rtpbin, Channel& ch);
  /// Channel ch's rtpbin auxiliary receiver: an rtprtxreceive turning its
  /// camera's RTX packets back into the packets they resend, in a bin with
  /// the pads rtpbin expects (sink_k / src_k).
  void make_rerequester(Channel& ch);
  /// Sends channel ch's RTCP (receiver reports, NACKs) to its capture host's feedback port.
  void add_feedback(GstElement* rtpbin, Channel& ch);
  /// A new jitter buffer (a sender stream): retransmission requests on, as configured.
  void configure_jitterbuffer(GstElement* jitterbuffer) const;
  GstPadProbeReturn on_rtp_packet(Channel& ch, GstBuffer* buffer);
  void on_sample(Channel& ch, GstSample* sample);
  /// `retransmission`: an RTX packet (counted in rtx_bytes too).
  void note_packet(Channel& ch, std::size_t bytes, bool retransmission = false);
  void note_mismatch(Channel& ch, const Channel::Stream& stream, const RtpFormatCheck::Mismatch& m);
  void note_foreign_encoding(Channel& ch, std::uint8_t pt, bool marker);
  std::optional<std::int64_t> sender_time(GstBuffer* buffer) const;
};

std::optional<std::int64_t> RtpCameraReceiver::Impl::sender_time(GstBuffer* buffer) const {
  GstReferenceTimestampMeta* meta = gst_buffer_get_reference_timestamp_meta(buffer, ntp_caps);
  if (!meta) return std::nullopt;
  return static_cast<std::int64_t>(meta->timestamp);
}

// An RTP packet of ours on the port: the first after a silence of
// stall_timeout_ms is the sender's return.
void RtpCameraReceiver::Impl::note_packet(Channel& ch, std::size_t bytes, bool retransmission) {
  const std::int64_t now = monotonic_now_ns();
  std::lock_guard lock(ch.mutex);
  ch.stats.rtp_bytes += bytes;
  if (retransmission) {
    ch.stats.rtx_bytes += bytes;
    ++ch.stats.rtx_packets;
  }
  if (!ch.last_packet_ns || static_cast<double>(now - *ch.last_packet_ns) > config.stall_timeout_ms * 1e6)
    ch.stats.packets_resumed_ns = now;
  ch.last_packet_ns = now;
}

// RTP of the other encoding than the camera's (its payload type): the
// sender's config disagrees with ours. Counted once per frame (its marker
// packet), dropped before rtpbin.
void RtpCameraReceiver::Impl::note_foreign_encoding(Channel& ch, std::uint8_t pt, bool marker) {
  note_packet(ch, 0);
  if (!marker) return;
  const RtpEncoding sent = pt == payload_type(RtpEncoding::kJpeg) ? RtpEncoding::kJpeg : RtpEncoding::kRaw;
  const std::string what = fmt::format("{} frames (RTP payload type {}), the stream is {}", to_string(sent), pt,
                                       to_string(ch.camera.format.encoding));
  std::lock_guard lock(ch.mutex);
  ++ch.stats.format_mismatch;
  if (ch.mismatch_reason != what)
    spdlog::warn("network camera {}: the sender streams {}; its frames are dropped (format_mismatch)", ch.camera.id, what);
  ch.mismatch_reason = what;
}

// Packets leaving the jitter buffer, in order: sequence gaps are frames lost.
GstPadProbeReturn RtpCameraReceiver::Impl::on_rtp_packet(Channel& ch, GstBuffer* buffer) {
  GstRTPBuffer rtp = GST_RTP_BUFFER_INIT;
  if (!gst_rtp_buffer_map(buffer, GST_MAP_READ, &rtp)) return GST_PAD_PROBE_DROP;
  RtpFrameLossCounter::Packet p;
  p.sequence = gst_rtp_buffer_get_seq(&rtp);
  p.rtp_time = gst_rtp_buffer_get_timestamp(&rtp);
  p.marker = gst_rtp_buffer_get_marker(&rtp);
  const std::span payload(static_cast<const std::uint8_t*>(gst_rtp_buffer_get_payload(&rtp)), gst_rtp_buffer_get_payload_len(&rtp));
  p.frame_start = payload_starts_frame(ch.camera.format.encoding, payload.data(), payload.size());
  const std::uint32_t ssrc = gst_rtp_buffer_get_ssrc(&rtp);
  const std::optional<std::int64_t> at = sender_time(buffer);
  std::optional<SourceFrame> source;
  gpointer ext = nullptr;
  guint ext_size = 0;
  if (gst_rtp_buffer_get_extension_onebyte_header(&rtp, kSourceFrameExtensionId, 0, &ext, &ext_size))
    source = decode_source_frame({static_cast<const std::uint8_t*>(ext), ext_size});
  std::lock_guard lock(ch.mutex);
  auto stream = std::find_if(ch.streams.begin(), ch.streams.end(), [&](const Channel::Stream& s) { return s.ssrc == ssrc; });
  if (stream == ch.streams.end()) {  // a (re)started sender: a new numbering
    if (!ch.streams.empty()) spdlog::info("network camera {}: new stream (SSRC {:08x})", ch.camera.id, ssrc);
    if (ch.streams.size() == kStreamsRemembered) ch.streams.erase(ch.streams.begin());
    ch.streams.push_back({ssrc, RtpFrameLossCounter(ch.ticks_per_frame()), RtpFormatCheck(ch.camera.format), {}});
    stream = ch.streams.end() - 1;
    ++ch.stats.streams;
  }
  auto& recent = stream->recent;
  if (at && (recent.empty() || recent.back().rtp_time != p.rtp_time)) {
    if (recent.size() == kFramesRemembered) recent.erase(recent.begin());
    recent.push_back({p.rtp_time, *at, source});
  } else if (!recent.empty() && recent.back().rtp_time == p.rtp_time && !recent.back().source) {
    recent.back().source = source;
  }
  ch.stats.network_lost += stream->loss.observe(p);
  const std::optional<RtpFormatCheck::Mismatch> mismatch = stream->format.observe(p.rtp_time, p.marker, payload);
  gst_rtp_buffer_unmap(&rtp);
  if (mismatch) note_mismatch(ch, *stream, *mismatch);
  for (const Channel::Stream::Frame& r : recent)
    if (stream->loss.damaged(r.rtp_time) && std::find(ch.damaged_ns.begin(), ch.damaged_ns.end(), r.sender_ns) == ch.damaged_ns.end()) {
      if (ch.damaged_ns.size() == kFramesRemembered) ch.damaged_ns.erase(ch.damaged_ns.begin());
      ch.damaged_ns.push_back(r.sender_ns);
    }
  return GST_PAD_PROBE_OK;
}

// A frame of another format than the camera's: counted once, and its
// depayloaded output (cropped or half-stale for raw, another size for JPEG)
// dropped in on_sample. Called with ch.mutex held.
void RtpCameraReceiver::Impl::note_mismatch(Channel& ch, const Channel::Stream& stream, const RtpFormatCheck::Mismatch& m) {
  ++ch.stats.format_mismatch;
  if (ch.mismatch_reason != m.what)
    spdlog::warn("network camera {}: the sender streams {}; its frames are dropped (format_mismatch)", ch.camera.id, m.what);
  ch.mismatch_reason = m.what;
  for (const Channel::Stream::Frame& r : stream.recent)
    if (r.rtp_time == m.rtp_time) {
      if (ch.mismatched_ns.size() == kFramesRemembered) ch.mismatched_ns.erase(ch.mismatched_ns.begin());
      ch.mismatched_ns.push_back(r.sender_ns);
    }
}

void RtpCameraReceiver::Impl::on_sample(Channel& ch, GstSample* sample) {
  GstBuffer* buffer = gst_sample_get_buffer(sample);
  const std::optional<std::int64_t> sender_ns = buffer ? sender_time(buffer) : std::nullopt;
  const std::int64_t local_now = monotonic_now_ns();
  const std::optional<detail::ClockFollower::Estimate> offset = ch.clock->offset_at(local_now);
  {
    std::lock_guard lock(ch.mutex);
    if (sender_ns && std::find(ch.mismatched_ns.begin(), ch.mismatched_ns.end(), *sender_ns) != ch.mismatched_ns.end())
      return;  // counted as format_mismatch
    if (!sender_ns || !offset || static_cast<double>(offset->uncertainty_ns) > config.clock_max_error_ms * 1e6) {
      ++ch.stats.unsynced;  // no sender report yet, or the sender's clock not yet followed
      return;
    }
    if (std::find(ch.damaged_ns.begin(), ch.damaged_ns.end(), *sender_ns) != ch.damaged_ns.end()) return;  // counted lost
  }
  ReceivedFrame f;
  f.camera = ch.index;
  f.sender_capture_ns = *sender_ns;
  {
    // Its packets went through on_rtp_packet just before (same stream:
    // newest last), where their frame number was read.
    std::lock_guard lock(ch.mutex);
    for (auto s = ch.streams.rbegin(); s != ch.streams.rend() && !f.source; ++s)
      for (const Channel::Stream::Frame& r : s->recent)
        if (r.sender_ns == *sender_ns) f.source = r.source;
  }
  // The sender's clock minus ours, now: it maps the capture instant onto
  // CLOCK_MONOTONIC (estimated per frame, so a drift is followed).
  f.capture_ns = *sender_ns - offset->offset_ns;
  GstMapInfo map;
  if (!gst_buffer_map(buffer, &map, GST_MAP_READ)) return;
  try {
    f.image = decode_depayloaded_frame({map.data, map.size}, ch.camera.format, ch.camera.id);
  } catch (const Error& e) {
    gst_buffer_unmap(buffer, &map);
    std::lock_guard lock(ch.mutex);
    ++ch.stats.undecodable;
    spdlog::debug("{}", e.what());
    return;
  }
  gst_buffer_unmap(buffer, &map);
  f.arrival_ns = monotonic_now_ns();
  {
    std::lock_guard lock(ch.mutex);
    f.frame_index = ch.stats.frames++;
    ch.last_frame_ns = f.arrival_ns;
  }
  on_frame(std::move(f));
}

void RtpCameraReceiver::Impl::make_rerequester(Channel& ch) {
  const std::size_t k = ch.index;
  GstElement* rtx = make_element("rtprtxreceive", fmt::format("rtxreceive{}", k));
  const RtpEncoding encoding = ch.camera.format.encoding;
  GstStructure* map = gst_structure_new_empty("application/x-rtp-pt-map");
  gst_structure_set(map, std::to_string(payload_type(encoding)).c_str(), G_TYPE_UINT,
                    static_cast<guint>(retransmission_payload_type(encoding)), nullptr);
  g_object_set(rtx, "payload-type-map", map, nullptr);
  gst_structure_free(map);
  ch.rerequester_bin = gst_bin_new(fmt::format("rerequester{}", k).c_str());
  gst_bin_add(GST_BIN(ch.rerequester_bin), rtx);
  for (const char* pad : {"sink", "src"}) {
    GstPad* target = gst_element_get_static_pad(rtx, pad);
    gst_element_add_pad(ch.rerequester_bin, gst_ghost_pad_new(fmt::format("{}_{}", pad, k).c_str(), target));
    gst_object_unref(target);
  }
  ch.rerequester = GST_ELEMENT(gst_object_ref(rtx));
}

void RtpCameraReceiver::Impl::add_feedback(GstElement* rtpbin, Channel& ch) {
  // RTCP as often as feedback_interval_ms: the default interval, from the
  // session's bandwidth, was 0.2-0.7 s, and AVPF allows one early packet
  // per interval, so all but the first NACK of each interval expired
  // before they went out. The receivers' RTCP bandwidth is set so high
  // that the minimum interval is what binds: from the bandwidth, with the
  // average RTCP size of a raw stream's session, it came out at 28 ms
  // (1.6 Mbit/s set) where the JPEG camera's was at the 5 ms minimum.
  // A new stream's first intervals are still GStreamer's start-up ones
  // (0.5-0.7 s): retransmission takes hold about a second after a sender
  // (re)starts.
  g_signal_emit_by_name(rtpbin, "get-internal-session", static_cast<guint>(ch.index), &ch.session);
  if (ch.session) {
    constexpr gint kUnboundRtcpBitsPerS = 1'000'000'000;
    g_object_set(ch.session, "rtcp-min-interval", static_cast<guint64>(config.retransmission.feedback_interval_ms * 1e6),
                 "rtcp-rr-bandwidth", kUnboundRtcpBitsPerS, nullptr);
  }
  GstElement* sink = make_element("udpsink", fmt::format("feedbacksink{}", ch.index));
  g_object_set(sink, "host", ch.camera.clock_host.c_str(), "port", ch.camera.feedback_port, "sync", FALSE, "async", FALSE, nullptr);
  gst_bin_add(GST_BIN(pipeline.get()), sink);
  if (!gst_element_link_pads(rtpbin, fmt::format("send_rtcp_src_{}", ch.index).c_str(), sink, "sink"))
    fail(ErrorCode::kDevice, "network camera {}: cannot link its RTCP feedback to {}:{}", ch.camera.id, ch.camera.clock_host,
         ch.camera.feedback_port);
}

void RtpCameraReceiver::Impl::configure_jitterbuffer(GstElement* jitterbuffer) const {
  const ReceiveConfig::Retransmission& r = config.retransmission;
  // rtx-next-seqnum off: it would ask for the packet after each frame's
  // last one before the next frame exists (a camera's packets come in one
  // burst a frame period apart); a gap, which the next packet shows, is
  // what asks.
  g_object_set(jitterbuffer, "do-retransmission", TRUE, "rtx-next-seqnum", FALSE, "rtx-delay",
               static_cast<gint>(std::lround(r.request_delay_ms)), "rtx-retry-timeout",
               r.retry_timeout_ms > 0 ? static_cast<gint>(std::lround(r.retry_timeout_ms)) : -1, nullptr);
}

void RtpCameraReceiver::Impl::add_channel(GstElement* rtpbin, Channel& ch) {
  GstElement* bin = pipeline.get();
  const std::size_t k = ch.index;
  const RemoteCamera& cam = ch.camera;
  GstElement* rtp_src = make_element("udpsrc", fmt::format("rtpsrc{}", k));
  GstElement* rtcp_src = make_element("udpsrc", fmt::format("rtcpsrc{}", k));
  GstCaps* caps = rtp_caps(cam.format);
  // The socket buffer holds two raw frames (a 640×480 frame is ~660
  // packets in one burst), no more: a bigger one is a queue of old video
  // when this host falls behind (16 MiB held 0.6 s of raw 640×480).
  const int two_frames = std::max(1 << 20, 2 * cam.format.width_px * cam.format.height_px * 3);
  g_object_set(rtp_src, "port", cam.port, "caps", caps, "buffer-size", two_frames, nullptr);
  gst_caps_unref(caps);
  GstCaps* rtcp_caps = gst_caps_new_empty_simple("application/x-rtcp");
  g_object_set(rtcp_src, "port", cam.port + 1, "caps", rtcp_caps, nullptr);
  gst_caps_unref(rtcp_caps);
  ch.funnel = make_element("funnel", fmt::format("funnel{}", k));
  GstElement* depay = make_element(cam.format.encoding == RtpEncoding::kJpeg ? "rtpjpegdepay" : "rtpvrawdepay",
                                   fmt::format("depay{}", k));
  GstElement* sink = make_element("appsink", fmt::format("sink{}", k));
  // async off: a camera whose host never starts never prerolls its sink,
  // and that must not hold the whole pipeline (every other camera) in PAUSED.
  g_object_set(sink, "sync", FALSE, "async", FALSE, "max-buffers", 2u, "drop", TRUE, "emit-signals", FALSE, nullptr);
  gst_bin_add_many(GST_BIN(bin), rtp_src, rtcp_src, ch.funnel, depay, sink, nullptr);
  const std::string session = std::to_string(k);
  if (!gst_element_link_pads(rtp_src, "src", rtpbin, ("recv_rtp_sink_" + session).c_str()) ||
      !gst_element_link_pads(rtcp_src, "src", rtpbin, ("recv_rtcp_sink_" + session).c_str()) ||
      !gst_element_link_many(ch.funnel, depay, sink, nullptr))
    fail(ErrorCode::kDevice, "network camera {}: cannot link the receiving pipeline", cam.id);
  // Garbage on the ports is dropped and counted before rtpbin sees it.
  auto drop_invalid_rtp = [](GstPad*, GstPadProbeInfo* info, gpointer data) -> GstPadProbeReturn {
    auto* c = static_cast<Channel*>(data);
    GstBuffer* b = GST_PAD_PROBE_INFO_BUFFER(info);
    GstRTPBuffer rtp = GST_RTP_BUFFER_INIT;
    if (b && gst_rtp_buffer_map(b, GST_MAP_READ, &rtp)) {
      const std::uint8_t pt = gst_rtp_buffer_get_payload_type(&rtp);
      const bool marker = gst_rtp_buffer_get_marker(&rtp);
      gst_rtp_buffer_unmap(&rtp);
      const RtpEncoding expected = c->camera.format.encoding;
      if (pt == payload_type(expected)) {
        c->owner->note_packet(*c, gst_buffer_get_size(b));
        return GST_PAD_PROBE_OK;
      }
      if (c->rerequester && pt == retransmission_payload_type(expected)) {
        c->owner->note_packet(*c, gst_buffer_get_size(b), true);
        return GST_PAD_PROBE_OK;
      }
      if (pt == payload_type(expected == RtpEncoding::kJpeg ? RtpEncoding::kRaw : RtpEncoding::kJpeg)) {
        c->owner->note_foreign_encoding(*c, pt, marker);  // a sender of the other encoding: not garbage
        return GST_PAD_PROBE_DROP;
      }
    }
    c->owner->rejected.fetch_add(1, std::memory_order_relaxed);
    return GST_PAD_PROBE_DROP;
  };
  auto drop_invalid_rtcp = [](GstPad*, GstPadProbeInfo* info, gpointer data) -> GstPadProbeReturn {
    GstBuffer* b = GST_PAD_PROBE_INFO_BUFFER(info);
    if (b && gst_rtcp_buffer_validate_reduced(b)) return GST_PAD_PROBE_OK;
    static_cast<Impl*>(data)->rejected.fetch_add(1, std::memory_order_relaxed);
    return GST_PAD_PROBE_DROP;
  };
  auto on_packet = [](GstPad*, GstPadProbeInfo* info, gpointer data) -> GstPadProbeReturn {
    auto* c = static_cast<Channel*>(data);
    GstBuffer* b = GST_PAD_PROBE_INFO_BUFFER(info);
    return b ? c->owner->on_rtp_packet(*c, b) : GST_PAD_PROBE_OK;
  };
  GstPad* pad = gst_element_get_static_pad(rtp_src, "src");
  gst_pad_add_probe(pad, GST_PAD_PROBE_TYPE_BUFFER, drop_invalid_rtp, &ch, nullptr);
  gst_object_unref(pad);
  pad = gst_element_get_static_pad(rtcp_src, "src");
  gst_pad_add_probe(pad, GST_PAD_PROBE_TYPE_BUFFER, drop_invalid_rtcp, this, nullptr);
  gst_object_unref(pad);
  pad = gst_element_get_static_pad(depay, "sink");
  gst_pad_add_probe(pad, GST_PAD_PROBE_TYPE_BUFFER, on_packet, &ch, nullptr);
  gst_object_unref(pad);
  GstAppSinkCallbacks callbacks{};
  callbacks.new_sample = [](GstAppSink* s, gpointer data) -> GstFlowReturn {
    auto* c = static_cast<Channel*>(data);
    if (GstSample* sample = gst_app_sink_pull_sample(s)) {
      c->owner->on_sample(*c, sample);
      gst_sample_unref(sample);
    }
    return GST_FLOW_OK;
  };
  gst_app_sink_set_callbacks(GST_APP_SINK(sink), &callbacks, &ch, nullptr);
  if (config.retransmission.enabled) add_feedback(rtpbin, ch);
}

void RtpCameraReceiver::Impl::build() {
  detail::ensure_gstreamer();
  ntp_caps = gst_caps_from_string("timestamp/x-ntp");
  pipeline.reset(gst_pipeline_new("facestream-receive"));
  gst_object_ref_sink(pipeline.get());
  GstElement* rtpbin = make_element("rtpbin", "rtpbin");
  // The jitter buffer holds a packet until its latency has passed, stamps
  // every frame with its capture instant on the sender's clock (from the
  // sender reports), and never holds more than its latency
  // (drop-on-latency): a host that falls behind loses frames (counted as
  // network_lost) instead of queueing video. Without it, four raw 640×480
  // cameras on an overloaded host queued 0.4-0.8 s; with it, a raw frame's
  // burst on a loaded host loses 1-10 % of frames (netns test, load 9 on 2 cores).
  g_object_set(rtpbin, "latency", static_cast<guint>(std::lround(config.jitter_latency_ms)), "drop-on-latency", TRUE,
               "add-reference-timestamp-meta", TRUE, nullptr);
  if (config.retransmission.enabled) {
    // AVPF: a NACK goes out at once (RFC 4585 early feedback), not at the
    // next regular receiver report.
    g_object_set(rtpbin, "rtp-profile", GST_RTP_PROFILE_AVPF, "do-retransmission", TRUE, nullptr);
    auto request_aux_receiver = [](GstElement*, guint session, gpointer data) -> GstElement* {
      auto& all = static_cast<Impl*>(data)->channels;
      return session < all.size() ? std::exchange(all[session]->rerequester_bin, nullptr) : nullptr;  // rtpbin adds it
    };
    auto new_jitterbuffer = [](GstElement*, GstElement* jitterbuffer, guint, guint, gpointer data) {
      static_cast<const Impl*>(data)->configure_jitterbuffer(jitterbuffer);
    };
    g_signal_connect(rtpbin, "request-aux-receiver", G_CALLBACK(+request_aux_receiver), this);
    g_signal_connect(rtpbin, "new-jitterbuffer", G_CALLBACK(+new_jitterbuffer), this);
  }
  gst_bin_add(GST_BIN(pipeline.get()), rtpbin);
  for (std::size_t k = 0; k < config.cameras.size(); ++k) {
    auto ch = std::make_unique<Channel>(config.cameras[k]);
    ch->index = k;
    ch->owner = this;
    if (config.retransmission.enabled) make_rerequester(*ch);
    const std::string endpoint = fmt::format("{}:{}", ch->camera.clock_host, ch->camera.clock_port);
    auto& clock = clocks[endpoint];
    if (!clock) clock = std::make_unique<detail::ClockFollower>(ch->camera.clock_host, ch->camera.clock_port);
    ch->clock = clock.get();
    // Listed before its pads are asked for: rtpbin asks for its auxiliary receiver then.
    Channel& added = *channels.emplace_back(std::move(ch));
    add_channel(rtpbin, added);
  }
  // rtpbin adds a source pad per sender stream (SSRC) of a session: each
  // goes into the session's funnel, so a restarted sender (a new SSRC)
  // feeds the same depayloader.
  auto on_pad_added = [](GstElement*, GstPad* pad, gpointer data) {
    auto* self = static_cast<Impl*>(data);
    unsigned session = 0, ssrc = 0, pt = 0;
    const gchar* name = GST_PAD_NAME(pad);
    if (std::sscanf(name, "recv_rtp_src_%u_%u_%u", &session, &ssrc, &pt) != 3 || session >= self->channels.size()) return;
    GstPad* sink = gst_element_request_pad_simple(self->channels[session]->funnel, "sink_%u");
    if (gst_pad_link(pad, sink) != GST_PAD_LINK_OK) spdlog::warn("network: cannot link {}", name);
    gst_object_unref(sink);
  };
  auto on_pad_removed = [](GstElement*, GstPad* pad, gpointer data) {
    auto* self = static_cast<Impl*>(data);
    unsigned session = 0, ssrc = 0, pt = 0;
    if (std::sscanf(GST_PAD_NAME(pad), "recv_rtp_src_%u_%u_%u", &session, &ssrc, &pt) != 3 || session >= self->channels.size()) return;
    if (GstPad* peer = gst_pad_get_peer(pad)) {
      gst_pad_unlink(pad, peer);
      gst_element_release_request_pad(self->channels[session]->funnel, peer);
      gst_object_unref(peer);
    }
  };
  g_signal_connect(rtpbin, "pad-added", G_CALLBACK(+on_pad_added), this);
  g_signal_connect(rtpbin, "pad-removed", G_CALLBACK(+on_pad_removed), this);
  detail::set_state_or_fail(pipeline.get(), GST_STATE_PLAYING, "the network receiver");
}

RtpCameraReceiver::RtpCameraReceiver(const ReceiveConfig& config, OnFrame on_frame) : impl_(std::make_unique<Impl>()) {
  impl_->config = config;
  impl_->on_frame = std::move(on_frame);
  try {
    impl_->build();
  } catch (...) {
    if (impl_->pipeline) gst_element_set_state(impl_->pipeline.get(), GST_STATE_NULL);
    if (impl_->ntp_caps) gst_caps_unref(impl_->ntp_caps);
    throw;
  }
}

RtpCameraReceiver::~RtpCameraReceiver() {
  gst_element_set_state(impl_->pipeline.get(), GST_STATE_NULL);
  impl_->pipeline.reset();
  impl_->clocks.clear();
  if (impl_->ntp_caps) gst_caps_unref(impl_->ntp_caps);
}

ReceiverStats RtpCameraReceiver::stats(std::size_t camera) const {
  const auto& ch = *impl_->channels.at(camera);
  guint requests = 0;
  if (ch.session) {
    GstStructure* st = nullptr;
    g_object_get(ch.session, "stats", &st, nullptr);
    if (st) {
      gst_structure_get_uint(st, "sent-nack-count", &requests);
      gst_structure_free(st);
    }
  }
  std::lock_guard lock(ch.mutex);
  ReceiverStats s = ch.stats;
  s.rtx_requests = requests;
  return s;
}

std::optional<std::int64_t> RtpCameraReceiver::last_frame_ns(std::size_t camera) const {
  const auto& ch = *impl_->channels.at(camera);
  std::lock_guard lock(ch.mutex);
  return ch.last_frame_ns;
}

std::string RtpCameraReceiver::format_mismatch_reason(std::size_t camera) const {
  const auto& ch = *impl_->channels.at(camera);
  std::lock_guard lock(ch.mutex);
  return ch.mismatch_reason;
}

std::uint64_t RtpCameraReceiver::rejected_packets() const { return impl_->rejected.load(std::memory_order_relaxed); }

}  // namespace facestream::network
