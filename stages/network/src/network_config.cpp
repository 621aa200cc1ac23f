#include <fmt/format.h>

#include "facestream/core/data_root.h"
#include "facestream/network/rtp_camera.h"

namespace facestream::network {
namespace {

const ValueRange kPortRange = ValueRange::closed(1024, 65000);

void read_encoding(const ConfigNode& node, RtpEncoding& out) {
  node.read_enum("encoding", out, {{"raw", RtpEncoding::kRaw}, {"jpeg", RtpEncoding::kJpeg}});
}

}  // namespace

SendConfig SendConfig::from_config(const ConfigNode& root) {
  SendConfig c;
  const ConfigNode s = root.child("send");
  const ConfigNode src = s.child("source");
  src.read("sequence", c.sequence);
  src.read("capture_config", c.capture_config);
  if (c.sequence.empty() == c.capture_config.empty())
    src.fail("sequence", "set exactly one of sequence (a recording replayed as live cameras) and capture_config (V4L2)");
  if (!c.sequence.empty()) c.sequence = resolve_project_path(c.sequence);
  if (!c.capture_config.empty()) c.capture_config = resolve_project_path(c.capture_config);
  src.read("cameras", c.cameras);
  if (!c.cameras.empty() && c.sequence.empty()) src.fail("cameras", "selects cameras of a sequence; capture_config lists its own");
  src.read("loop", c.loop);
  src.read_in_range("speed", c.speed, ValueRange::open_closed(0, 1));
  if (c.speed != 1.0 && c.sequence.empty()) src.fail("speed", "slows a replayed sequence; V4L2 cameras run at their own rate");
  src.read("frames", c.frames);
  src.read_in_range("max_lateness_ms", c.max_lateness_ms, ValueRange::at_least(0));
  s.read("receiver_host", c.receiver_host);
  if (c.receiver_host.empty()) s.fail("receiver_host", "must name the processing host");
  s.read_in_range("first_port", c.first_port, kPortRange);
  s.read_in_range("clock_port", c.clock_port, ValueRange::closed(0, 65000));
  read_encoding(s, c.encoding);
  s.read_in_range("jpeg_quality", c.jpeg_quality, ValueRange::closed(1, 100));
  s.read_in_range("mtu_bytes", c.mtu_bytes, ValueRange::closed(576, 65000));
  s.read_in_range("rtcp_interval_ms", c.rtcp_interval_ms, ValueRange::at_least(10));
  s.read_in_range("test_clock_offset_ms", c.test_clock_offset_ms, ValueRange::closed(-1e6, 1e6));
  s.read_in_range("test_clock_drift_ppm", c.test_clock_drift_ppm, ValueRange::closed(-1e4, 1e4));
  if (s.has("retransmission")) {
    const ConfigNode r = s.child("retransmission");
    r.read("enabled", c.retransmission.enabled);
    r.read_in_range("buffer_ms", c.retransmission.buffer_ms, ValueRange::closed(1, 1000));
    r.read_in_range("first_feedback_port", c.retransmission.first_feedback_port, kPortRange);
  }
  s.reject_unknown_keys();
  return c;
}

ReceiveConfig ReceiveConfig::from_config(const ConfigNode& network) {
  ReceiveConfig c;
  network.read_in_range("jitter_latency_ms", c.jitter_latency_ms, ValueRange::closed(0, 1000));
  network.read_in_range("stall_timeout_ms", c.stall_timeout_ms, ValueRange::at_least(1));
  network.read_in_range("clock_max_error_ms", c.clock_max_error_ms, ValueRange::open_closed(0, 100));
  if (network.has("retransmission")) {
    const ConfigNode r = network.child("retransmission");
    r.read("enabled", c.retransmission.enabled);
    r.read_in_range("request_delay_ms", c.retransmission.request_delay_ms, ValueRange::closed(0, 100));
    r.read_in_range("retry_timeout_ms", c.retransmission.retry_timeout_ms, ValueRange::closed(0, 1000));
    r.read_in_range("feedback_interval_ms", c.retransmission.feedback_interval_ms, ValueRange::closed(1, 1000));
  }
  // Defaults every camera takes unless it says otherwise.
  StreamFormat format;
  read_encoding(network, format.encoding);
  network.read_in_range("width_px", format.width_px, ValueRange::closed(16, 8192));
  network.read_in_range("height_px", format.height_px, ValueRange::closed(16, 8192));
  network.read_in_range("fps", format.fps, ValueRange::open_closed(0, 1000));
  for (const ConfigNode& k : network.children("cameras")) {
    RemoteCamera cam;
    cam.format = format;
    k.require("id", cam.id);
    k.require("port", cam.port);
    if (!kPortRange.contains(cam.port)) k.fail("port", fmt::format("must be in {}, got {}", kPortRange.describe(), cam.port));
    k.require("clock_host", cam.clock_host);
    k.read_in_range("clock_port", cam.clock_port, kPortRange);
    if (k.has("feedback_port")) k.read_in_range("feedback_port", cam.feedback_port, kPortRange);
    if (c.retransmission.enabled && !k.has("feedback_port"))
      k.fail("feedback_port", "is needed with retransmission.enabled: the capture host's port for this camera's "
                              "RTCP feedback (its send.retransmission.first_feedback_port + the camera's index there)");
    read_encoding(k, cam.format.encoding);
    k.read_in_range("width_px", cam.format.width_px, ValueRange::closed(16, 8192));
    k.read_in_range("height_px", cam.format.height_px, ValueRange::closed(16, 8192));
    k.read_in_range("fps", cam.format.fps, ValueRange::open_closed(0, 1000));
    for (const RemoteCamera& other : c.cameras) {
      if (other.id == cam.id) k.fail("id", fmt::format("camera '{}' is listed twice", cam.id));
      if (std::abs(other.port - cam.port) < 2)
        k.fail("port", fmt::format("ports {} and {} overlap (each camera takes its port and the next, for RTCP)", other.port, cam.port));
    }
    c.cameras.push_back(cam);
  }
  if (c.cameras.empty()) network.fail("cameras", "lists no camera");
  return c;
}

}  // namespace facestream::network
