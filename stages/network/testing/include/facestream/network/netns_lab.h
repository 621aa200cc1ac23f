// Capture hosts and a processing host on one machine, for the network tests
// and `facestream bench network`: network namespaces joined by veth pairs
// (needs root). Traffic never leaves them.
//
//   tx0 (10.77.0.2) ──veth── rx (10.77.0.1 … 10.77.{N−1}.1) ──veth── tx{N−1} (10.77.{N−1}.2)
#pragma once

#include <sys/types.h>

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

namespace facestream::network {

/// nftables' nft: $FACESTREAM_NFT, else `nft` on PATH.
std::string nftables_nft();

/// iproute2's ip: $FACESTREAM_IP, else `ip` on PATH (in the vivid VM,
/// whose shell runs busybox's own ip for a bare `ip`, the host's /usr/bin/ip).
std::string iproute2_ip();

/// The namespaces: one receiver, `hosts` senders; removed on destruction.
class NetnsLab {
 public:
  NetnsLab() = default;
  ~NetnsLab();
  NetnsLab(const NetnsLab&) = delete;
  NetnsLab& operator=(const NetnsLab&) = delete;

  /// Creates them (names carry this process id, so parallel runs never
  /// meet). Returns false and says why when it cannot (not root, no ip,
  /// no namespaces): the caller skips.
  bool create(std::size_t hosts, std::string& why);
  /// Moves the calling thread (call it before starting any other) into the
  /// receiver namespace: the sockets and threads it creates afterwards live
  /// there. False when it cannot.
  bool enter_receiver();
  /// Back to the namespace the process started in.
  void leave_receiver();

  /// Drops `percent` % (in [0, 100], 0.01 steps) of the UDP datagrams
  /// arriving in the receiver namespace, at random (an nftables input rule,
  /// `numgen random`): real loss on the wire path, in the kernel, for hosts
  /// whose kernel lacks sch_netem; RTP, RTCP and the clock's answers alike,
  /// as a lossy link loses them. 0 removes the rule. False, saying why, when
  /// it cannot (no `nft`, $FACESTREAM_NFT, or a kernel without nf_tables).
  bool set_receiver_loss(double percent, std::string& why);
  /// UDP datagrams set_receiver_loss's rule has dropped so far (0 without it).
  std::uint64_t receiver_dropped_datagrams() const;
  /// UDP datagrams the rule has seen (dropped or not).
  std::uint64_t receiver_seen_datagrams() const;

  const std::string& receiver() const noexcept { return rx_; }
  const std::string& sender(std::size_t k) const { return tx_.at(k); }
  /// Addresses on link k: the receiver's and sender k's.
  static std::string receiver_address(std::size_t k);
  static std::string sender_address(std::size_t k);

 private:
  bool created_ = false;
  bool loss_table_ = false;
  int home_ns_ = -1;
  std::string rx_;
  std::vector<std::string> tx_;
};

/// Moves the calling thread into network namespace `name` (one of a lab's):
/// the sockets it creates from then on, and the threads it starts, live
/// there. False when it cannot.
bool enter_netns(const std::string& name);

/// `facestream send CONFIG` running in sender namespace `netns`; SIGTERM
/// on destruction.
class SenderProcess {
 public:
  SenderProcess(const std::string& netns, const std::filesystem::path& facestream_binary,
                const std::filesystem::path& config);
  ~SenderProcess();
  SenderProcess(const SenderProcess&) = delete;
  SenderProcess& operator=(const SenderProcess&) = delete;
  /// Ends it with `signal` (SIGKILL: a host that dies) and reaps it.
  void kill(int signal);
  bool running() const noexcept { return pid_ > 0; }
  /// CLOCK_MONOTONIC when it was started.
  std::int64_t started_ns() const noexcept { return started_ns_; }

 private:
  pid_t pid_ = -1;
  std::int64_t started_ns_ = 0;
};

}  // namespace facestream::network
