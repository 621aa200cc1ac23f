// What both in-VM driver tests (capture_vm_test, record_vm_test) assume of
// the guest tools/vivid-vm boots: two vivid capture devices, the first one
// faulted by the tests, the second left healthy beside it.
#pragma once

#include <string>

#include "facestream/capture/v4l2_camera.h"
#include "facestream/capture/v4l2_controls.h"

namespace facestream::capture::vm {

inline constexpr const char* kFaultyDevice = "/dev/video0";
inline constexpr const char* kHealthyDevice = "/dev/video1";

/// A YUYV 320×180 camera on `device` at `fps`. The back-off (300 ms, ×2 up
/// to 1.2 s) is long enough that the healthy camera provably delivers frames
/// while the faulty one is down and short enough to keep a run brief; the
/// stall timeout (3 s) is generous because TCG emulation is slow, so only a
/// real stall takes that long.
inline V4l2Camera::Config vivid_camera(const std::string& id, const std::string& device, double fps) {
  V4l2Camera::Config c;
  c.id = id;
  c.device = device;
  c.formats = {PixelFormat::kYuyv};
  c.width_px = 320;
  c.height_px = 180;
  c.fps = fps;
  c.buffer_count = 4;
  c.poll_timeout_ms = 100;
  c.stall_timeout_ms = 3000;
  c.retry_backoff_min_ms = 300;
  c.retry_backoff_max_ms = 1200;
  c.retry_backoff_factor = 2.0;
  return c;
}

/// Both devices back to a clean state: no on-screen text (a picture
/// identical frame to frame), no dropped buffers.
inline void reset_vivid_controls() {
  for (const char* device : {kFaultyDevice, kHealthyDevice}) {
    set_control_menu(device, "OSD Text Mode", "None");
    set_control(device, "Percentage of Dropped Buffers", 0);
  }
}

}  // namespace facestream::capture::vm
