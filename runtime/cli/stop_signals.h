// Ctrl-C for long-running commands (run, avatar, record, calibrate, bench
// pipeline): SIGINT or SIGTERM sets a stop flag that the command's loops poll,
// so the work in flight finishes and every file is closed cleanly.
#pragma once

#include <atomic>

namespace facestream::cli {

/// Installs a SIGINT and SIGTERM handler for its lifetime and restores the
/// previous handlers when destroyed. Not nestable: one per process at a time
/// (the CLI runs one command).
class ScopedStopSignals {
 public:
  /// Clears the stop flag, then installs the handlers.
  ScopedStopSignals();
  ~ScopedStopSignals();
  ScopedStopSignals(const ScopedStopSignals&) = delete;
  ScopedStopSignals& operator=(const ScopedStopSignals&) = delete;

  /// Becomes true when SIGINT or SIGTERM arrives. Valid for the whole
  /// process (it has static storage: a signal handler can reach nothing
  /// else), so it may be handed to code that outlives this object.
  const std::atomic<bool>& flag() const noexcept;
  /// flag().load().
  bool stop_requested() const noexcept;
};

}  // namespace facestream::cli
