// Sends marker frames to a server's ingest port: UDP (one datagram per frame) or TCP (one
// line per frame). A dropped TCP connection is reconnected with backoff (logged); the
// frame that failed is sent again once connected. Blocking; one owner thread.
#pragma once

#include "pigstream/core/status.hpp"

#include <atomic>
#include <cstdint>
#include <memory>
#include <string>
#include <string_view>

namespace pigstream::clients {

enum class Transport : std::uint8_t { Udp, Tcp };

class MarkerSender {
 public:
  // Resolves the host and (TCP) connects, retrying for up to `connect_timeout_s`.
  // `stop` (optional, may be null) aborts waits when set (e.g. by SIGINT).
  static core::Result<std::unique_ptr<MarkerSender>> open(Transport transport,
                                                          const std::string& host,
                                                          std::uint16_t port,
                                                          double connect_timeout_s,
                                                          const std::atomic<bool>* stop);
  ~MarkerSender();
  MarkerSender(const MarkerSender&) = delete;
  MarkerSender& operator=(const MarkerSender&) = delete;

  // Sends one message (no newline; TCP adds it). TCP errors trigger reconnects until
  // `stop` is set; the result is an error only then (or for UDP send errors).
  core::Status send(std::string_view message);
  std::uint64_t reconnects() const;
  std::uint64_t send_errors() const;

 private:
  struct Impl;
  explicit MarkerSender(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace pigstream::clients
