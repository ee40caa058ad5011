// The server's listening sockets. Each start_* opens, binds and starts accepting (or
// receiving) on the io_context, or returns why it could not. close() is thread-safe:
// it stops accepting and shuts the connections it owns down gracefully.
#pragma once

#include "asio.hpp"
#include "auth.hpp"
#include "hub.hpp"
#include "ingest.hpp"
#include "limits.hpp"
#include "session.hpp"

#include "pigstream/core/status.hpp"

#include <cstdint>
#include <memory>

namespace pigstream::server {

class Listener {
 public:
  virtual ~Listener() = default;
  virtual std::uint16_t port() const = 0;
  virtual void close() = 0;
};

struct SubscriberOptions {
  asio::io_context* session_context = nullptr;  // where subscriber sessions run (required)
  SessionLimits limits;
  int send_buffer_bytes = 0;  // SO_SNDBUF of subscriber sockets; 0: the OS default
  ListenerLimits listener;    // connections per listener, message size (counters required)
  std::size_t max_header_bytes = 8192;   // HTTP
  std::size_t max_body_bytes = 1 << 20;  // HTTP
  const AccessPolicy* access = nullptr;  // required; outlives the listener
};

using ListenerResult = core::Result<std::shared_ptr<Listener>>;

// plain Asio (listeners.cpp)
ListenerResult start_udp_ingest(asio::io_context& ioc, const udp::endpoint& at, Ingest& ingest,
                                ListenerLimits limits);
ListenerResult start_tcp_ingest(asio::io_context& ioc, const tcp::endpoint& at, Ingest& ingest,
                                ListenerLimits limits);
// `ingest` counts and logs oversize subscriber lines.
ListenerResult start_tcp_subscribers(asio::io_context& ioc, const tcp::endpoint& at, Hub& hub,
                                     Ingest& ingest, SubscriberOptions options);
// Beast (http.cpp): HTTP routes of control.hpp and WebSocket subscribers at /ws.
ListenerResult start_http(asio::io_context& ioc, const tcp::endpoint& at, Hub& hub,
                          SubscriberOptions options);

// Opens, binds and listens an acceptor (SO_REUSEADDR), or says why not.
core::Status open_acceptor(StrandAcceptor& acceptor, const tcp::endpoint& at,
                           std::string_view what);
void apply_send_buffer(StrandSocket& socket, int bytes);
std::string peer_name(const StrandSocket& socket);

}  // namespace pigstream::server
