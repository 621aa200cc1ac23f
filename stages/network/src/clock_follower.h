// Following a capture host's clock (internal to the receiver).
#pragma once

#include <atomic>
#include <cstdint>
#include <deque>
#include <mutex>
#include <optional>
#include <string>
#include <thread>

namespace facestream::network::detail {

/// Estimates (remote clock − local CLOCK_MONOTONIC) for one
/// GstNetTimeProvider, by polling it with GStreamer's net time packets
/// every `poll_ms` on a thread of its own.
///
/// Why not GstNetClientClock: its calibration is a regression over its
/// whole observation window, which after the first seconds can carry a rate
/// error of ~1e-3 (measured: mapped capture times 1.1–1.6 ms off and
/// growing, over loopback). Here each answer gives an offset at the middle of
/// its round trip; the answers with the shortest round trips (least queueing)
/// are kept, and with two seconds of them a straight line (offset and drift)
/// is fitted, before that the shortest one's offset is used. A 100 ppm drift moves
/// the offset by 0.2 ms in those two seconds.
class ClockFollower {
 public:
  ClockFollower(std::string host, int port, int poll_ms = 100);
  ~ClockFollower();
  ClockFollower(const ClockFollower&) = delete;
  ClockFollower& operator=(const ClockFollower&) = delete;

  struct Estimate {
    std::int64_t offset_ns;       ///< remote − local
    std::int64_t uncertainty_ns;  ///< half the shortest round trip it rests on: the error bound of an offset
  };
  /// remote − local at local instant `local_ns`; nullopt before the first
  /// answer. Thread-safe.
  std::optional<Estimate> offset_at(std::int64_t local_ns) const;
  const std::string& endpoint() const noexcept { return endpoint_; }

 private:
  struct Sample {
    std::int64_t local_mid_ns;
    std::int64_t offset_ns;
    std::int64_t round_trip_ns;
  };
  void loop();

  std::string host_;
  int port_;
  int poll_ms_;
  std::string endpoint_;
  mutable std::mutex mutex_;
  std::deque<Sample> samples_;
  std::atomic<bool> quit_{false};
  std::thread thread_;
};

}  // namespace facestream::network::detail
