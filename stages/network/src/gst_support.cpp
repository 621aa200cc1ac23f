#include "gst_support.h"

#include <gio/gio.h>

#include <cmath>
#include <mutex>

#include "facestream/core/clock.h"
#include "facestream/core/error.h"

namespace facestream::network::detail {
namespace {

// A GstSystemClock whose internal time is host_clock_at(CLOCK_MONOTONIC):
// waits (RTCP timers) and the network time provider then all see the one
// clock the frames are stamped with.
struct HostClock {
  GstSystemClock parent;
  std::int64_t offset_ns;
  double drift_ppm;
};
struct HostClockClass {
  GstSystemClockClass parent_class;
};

GType host_clock_get_type();
G_DEFINE_TYPE(HostClock, host_clock, GST_TYPE_SYSTEM_CLOCK)

GstClockTime host_clock_internal_time(GstClock* clock) {
  const auto* self = reinterpret_cast<HostClock*>(clock);
  return static_cast<GstClockTime>(host_clock_at(monotonic_now_ns(), self->offset_ns, self->drift_ppm));
}

void host_clock_class_init(HostClockClass* klass) {
  reinterpret_cast<GstClockClass*>(klass)->get_internal_time = host_clock_internal_time;
}

void host_clock_init(HostClock* self) {
  self->offset_ns = 0;
  self->drift_ppm = 0;
}

const char* package_of(const std::string& factory) {
  if (factory == "srtsink" || factory == "srtsrc") return "gstreamer1.0-plugins-bad";
  if (factory == "appsrc" || factory == "appsink" || factory == "videoconvert") return "gstreamer1.0-plugins-base";
  return "gstreamer1.0-plugins-good";
}

}  // namespace

void ensure_gstreamer() {
  static std::once_flag once;  // gst_init itself is process-wide; this only guards the call
  std::call_once(once, [] {
    gst_init(nullptr, nullptr);
    // Register GIO's socket types here, on one thread, before any clock
    // follower or pipeline thread exists: GLib 2.74 deadlocks when two
    // threads register them at once (one in g_once_init_enter for
    // GSocketAddress, the other in g_type_add_interface_static under the
    // type lock; seen with a ClockFollower's resolve() beside udpsrc's class
    // init under ASan).
    g_type_ensure(G_TYPE_SOCKET_ADDRESS);
    g_type_ensure(G_TYPE_INET_ADDRESS);
    g_type_ensure(G_TYPE_INET_SOCKET_ADDRESS);
    g_type_ensure(G_TYPE_SOCKET);
    g_type_ensure(G_TYPE_RESOLVER);
  });
}

GstElement* make_element(const char* factory, const std::string& name) {
  GstElement* e = gst_element_factory_make(factory, name.c_str());
  if (!e)
    fail(ErrorCode::kDevice, "GStreamer element '{}' is missing (install the Debian package {})", factory,
         package_of(factory));
  return e;
}

std::int64_t host_clock_at(std::int64_t monotonic_ns, std::int64_t offset_ns, double drift_ppm) {
  return offset_ns + monotonic_ns + static_cast<std::int64_t>(std::llround(static_cast<double>(monotonic_ns) * drift_ppm * 1e-6));
}

ClockPtr make_host_clock(std::int64_t offset_ns, double drift_ppm) {
  auto* clock = reinterpret_cast<HostClock*>(g_object_new(host_clock_get_type(), "clock-type", GST_CLOCK_TYPE_MONOTONIC, nullptr));
  clock->offset_ns = offset_ns;
  clock->drift_ppm = drift_ppm;
  gst_object_ref_sink(clock);
  return ClockPtr(reinterpret_cast<GstClock*>(clock));
}

void set_state_or_fail(GstElement* pipeline, GstState state, const std::string& what) {
  // Sockets are bound synchronously (NULL → READY), so a port in use fails
  // here; a live pipeline then completes its change asynchronously (a
  // receiver prerolls only once a sender is there): no waiting for it.
  if (gst_element_set_state(pipeline, state) != GST_STATE_CHANGE_FAILURE) return;
  std::string message = "no message on the bus";
  GstBus* bus = gst_element_get_bus(pipeline);
  while (GstMessage* m = gst_bus_pop_filtered(bus, GST_MESSAGE_ERROR)) {
    GError* error = nullptr;
    gst_message_parse_error(m, &error, nullptr);
    message = fmt::format("{}: {}", GST_OBJECT_NAME(GST_MESSAGE_SRC(m)), error ? error->message : "?");
    if (error) g_error_free(error);
    gst_message_unref(m);
    break;
  }
  gst_object_unref(bus);
  gst_element_set_state(pipeline, GST_STATE_NULL);
  fail(ErrorCode::kDevice, "{} cannot start ({})", what, message);
}

}  // namespace facestream::network::detail
