// A subscriber to the server's kinematics stream: TCP lines (--subscribe-tcp) or a
// WebSocket (ws://host:port/ws). Blocking reads with deadlines, so callers can check a
// stop flag between them. One owner thread; not thread-safe.
#pragma once

#include "pigstream/core/status.hpp"

#include <chrono>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <string_view>

namespace pigstream::clients {

struct SubscriberEndpoint {
  std::string host = "127.0.0.1";
  std::uint16_t port = 9872;
  bool websocket = false;
  std::string path = "/ws";  // WebSocket only
};

// Parses "ws://HOST:PORT/PATH" (port defaults to 80, path to "/").
core::Result<SubscriberEndpoint> parse_ws_url(std::string_view url);
std::string describe(const SubscriberEndpoint& e);  // "tcp://h:p" or "ws://h:p/path"

class Subscriber {
 public:
  using Clock = std::chrono::steady_clock;
  // Connects (and for WebSocket, handshakes) before `deadline`.
  static core::Result<std::unique_ptr<Subscriber>> connect(const SubscriberEndpoint& e,
                                                           Clock::time_point deadline);
  virtual ~Subscriber() = default;
  // Sends one JSON message (a line on TCP, a text message on WebSocket).
  virtual core::Status send(std::string_view message) = 0;
  // The next line / message without its newline; nullopt if none arrived before
  // `deadline` (the read stays pending); an error when the connection is closed or fails.
  virtual core::Result<std::optional<std::string>> read(Clock::time_point deadline) = 0;
  // Closes (WebSocket: with a close frame), best effort.
  virtual void close() = 0;
};

}  // namespace pigstream::clients
