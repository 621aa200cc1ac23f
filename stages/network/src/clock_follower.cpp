#include "clock_follower.h"
#include "gst_support.h"

#include <algorithm>
#include <vector>

#include <fmt/format.h>
#include <gio/gio.h>
#include <gst/net/gstnettimepacket.h>
#include <spdlog/spdlog.h>

#include "facestream/core/clock.h"

namespace facestream::network::detail {
namespace {

constexpr std::size_t kWindow = 64;                   // answers kept (6.4 s at 100 ms)
constexpr std::int64_t kFitSpanNs = 2'000'000'000;    // fit a drift only over this much time or more
constexpr std::int64_t kMaxRoundTripNs = 200'000'000; // an answer slower than this says little

GSocketAddress* resolve(const std::string& host, int port) {
  if (GInetAddress* ip = g_inet_address_new_from_string(host.c_str())) {
    GSocketAddress* a = g_inet_socket_address_new(ip, static_cast<guint16>(port));
    g_object_unref(ip);
    return a;
  }
  GResolver* resolver = g_resolver_get_default();
  GList* ips = g_resolver_lookup_by_name(resolver, host.c_str(), nullptr, nullptr);
  g_object_unref(resolver);
  if (!ips) return nullptr;
  GSocketAddress* a = g_inet_socket_address_new(G_INET_ADDRESS(ips->data), static_cast<guint16>(port));
  g_resolver_free_addresses(ips);
  return a;
}

}  // namespace

ClockFollower::ClockFollower(std::string host, int port, int poll_ms)
    : host_(std::move(host)), port_(port), poll_ms_(poll_ms), endpoint_(fmt::format("{}:{}", host_, port_)) {
  ensure_gstreamer();  // GIO's types registered before this thread starts (gst_support.cpp says why)
  thread_ = std::thread([this] { loop(); });
}

ClockFollower::~ClockFollower() {
  quit_ = true;
  thread_.join();
}

void ClockFollower::loop() {
  GSocketAddress* remote = nullptr;
  GSocket* socket = nullptr;
  while (!quit_ && !socket) {
    remote = resolve(host_, port_);
    if (remote) socket = g_socket_new(g_socket_address_get_family(remote), G_SOCKET_TYPE_DATAGRAM, G_SOCKET_PROTOCOL_UDP, nullptr);
    if (!socket) {
      if (remote) g_object_unref(remote);
      remote = nullptr;
      spdlog::warn("network clock {}: cannot resolve or open a socket; retrying", endpoint_);
      std::this_thread::sleep_for(std::chrono::seconds(1));
    }
  }
  while (!quit_) {
    GstNetTimePacket* request = gst_net_time_packet_new(nullptr);
    request->local_time = static_cast<GstClockTime>(monotonic_now_ns());
    gst_net_time_packet_send(request, socket, remote, nullptr);  // a host that is down: no answer, try again
    gst_net_time_packet_free(request);
    const std::int64_t deadline = monotonic_now_ns() + static_cast<std::int64_t>(poll_ms_) * 1'000'000;
    // Answers (this one or late ones of earlier requests) until the next poll.
    for (std::int64_t now = monotonic_now_ns(); !quit_ && now < deadline; now = monotonic_now_ns()) {
      if (!g_socket_condition_timed_wait(socket, G_IO_IN, (deadline - now) / 1000, nullptr, nullptr)) break;
      GstNetTimePacket* answer = gst_net_time_packet_receive(socket, nullptr, nullptr);
      const std::int64_t received = monotonic_now_ns();
      if (!answer) continue;
      const auto sent = static_cast<std::int64_t>(answer->local_time);
      const auto remote_ns = static_cast<std::int64_t>(answer->remote_time);
      gst_net_time_packet_free(answer);
      const std::int64_t round_trip = received - sent;
      if (round_trip < 0 || round_trip > kMaxRoundTripNs) continue;
      std::lock_guard lock(mutex_);
      if (samples_.size() == kWindow) samples_.pop_front();
      samples_.push_back({sent + round_trip / 2, remote_ns - (sent + round_trip / 2), round_trip});
    }
  }
  g_object_unref(socket);
  g_object_unref(remote);
}

std::optional<ClockFollower::Estimate> ClockFollower::offset_at(std::int64_t local_ns) const {
  std::vector<Sample> kept;
  {
    std::lock_guard lock(mutex_);
    if (samples_.empty()) return std::nullopt;
    // The answers with round trips within 2× the shortest (+ 50 µs):
    // queueing only ever lengthens a round trip and skews its middle.
    std::int64_t shortest = samples_.front().round_trip_ns;
    for (const Sample& s : samples_) shortest = std::min(shortest, s.round_trip_ns);
    for (const Sample& s : samples_)
      if (s.round_trip_ns <= 2 * shortest + 50'000) kept.push_back(s);
  }
  const std::int64_t span = kept.back().local_mid_ns - kept.front().local_mid_ns;
  const Sample& best = *std::min_element(kept.begin(), kept.end(), [](const Sample& a, const Sample& b) {
    return a.round_trip_ns < b.round_trip_ns;
  });
  // Too short a baseline for a drift: the answer with the shortest round trip.
  if (kept.size() < 8 || span < kFitSpanNs) return Estimate{best.offset_ns, best.round_trip_ns / 2};
  // offset = a + b·(t − t0), least squares, in doubles relative to the first sample.
  const double t0 = static_cast<double>(kept.front().local_mid_ns), o0 = static_cast<double>(kept.front().offset_ns);
  double st = 0, so = 0, stt = 0, sto = 0;
  for (const Sample& s : kept) {
    const double t = static_cast<double>(s.local_mid_ns) - t0, o = static_cast<double>(s.offset_ns) - o0;
    st += t;
    so += o;
    stt += t * t;
    sto += t * o;
  }
  const double n = static_cast<double>(kept.size());
  const double b = (n * sto - st * so) / (n * stt - st * st);
  const double a = (so - b * st) / n;
  return Estimate{static_cast<std::int64_t>(o0 + a + b * (static_cast<double>(local_ns) - t0)), best.round_trip_ns / 2};
}

}  // namespace facestream::network::detail
