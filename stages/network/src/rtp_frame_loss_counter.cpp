#include <algorithm>
#include <cmath>

#include "facestream/network/rtp_camera.h"

namespace facestream::network {
namespace {

constexpr std::size_t kDamagedRemembered = 16;  // frames: far more than a jitter buffer holds

}  // namespace

RtpFrameLossCounter::RtpFrameLossCounter(std::uint32_t ticks_per_frame) : ticks_per_frame_(std::max(1u, ticks_per_frame)) {}

void RtpFrameLossCounter::reset() {
  last_.reset();
  damaged_.clear();
}

bool RtpFrameLossCounter::damaged(std::uint32_t rtp_time) const {
  return std::find(damaged_.begin(), damaged_.end(), rtp_time) != damaged_.end();
}

void RtpFrameLossCounter::mark_damaged(std::uint32_t rtp_time) {
  if (damaged(rtp_time)) return;
  if (damaged_.size() == kDamagedRemembered) damaged_.erase(damaged_.begin());
  damaged_.push_back(rtp_time);
  ++lost_frames_;
}

std::uint32_t RtpFrameLossCounter::observe(const Packet& packet) {
  const std::uint64_t before = lost_frames_;
  if (last_) {
    const auto step = static_cast<std::uint16_t>(packet.sequence - last_->sequence);  // mod 2^16
    // 0 (a duplicate) and steps past half the range (late, reordered
    // packets the jitter buffer let through) carry no news of a loss.
    if (step > 1 && step < 0x8000) {
      if (packet.rtp_time == last_->rtp_time) {
        mark_damaged(packet.rtp_time);  // the gap lies inside one frame
      } else {
        if (!last_->marker) mark_damaged(last_->rtp_time);     // its tail is gone
        if (!packet.frame_start) mark_damaged(packet.rtp_time);  // its head is gone
        // Frames whose every packet fell into the gap: the timestamp
        // distance in frame periods, less the two frames at its ends.
        const auto distance = static_cast<std::int32_t>(packet.rtp_time - last_->rtp_time);
        if (distance > 0) {
          const auto periods = static_cast<std::int64_t>(std::llround(static_cast<double>(distance) / ticks_per_frame_));
          if (periods > 1) lost_frames_ += static_cast<std::uint64_t>(periods - 1);
        }
      }
    }
  }
  if (!last_ || static_cast<std::uint16_t>(packet.sequence - last_->sequence) < 0x8000) last_ = packet;
  return static_cast<std::uint32_t>(lost_frames_ - before);
}

}  // namespace facestream::network
