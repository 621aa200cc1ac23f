#include <algorithm>
#include <cmath>
#include <deque>
#include <mutex>
#include <utility>

#include <fmt/format.h>
#include <gst/app/gstappsrc.h>
#include <gst/net/gstnettimeprovider.h>
#include <gst/rtp/gstrtcpbuffer.h>
#include <gst/rtp/gstrtpbuffer.h>
#include <gst/rtp/gstrtpdefs.h>
#include <spdlog/spdlog.h>

#include "facestream/core/error.h"
#include "facestream/network/rtp_camera.h"
#include "gst_support.h"

namespace facestream::network {

using detail::make_element;

struct RtpCameraSender::Impl {
  SendConfig config;
  std::vector<StreamFormat> cameras;
  std::int64_t offset_ns = 0;
  detail::ClockPtr clock;
  detail::PipelinePtr pipeline;
  std::vector<GstElement*> sources;  // appsrc per camera (owned by the pipeline)
  GstNetTimeProvider* time_provider = nullptr;
  std::vector<std::mutex> push_mutexes;
  /// Per camera: the frames pushed and not yet payloaded, by presentation
  /// time (the capture instant, which every packet of a frame keeps through
  /// encoder and payloader), so the payloader's packets can be numbered.
  struct Numbering {
    std::mutex mutex;
    std::deque<std::pair<GstClockTime, SourceFrame>> pending;
  };
  std::vector<Numbering> numbering;
  /// Per camera with retransmission: its rtprtxsend (a reference of ours), for the counts.
  std::vector<GstElement*> resenders;
  /// Their bins, made before rtpbin asks for them (request-aux-sender, a C
  /// callback that must not throw); null once handed over.
  std::vector<GstElement*> resender_bins;

