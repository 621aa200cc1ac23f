#include "facestream/network/netns_lab.h"

#include <fcntl.h>
#include <sched.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>

#include <fmt/format.h>

#include "facestream/core/clock.h"

extern char** environ;

namespace facestream::network {
namespace {

int run_quiet(const std::string& command) { return std::system((command + " >/dev/null 2>&1").c_str()); }

constexpr const char* kLossTable = "facestream_loss";

/// The first number after `key` in `text`, 0 when absent.
std::uint64_t number_after(const std::string& text, const std::string& key) {
  const std::size_t at = text.find(key);
  return at == std::string::npos ? 0 : std::strtoull(text.c_str() + at + key.size(), nullptr, 10);
}

/// stdout of `command`.
std::string output_of(const std::string& command) {
  std::string out;
  if (FILE* p = popen((command + " 2>/dev/null").c_str(), "r")) {
    char buf[512];
    while (std::size_t n = std::fread(buf, 1, sizeof buf, p)) out.append(buf, n);
    pclose(p);
  }
  return out;
}

}  // namespace

std::string nftables_nft() {
  const char* nft = std::getenv("FACESTREAM_NFT");
  return nft && *nft ? nft : "nft";
}

bool NetnsLab::set_receiver_loss(double percent, std::string& why) {
  if (!created_) return why = "no namespaces", false;
  if (!(percent >= 0 && percent <= 100)) return why = fmt::format("loss {} % is outside [0, 100]", percent), false;
  const std::string in_rx = iproute2_ip() + " netns exec " + rx_ + " " + nftables_nft();
  if (loss_table_) {
    run_quiet(fmt::format("{} delete table inet {}", in_rx, kLossTable));
    loss_table_ = false;
  }
  if (percent == 0) return true;
  // Two rules: one counts every UDP datagram, the next drops a random
  // `percent` of them (numgen draws per packet, 1 in 10000 steps).
  const long per_10000 = std::lround(percent * 100);
  const std::string rules = fmt::format(
      "add table inet {0}\nadd chain inet {0} input {{ type filter hook input priority 0; policy accept; }}\n"
      "add rule inet {0} input meta l4proto udp counter\n"
      "add rule inet {0} input meta l4proto udp numgen random mod 10000 < {1} counter drop\n",
      kLossTable, per_10000);
  if (run_quiet(fmt::format("printf '{}' | {} -f -", rules, in_rx)) != 0)
    return why = fmt::format("`{} -f -` in {} failed (nftables missing, or the kernel has no nf_tables)", nftables_nft(), rx_),
           false;
  loss_table_ = true;
  return true;
}

std::uint64_t NetnsLab::receiver_dropped_datagrams() const {
  if (!loss_table_) return 0;
  const std::string rules = output_of(fmt::format("{} netns exec {} {} list table inet {}", iproute2_ip(), rx_, nftables_nft(), kLossTable));
  const std::size_t drop_rule = rules.find("numgen");
  return drop_rule == std::string::npos ? 0 : number_after(rules.substr(drop_rule), "counter packets ");
}

std::uint64_t NetnsLab::receiver_seen_datagrams() const {
  if (!loss_table_) return 0;
  return number_after(output_of(fmt::format("{} netns exec {} {} list table inet {}", iproute2_ip(), rx_, nftables_nft(), kLossTable)),
                      "counter packets ");
}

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
