#include "facestream/network/netns_lab.h"

#include <fcntl.h>
#include <sched.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>

#include <fmt/format.h>

#include "facestream/core/clock.h"

extern char** environ;

namespace facestream::network {
namespace {

int run_quiet(const std::string& command) { return std::system((command + " >/dev/null 2>&1").c_str()); }

}  // namespace

std::string iproute2_ip() {
  const char* ip = std::getenv("FACESTREAM_IP");
  return ip && *ip ? ip : "ip";
}

std::string NetnsLab::receiver_address(std::size_t k) { return fmt::format("10.77.{}.1", k); }
std::string NetnsLab::sender_address(std::size_t k) { return fmt::format("10.77.{}.2", k); }

bool NetnsLab::create(std::size_t hosts, std::string& why) {
  if (geteuid() != 0) return why = "not root: network namespaces need CAP_SYS_ADMIN", false;
  const std::string ip = iproute2_ip();
  if (run_quiet(ip + " -V") != 0) return why = "the ip command (iproute2) is missing", false;
  const std::string tag = std::to_string(getpid());
  rx_ = "fsrx" + tag;
  if (run_quiet(ip + " netns add " + rx_) != 0) return why = "ip netns add failed (no network namespaces here)", false;
  created_ = true;
  std::vector<std::string> steps{ip + " -n " + rx_ + " link set lo up"};
  for (std::size_t k = 0; k < hosts; ++k) {
    tx_.push_back(fmt::format("fstx{}_{}", k, tag));
    const std::string& tx = tx_.back();
    steps.push_back(ip + " netns add " + tx);
    steps.push_back(fmt::format("{} -n {} link set lo up", ip, tx));
    steps.push_back(fmt::format("{} -n {} link add v{} type veth peer name p{} netns {}", ip, rx_, k, k, tx));
    steps.push_back(fmt::format("{} -n {} addr add {}/24 dev v{}", ip, rx_, receiver_address(k), k));
    steps.push_back(fmt::format("{} -n {} addr add {}/24 dev p{}", ip, tx, sender_address(k), k));
    steps.push_back(fmt::format("{} -n {} link set v{} up", ip, rx_, k));
    steps.push_back(fmt::format("{} -n {} link set p{} up", ip, tx, k));
  }
  for (const std::string& s : steps)
    if (run_quiet(s) != 0) return why = "setting up the namespaces failed at: " + s, false;
  return true;
}

bool enter_netns(const std::string& name) {
  const int fd = open(("/run/netns/" + name).c_str(), O_RDONLY);
  const bool ok = fd >= 0 && setns(fd, CLONE_NEWNET) == 0;
  if (fd >= 0) close(fd);
  return ok;
}

bool NetnsLab::enter_receiver() {
  if (home_ns_ < 0) home_ns_ = open("/proc/self/ns/net", O_RDONLY);
  return enter_netns(rx_);
}

void NetnsLab::leave_receiver() {
  if (home_ns_ < 0) return;
  setns(home_ns_, CLONE_NEWNET);
  close(home_ns_);
  home_ns_ = -1;
}

NetnsLab::~NetnsLab() {
  leave_receiver();
  if (!created_) return;
  run_quiet(iproute2_ip() + " netns del " + rx_);
  for (const std::string& t : tx_) run_quiet(iproute2_ip() + " netns del " + t);
}

SenderProcess::SenderProcess(const std::string& netns, const std::filesystem::path& facestream_binary,
                             const std::filesystem::path& config) {
  std::vector<std::string> args{iproute2_ip(), "netns", "exec", netns, facestream_binary.string(), "--log-level", "warn", "send",
                                config.string()};
  std::vector<char*> argv;
  for (std::string& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  started_ns_ = monotonic_now_ns();
  // `ip netns exec` execs the command itself: pid_ is the sender's own.
  if (posix_spawnp(&pid_, args[0].c_str(), nullptr, nullptr, argv.data(), environ) != 0) pid_ = -1;
}

SenderProcess::~SenderProcess() { kill(SIGTERM); }

void SenderProcess::kill(int signal) {
  if (pid_ <= 0) return;
  ::kill(pid_, signal);
  int status = 0;
  waitpid(pid_, &status, 0);
  pid_ = -1;
}

}  // namespace facestream::network
