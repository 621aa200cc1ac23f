// GStreamer plumbing shared by the sender and the receiver (internal).
#pragma once

#include <cstdint>
#include <memory>
#include <string>

#include <gst/gst.h>

namespace facestream::network::detail {

/// gst_init once per process (thread-safe; GStreamer itself keeps the
/// registry process-wide, the one piece of global state we cannot avoid).
void ensure_gstreamer();

/// gst_element_factory_make, or Error(kDevice) naming the element and the
/// Debian package that ships it.
GstElement* make_element(const char* factory, const std::string& name);

/// Owns a GstObject reference.
struct GstObjectUnref {
  void operator()(gpointer object) const { if (object) gst_object_unref(object); }
};
using PipelinePtr = std::unique_ptr<GstElement, GstObjectUnref>;
using ClockPtr = std::unique_ptr<GstClock, GstObjectUnref>;

/// A system clock reading offset_ns + (1 + drift_ppm·1e-6)·CLOCK_MONOTONIC:
/// a capture host whose clock is off (tests), or CLOCK_MONOTONIC itself.
ClockPtr make_host_clock(std::int64_t offset_ns, double drift_ppm);
/// That clock's reading at CLOCK_MONOTONIC instant `monotonic_ns`.
std::int64_t host_clock_at(std::int64_t monotonic_ns, std::int64_t offset_ns, double drift_ppm);

/// Sets the pipeline to `state` (a live one completes asynchronously); Error(kDevice) with the
/// first error message on the bus when it fails.
void set_state_or_fail(GstElement* pipeline, GstState state, const std::string& what);

}  // namespace facestream::network::detail
