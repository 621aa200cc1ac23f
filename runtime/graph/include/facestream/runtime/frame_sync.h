// Timestamp synchronisation of several cameras' frame streams.
//
// Frames of N cameras arrive independently, each camera in capture order.
// FrameSync groups them into sets: the oldest pending frame is matched with
// the nearest frame of every other live camera within `tolerance_ns`
// (the pipeline uses half a frame period). A frame that no other camera can
// match is dropped and counted ("sync_unmatched"). A camera whose newest frame
// lags the others' frames before their newest by more than `stall_ns` (so a
// gap all cameras share does not count) is declared stalled and the others
// carry on without it; it rejoins with its next frame (frames older than the
// last emitted set are dropped as "sync_stale"). A camera that ended
// (end of stream) is excluded for good.
//
// Plain class, not thread-safe: the runtime calls it from one serial node.
#pragma once

#include <algorithm>
#include <cstdint>
#include <deque>
#include <limits>
#include <optional>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

namespace facestream {

struct FrameSyncStats {
  std::uint64_t sets = 0;
  std::uint64_t unmatched = 0;   ///< frames dropped: no partner within tolerance
  std::uint64_t stale = 0;       ///< frames dropped: older than the last emitted set
  std::uint64_t stalls = 0;      ///< times a camera was declared stalled
};

/// `Frame` must have a `std::int64_t capture_ns` member.
template <typename Frame>
class FrameSync {
 public:
  /// One synchronised set: frames[c] is camera c's frame, or nullopt if that
  /// camera is stalled or ended. `reference_ns` is the oldest member's time.
  struct Set {
    std::int64_t reference_ns = 0;
    std::vector<std::optional<Frame>> frames;
  };

  /// `cameras` ≥ 1; `tolerance_ns` > 0 (half a frame period); `stall_ns` >
  /// tolerance (a few frame periods). Throws std::invalid_argument otherwise.
  FrameSync(std::size_t cameras, std::int64_t tolerance_ns, std::int64_t stall_ns)
      : tolerance_ns_(tolerance_ns), stall_ns_(stall_ns), cams_(cameras) {
    if (cameras == 0) throw std::invalid_argument("FrameSync: need at least one camera");
    if (tolerance_ns <= 0 || stall_ns <= tolerance_ns)
      throw std::invalid_argument("FrameSync: need 0 < tolerance_ns < stall_ns");
  }

  /// Adds camera `camera`'s next frame and returns the sets completed by it
  /// (oldest first). Throws std::invalid_argument for an unknown camera or a
  /// frame older than that camera's previous one.
  std::vector<Set> push(std::size_t camera, Frame frame) {
    check_camera(camera);
    CameraState& cam = cams_[camera];
    if (cam.ended) throw std::invalid_argument("FrameSync: frame after end of stream from camera " + std::to_string(camera));
    if (cam.last_ns && frame.capture_ns < *cam.last_ns)
      throw std::invalid_argument("FrameSync: camera " + std::to_string(camera) + " frames out of order");
    cam.previous_ns = cam.last_ns;
    cam.last_ns = frame.capture_ns;
    if (!first_ns_) first_ns_ = frame.capture_ns;
    if (last_set_ns_ && frame.capture_ns < *last_set_ns_ - tolerance_ns_) {
      ++stats_.stale;
      return {};
    }
    cam.stalled = false;  // a stalled camera rejoins with a current frame
    cam.queue.push_back(std::move(frame));
    return drain(false);
  }

  /// Camera `camera` ended: it is no longer waited for. Returns sets this completes.
  std::vector<Set> end_of_stream(std::size_t camera) {
    check_camera(camera);
    cams_[camera].ended = true;
    return drain(false);
  }

  /// Emits every set that can still be formed from the pending frames as if
  /// all cameras had ended; the rest is counted as unmatched.
  std::vector<Set> flush() {
    for (CameraState& cam : cams_) cam.ended = true;
    return drain(true);
  }

  const FrameSyncStats& stats() const noexcept { return stats_; }
  bool stalled(std::size_t camera) const { return cams_.at(camera).stalled; }

 private:
  struct CameraState {
    std::deque<Frame> queue;
    std::optional<std::int64_t> last_ns;
    std::optional<std::int64_t> previous_ns;  // the frame before last_ns
    bool stalled = false;
    bool ended = false;
  };

  void check_camera(std::size_t camera) const {
    if (camera >= cams_.size())
      throw std::invalid_argument("FrameSync: camera " + std::to_string(camera) + " out of range");
  }

  bool waiting_for(const CameraState& cam) const { return !cam.ended && !cam.stalled; }

  // Forms every set that the pending frames allow. Cameras that ended or
  // stalled and have nothing pending do not take part; a live camera with
  // nothing pending makes the sync wait (unless `flushing`).
  std::vector<Set> drain(bool flushing) {
    std::vector<Set> out;
    for (;;) {
      // How far the slowest camera may lag: behind the newest frame before
      // each camera's newest. After frames every camera lacks (a realtime
      // replay skipped those instants for all of them), the first camera's
      // frame after the gap is far ahead of the others' last ones, which
      // are about to follow; measured from its newest frame, they would be
      // declared stalled and their frame after the gap dropped unmatched.
      // A camera that really stopped is declared stalled one frame later.
      std::int64_t newest = std::numeric_limits<std::int64_t>::min();
      for (const CameraState& cam : cams_)
        if (cam.previous_ns) newest = std::max(newest, *cam.previous_ns);
      bool blocked = false;
      for (CameraState& cam : cams_) {
        if (!waiting_for(cam) || !cam.queue.empty()) continue;
        // Never-seen cameras count from the first frame anywhere.
        const std::int64_t last = cam.last_ns ? *cam.last_ns : first_ns_.value_or(newest);
        if (newest != std::numeric_limits<std::int64_t>::min() && newest - last > stall_ns_) {
          cam.stalled = true;
          ++stats_.stalls;
        } else {
          blocked = true;
        }
      }
      if (blocked && !flushing) return out;
      std::size_t oldest = cams_.size();
      for (std::size_t c = 0; c < cams_.size(); ++c)
        if (!cams_[c].queue.empty() &&
            (oldest == cams_.size() || cams_[c].queue.front().capture_ns < cams_[oldest].queue.front().capture_ns))
          oldest = c;
      if (oldest == cams_.size()) return out;
      const std::int64_t t0 = cams_[oldest].queue.front().capture_ns;
      // Each other camera with pending frames has its nearest candidate at its
      // queue head (the head is >= t0 because f0 is the oldest).
      bool matched = true;
      for (std::size_t c = 0; c < cams_.size(); ++c)
        if (c != oldest && !cams_[c].queue.empty() && cams_[c].queue.front().capture_ns - t0 > tolerance_ns_)
          matched = false;
      if (!matched) {
        cams_[oldest].queue.pop_front();
        ++stats_.unmatched;
        continue;
      }
      Set set;
      set.reference_ns = t0;
      set.frames.resize(cams_.size());
      for (std::size_t c = 0; c < cams_.size(); ++c) {
        if (cams_[c].queue.empty()) continue;
        set.frames[c] = std::move(cams_[c].queue.front());
        cams_[c].queue.pop_front();
      }
      last_set_ns_ = t0;
      ++stats_.sets;
      out.push_back(std::move(set));
    }
  }

  std::int64_t tolerance_ns_;
  std::int64_t stall_ns_;
  std::vector<CameraState> cams_;
  std::optional<std::int64_t> last_set_ns_;
  std::optional<std::int64_t> first_ns_;
  FrameSyncStats stats_;
};

}  // namespace facestream
