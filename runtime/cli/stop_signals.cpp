#include "stop_signals.h"

#include <csignal>

namespace facestream::cli {
namespace {

// The one piece of process-wide state in the CLI: a signal handler can only
// reach a lock-free atomic with static storage.
std::atomic<bool> g_stop_requested{false};
static_assert(std::atomic<bool>::is_always_lock_free);

extern "C" void on_stop_signal(int) { g_stop_requested.store(true); }

struct sigaction g_previous_int {};
struct sigaction g_previous_term {};

}  // namespace

ScopedStopSignals::ScopedStopSignals() {
  g_stop_requested.store(false);
  struct sigaction sa {};
  sa.sa_handler = on_stop_signal;
  sigemptyset(&sa.sa_mask);
  sigaction(SIGINT, &sa, &g_previous_int);
  sigaction(SIGTERM, &sa, &g_previous_term);
}

ScopedStopSignals::~ScopedStopSignals() {
  sigaction(SIGINT, &g_previous_int, nullptr);
  sigaction(SIGTERM, &g_previous_term, nullptr);
}

const std::atomic<bool>& ScopedStopSignals::flag() const noexcept { return g_stop_requested; }

bool ScopedStopSignals::stop_requested() const noexcept { return g_stop_requested.load(); }

}  // namespace facestream::cli
