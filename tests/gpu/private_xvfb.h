// A private Xvfb for window tests (egl_window_test, image_blitter_test, the
// avatar window test). Header-only: each test binary that opens windows
// includes it once.
#pragma once

#include <signal.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

namespace facestream::test {

/// The first executable named `program` on PATH (/usr/bin:/bin if unset).
inline std::optional<std::filesystem::path> find_in_path(const std::string& program) {
  const char* path = std::getenv("PATH");
  std::stringstream dirs(path ? path : "/usr/bin:/bin");
  for (std::string dir; std::getline(dirs, dir, ':');) {
    const std::filesystem::path candidate = std::filesystem::path(dir) / program;
    if (access(candidate.c_str(), X_OK) == 0) return candidate;
  }
  return std::nullopt;
}

/// An Xvfb server (640×480×24) on a free display number, which it picks and
/// reports through -displayfd; stopped when the object dies. display() is ""
/// if it failed to start. A private server (rather than $DISPLAY) keeps the
/// tests independent of the machine's desktop and of each other.
///
/// The server gets SIGTERM when the thread that created it ends
/// (PR_SET_PDEATHSIG), so a test process that dies abruptly (an abort, a
/// sanitizer halt) takes its Xvfb along instead of leaving an orphan that
/// holds ctest's output pipe open until the ctest timeout. Create it on the
/// test's main thread.
class PrivateXvfb {
 public:
  explicit PrivateXvfb(const std::filesystem::path& binary) {
    int fds[2];
    if (pipe(fds) != 0) return;
    const std::string fd = std::to_string(fds[1]);
    std::vector<std::string> args = {binary.string(), "-displayfd", fd, "-screen", "0", "640x480x24", "-nolisten",
                                     "tcp"};
    std::vector<char*> argv;
    for (auto& a : args) argv.push_back(a.data());
    argv.push_back(nullptr);
    const pid_t parent = getpid();
    pid_ = fork();
    if (pid_ == 0) {
      // Child: only async-signal-safe calls until exec.
      if (prctl(PR_SET_PDEATHSIG, SIGTERM) != 0 || getppid() != parent) _exit(127);  // parent already gone
      close(fds[0]);
      execv(binary.c_str(), argv.data());
      _exit(127);
    }
    close(fds[1]);
    std::string number;
    char c;
    while (pid_ > 0 && read(fds[0], &c, 1) == 1 && c != '\n') number += c;
    close(fds[0]);
    if (!number.empty()) display_ = ":" + number;
  }
  ~PrivateXvfb() {
    if (pid_ > 0) {
      kill(pid_, SIGTERM);
      waitpid(pid_, nullptr, 0);
    }
  }
  PrivateXvfb(const PrivateXvfb&) = delete;
  PrivateXvfb& operator=(const PrivateXvfb&) = delete;
  const std::string& display() const { return display_; }

 private:
  pid_t pid_ = -1;
  std::string display_;
};

}  // namespace facestream::test