  explicit Impl(std::size_t n) : push_mutexes(n), numbering(n) {}
  void build();
  void add_camera(GstElement* rtpbin, std::size_t k);
  /// rtpbin's auxiliary sender for session k: an rtprtxsend keeping the
  /// camera's packets for retransmission.buffer_ms, in a (floating) bin
  /// whose pads rtpbin expects as sink_k / src_k.
  GstElement* make_resender(std::size_t k);
  /// Drops the resender references (and bins never handed over).
  void release_resenders();
  /// A UDP source on camera k's feedback port into its RTP session: the
  /// receiver's NACKs and reports (garbage dropped before rtpbin).
  void add_feedback(GstElement* rtpbin, std::size_t k);
  /// Adds the SourceFrame extension to one RTP packet of camera k (writable).
  void number_packet(std::size_t k, GstBuffer* packet);
};

// Frames the appsrc dropped (leaky) never reach the payloader: their
// entries are older than the packet's and go when it is looked up.
void RtpCameraSender::Impl::number_packet(std::size_t k, GstBuffer* packet) {
  const GstClockTime pts = GST_BUFFER_PTS(packet);
  std::optional<SourceFrame> source;
  {
    Numbering& n = numbering[k];
    std::lock_guard lock(n.mutex);
    while (!n.pending.empty() && n.pending.front().first < pts) n.pending.pop_front();
    if (!n.pending.empty() && n.pending.front().first == pts) source = n.pending.front().second;
  }
  if (!source) return;
  GstRTPBuffer rtp = GST_RTP_BUFFER_INIT;
  if (!gst_rtp_buffer_map(packet, GST_MAP_READWRITE, &rtp)) return;
  const std::array<std::uint8_t, 8> data = encode_source_frame(*source);
  gst_rtp_buffer_add_extension_onebyte_header(&rtp, kSourceFrameExtensionId, data.data(), data.size());
  gst_rtp_buffer_unmap(&rtp);
}

GstElement* RtpCameraSender::Impl::make_resender(std::size_t k) {
  GstElement* rtx = make_element("rtprtxsend", fmt::format("rtxsend{}", k));
  const RtpEncoding encoding = cameras.at(k).encoding;
  GstStructure* map = gst_structure_new_empty("application/x-rtp-pt-map");
  gst_structure_set(map, std::to_string(payload_type(encoding)).c_str(), G_TYPE_UINT,
                    static_cast<guint>(retransmission_payload_type(encoding)), nullptr);
  g_object_set(rtx, "payload-type-map", map, "max-size-time", static_cast<guint>(std::lround(config.retransmission.buffer_ms)),
               "max-size-packets", 0u, nullptr);
  gst_structure_free(map);
  GstElement* bin = gst_bin_new(fmt::format("resender{}", k).c_str());
  gst_bin_add(GST_BIN(bin), rtx);
  for (const char* pad : {"sink", "src"}) {
    GstPad* target = gst_element_get_static_pad(rtx, pad);
    gst_element_add_pad(bin, gst_ghost_pad_new(fmt::format("{}_{}", pad, k).c_str(), target));
    gst_object_unref(target);
  }
  resenders.push_back(GST_ELEMENT(gst_object_ref(rtx)));
  return bin;
}

void RtpCameraSender::Impl::release_resenders() {
  for (GstElement* b : resender_bins)
    if (b) gst_object_unref(gst_object_ref_sink(b));
  resender_bins.clear();
  for (GstElement* r : resenders) gst_object_unref(r);
  resenders.clear();
}

void RtpCameraSender::Impl::add_feedback(GstElement* rtpbin, std::size_t k) {
  const int port = config.retransmission.first_feedback_port + static_cast<int>(k);
  GstElement* src = make_element("udpsrc", fmt::format("feedbacksrc{}", k));
  GstCaps* caps = gst_caps_new_empty_simple("application/x-rtcp");
  g_object_set(src, "port", port, "caps", caps, nullptr);
  gst_caps_unref(caps);
  gst_bin_add(GST_BIN(pipeline.get()), src);
  if (!gst_element_link_pads(src, "src", rtpbin, fmt::format("recv_rtcp_sink_{}", k).c_str()))
    fail(ErrorCode::kDevice, "camera {}: cannot link the feedback port {} to its RTP session", k, port);
  auto drop_invalid_rtcp = [](GstPad*, GstPadProbeInfo* info, gpointer) -> GstPadProbeReturn {
    GstBuffer* b = GST_PAD_PROBE_INFO_BUFFER(info);
    return b && gst_rtcp_buffer_validate_reduced(b) ? GST_PAD_PROBE_OK : GST_PAD_PROBE_DROP;
  };
  GstPad* pad = gst_element_get_static_pad(src, "src");
  gst_pad_add_probe(pad, GST_PAD_PROBE_TYPE_BUFFER, drop_invalid_rtcp, nullptr, nullptr);
  gst_object_unref(pad);
}

void RtpCameraSender::Impl::add_camera(GstElement* rtpbin, std::size_t k) {
  const StreamFormat& f = cameras[k];
  GstElement* bin = pipeline.get();
  GstElement* src = make_element("appsrc", fmt::format("camera{}", k));
  const int fps_num = static_cast<int>(std::lround(f.fps * 1000));
  GstCaps* caps = gst_caps_new_simple("video/x-raw", "format", G_TYPE_STRING, "BGR", "width", G_TYPE_INT, f.width_px,
                                      "height", G_TYPE_INT, f.height_px, "framerate", GST_TYPE_FRACTION, fps_num, 1000,
                                      nullptr);
  // Live, timestamps ours (the capture instants), and never a queue: a
  // network slower than the cameras loses frames here, not seconds later.
  g_object_set(src, "caps", caps, "format", GST_FORMAT_TIME, "is-live", TRUE, "do-timestamp", FALSE, "max-bytes",
               static_cast<guint64>(f.width_px) * static_cast<guint64>(f.height_px) * 3 * 2, "block", FALSE,
               "leaky-type", 2 /* downstream: drop the oldest */, nullptr);
  gst_caps_unref(caps);
  GstElement* pay = nullptr;
  std::vector<GstElement*> chain{src};
  if (f.encoding == RtpEncoding::kJpeg) {
    GstElement* convert = make_element("videoconvert", fmt::format("convert{}", k));
    // RTP/JPEG (RFC 2435) carries YUV 4:2:0 or 4:2:2 JPEG only, not RGB.
    GstElement* yuv = make_element("capsfilter", fmt::format("yuv{}", k));
    GstCaps* i420 = gst_caps_new_simple("video/x-raw", "format", G_TYPE_STRING, "I420", nullptr);
    g_object_set(yuv, "caps", i420, nullptr);
    gst_caps_unref(i420);
    GstElement* enc = make_element("jpegenc", fmt::format("jpegenc{}", k));
    g_object_set(enc, "quality", config.jpeg_quality, nullptr);
    pay = make_element("rtpjpegpay", fmt::format("pay{}", k));
    chain.insert(chain.end(), {convert, yuv, enc, pay});
  } else {
    pay = make_element("rtpvrawpay", fmt::format("pay{}", k));
    chain.push_back(pay);
  }
  // The frame number (added below, after the payloader) must fit in mtu_bytes too.
  g_object_set(pay, "mtu", static_cast<guint>(config.mtu_bytes - kSourceFrameExtensionBytes), "pt",
               static_cast<guint>(payload_type(f.encoding)), nullptr);
  struct Probe {
    Impl* self;
    std::size_t k;
  };
  // Payloaders push single packets or lists of them (rtpjpegpay a frame's
  // packets in one list): each packet gets its frame's number.
  auto number = [](GstPad*, GstPadProbeInfo* info, gpointer data) -> GstPadProbeReturn {
    const auto* p = static_cast<const Probe*>(data);
    if (info->type & GST_PAD_PROBE_TYPE_BUFFER) {
      GstBuffer* b = gst_buffer_make_writable(GST_PAD_PROBE_INFO_BUFFER(info));
      GST_PAD_PROBE_INFO_DATA(info) = b;
      p->self->number_packet(p->k, b);
    } else if (info->type & GST_PAD_PROBE_TYPE_BUFFER_LIST) {
      GstBufferList* list = gst_buffer_list_make_writable(GST_PAD_PROBE_INFO_BUFFER_LIST(info));
      GST_PAD_PROBE_INFO_DATA(info) = list;
      for (guint i = 0; i < gst_buffer_list_length(list); ++i) p->self->number_packet(p->k, gst_buffer_list_get_writable(list, i));
    }
    return GST_PAD_PROBE_OK;
  };
  GstPad* pay_src = gst_element_get_static_pad(pay, "src");
  gst_pad_add_probe(pay_src, static_cast<GstPadProbeType>(GST_PAD_PROBE_TYPE_BUFFER | GST_PAD_PROBE_TYPE_BUFFER_LIST), number,
                    new Probe{this, k}, [](gpointer d) { delete static_cast<Probe*>(d); });
  gst_object_unref(pay_src);
  const int port = config.first_port + 2 * static_cast<int>(k);
  GstElement* rtp_sink = make_element("udpsink", fmt::format("rtpsink{}", k));
  GstElement* rtcp_sink = make_element("udpsink", fmt::format("rtcpsink{}", k));
  g_object_set(rtp_sink, "host", config.receiver_host.c_str(), "port", port, "sync", FALSE, "async", FALSE, nullptr);
  g_object_set(rtcp_sink, "host", config.receiver_host.c_str(), "port", port + 1, "sync", FALSE, "async", FALSE, nullptr);
  for (GstElement* e : chain) gst_bin_add(GST_BIN(bin), e);
  gst_bin_add_many(GST_BIN(bin), rtp_sink, rtcp_sink, nullptr);
  for (std::size_t i = 0; i + 1 < chain.size(); ++i)
    if (!gst_element_link(chain[i], chain[i + 1]))
      fail(ErrorCode::kDevice, "camera {}: cannot link {} to {}", k, GST_OBJECT_NAME(chain[i]), GST_OBJECT_NAME(chain[i + 1]));
  const std::string session = std::to_string(k);
  if (!gst_element_link_pads(pay, "src", rtpbin, ("send_rtp_sink_" + session).c_str()) ||
      !gst_element_link_pads(rtpbin, ("send_rtp_src_" + session).c_str(), rtp_sink, "sink") ||
      !gst_element_link_pads(rtpbin, ("send_rtcp_src_" + session).c_str(), rtcp_sink, "sink"))
    fail(ErrorCode::kDevice, "camera {}: cannot link the RTP session", k);
  // Sender reports often enough that a receiver maps a (re)started stream
  // onto the shared clock within a fraction of a second.
  GObject* internal = nullptr;
  g_signal_emit_by_name(rtpbin, "get-internal-session", static_cast<guint>(k), &internal);
  if (internal) {
    g_object_set(internal, "rtcp-min-interval", static_cast<guint64>(config.rtcp_interval_ms * 1e6), nullptr);
    g_object_unref(internal);
  }
  if (config.retransmission.enabled) add_feedback(rtpbin, k);
  sources.push_back(src);
}

void RtpCameraSender::Impl::build() {
  detail::ensure_gstreamer();
  offset_ns = static_cast<std::int64_t>(std::llround(config.test_clock_offset_ms * 1e6));
  clock = detail::make_host_clock(offset_ns, config.test_clock_drift_ppm);
  pipeline.reset(gst_pipeline_new("facestream-send"));
  gst_object_ref_sink(pipeline.get());
  // Running time = clock time: a frame's presentation time is its capture
  // instant on this host's clock, and so is the NTP time of the reports.
  gst_pipeline_use_clock(GST_PIPELINE(pipeline.get()), clock.get());
  gst_element_set_base_time(pipeline.get(), 0);
  gst_element_set_start_time(pipeline.get(), GST_CLOCK_TIME_NONE);
  GstElement* rtpbin = make_element("rtpbin", "rtpbin");
  g_object_set(rtpbin, "ntp-time-source", 3 /* clock-time */, "rtcp-sync-send-time", FALSE, nullptr);
  if (config.retransmission.enabled) {
    // AVPF: the receiver's NACKs are early feedback (RFC 4585), sent at
    // once instead of at the next regular report.
    g_object_set(rtpbin, "rtp-profile", GST_RTP_PROFILE_AVPF, nullptr);
    for (std::size_t k = 0; k < cameras.size(); ++k) resender_bins.push_back(make_resender(k));
    auto request_aux_sender = [](GstElement*, guint session, gpointer data) -> GstElement* {
      auto& bins = static_cast<Impl*>(data)->resender_bins;
      return session < bins.size() ? std::exchange(bins[session], nullptr) : nullptr;  // rtpbin adds it: ours no more
    };
    g_signal_connect(rtpbin, "request-aux-sender", G_CALLBACK(+request_aux_sender), this);
  }
  gst_bin_add(GST_BIN(pipeline.get()), rtpbin);
  for (std::size_t k = 0; k < cameras.size(); ++k) add_camera(rtpbin, k);
  if (config.clock_port > 0) {
    time_provider = gst_net_time_provider_new(clock.get(), nullptr, config.clock_port);
    if (!time_provider) fail(ErrorCode::kDevice, "cannot serve the clock on UDP port {} (in use?)", config.clock_port);
  }
  detail::set_state_or_fail(pipeline.get(), GST_STATE_PLAYING, fmt::format("the sender to {}", config.receiver_host));
}

RtpCameraSender::RtpCameraSender(const SendConfig& config, std::vector<StreamFormat> cameras)
    : impl_(std::make_unique<Impl>(cameras.size())) {
  impl_->config = config;
  impl_->cameras = std::move(cameras);
  if (impl_->cameras.empty()) fail(ErrorCode::kConfig, "the sender has no camera");
  try {
    impl_->build();
  } catch (...) {
    if (impl_->pipeline) gst_element_set_state(impl_->pipeline.get(), GST_STATE_NULL);
    if (impl_->time_provider) gst_object_unref(impl_->time_provider);
    impl_->release_resenders();
    throw;
  }
  spdlog::info("send: {} camera(s), {} to {} ports {}..{}, clock on port {}", impl_->cameras.size(),
               to_string(config.encoding), config.receiver_host, config.first_port,
               config.first_port + 2 * static_cast<int>(impl_->cameras.size()) - 1, config.clock_port);
  if (config.retransmission.enabled)
    spdlog::info("send: retransmission on: {} ms of packets kept, the receiver's feedback on ports {}..{}",
                 config.retransmission.buffer_ms, config.retransmission.first_feedback_port,
                 config.retransmission.first_feedback_port + static_cast<int>(impl_->cameras.size()) - 1);
}

RtpCameraSender::~RtpCameraSender() {
  for (GstElement* s : impl_->sources) gst_app_src_end_of_stream(GST_APP_SRC(s));
  for (std::size_t k = 0; k < impl_->resenders.size(); ++k) {
    guint requests = 0, resent = 0;
    g_object_get(impl_->resenders[k], "num-rtx-requests", &requests, "num-rtx-packets", &resent, nullptr);
    spdlog::info("send: camera {}: {} packets asked for again, {} resent", k, requests, resent);
  }
  gst_element_set_state(impl_->pipeline.get(), GST_STATE_NULL);
  impl_->release_resenders();
  if (impl_->time_provider) gst_object_unref(impl_->time_provider);
}

std::int64_t RtpCameraSender::clock_at(std::int64_t monotonic_ns) const {
  return detail::host_clock_at(monotonic_ns, impl_->offset_ns, impl_->config.test_clock_drift_ppm);
}

void RtpCameraSender::push(std::size_t camera, const cv::Mat& bgr, std::int64_t capture_ns, SourceFrame source) {
  if (camera >= impl_->cameras.size()) fail(ErrorCode::kInput, "send: camera {} of {}", camera, impl_->cameras.size());
  const StreamFormat& f = impl_->cameras[camera];
  if (bgr.type() != CV_8UC3 || bgr.cols != f.width_px || bgr.rows != f.height_px)
    fail(ErrorCode::kInput, "send: camera {} frame is {}×{} type {}, the stream is {}×{} BGR", camera, bgr.cols, bgr.rows,
         bgr.type(), f.width_px, f.height_px);
  const gsize size = bgr.total() * bgr.elemSize();
  GstBuffer* buffer = gst_buffer_new_allocate(nullptr, size, nullptr);
  GstMapInfo map;
  gst_buffer_map(buffer, &map, GST_MAP_WRITE);
  if (bgr.isContinuous()) {
    std::memcpy(map.data, bgr.data, size);
  } else {
    for (int r = 0; r < bgr.rows; ++r) std::memcpy(map.data + static_cast<std::size_t>(r) * bgr.cols * 3, bgr.ptr(r), bgr.cols * 3);
  }
  gst_buffer_unmap(buffer, &map);
  GST_BUFFER_PTS(buffer) = static_cast<GstClockTime>(capture_ns);
  GST_BUFFER_DURATION(buffer) = static_cast<GstClockTime>(1e9 / f.fps);
  std::lock_guard lock(impl_->push_mutexes[camera]);
  {
    // Bounded: frames the appsrc drops leave entries that the next
    // payloaded packet clears (number_packet); a stalled pipeline keeps
    // only the newest few.
    Impl::Numbering& n = impl_->numbering[camera];
    std::lock_guard numbering_lock(n.mutex);
    if (n.pending.size() >= 16) n.pending.pop_front();
    n.pending.emplace_back(GST_BUFFER_PTS(buffer), source);
  }
  gst_app_src_push_buffer(GST_APP_SRC(impl_->sources[camera]), buffer);  // takes the buffer
}

}  // namespace facestream::network
