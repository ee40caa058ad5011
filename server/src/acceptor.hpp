// Accept loop shared by the TCP listeners (plain Asio): each accepted socket gets its own
// strand and is handed to OnAccept (a callable with close_all() for shutdown) with a
// ConnectionSlot that the connection keeps while it lives: beyond --max-connections open
// slots a new connection is closed at once (counted, logged rate-limited). Out of file
// descriptors (EMFILE, ENFILE) the loop waits 100 ms before accepting again instead of
// spinning. Tracked keeps weak references to connections to close them at shutdown
// (thread-safe).
#pragma once

#include "limits.hpp"
#include "listeners.hpp"

#include <spdlog/spdlog.h>

#include <cerrno>
#include <mutex>
#include <vector>

namespace pigstream::server {

// Held by an accepted connection; releasing the last copy frees its listener's slot.
using ConnectionSlot = std::shared_ptr<void>;

template <class OnAccept>
class Acceptor final : public Listener, public std::enable_shared_from_this<Acceptor<OnAccept>> {
 public:
  // Accepts on `ioc`; each accepted socket gets a strand of `session_ioc`.
  Acceptor(asio::io_context& ioc, asio::io_context& session_ioc, std::string what,
           ListenerLimits limits, OnAccept on_accept)
      : session_ioc_(session_ioc),
        acceptor_(asio::make_strand(ioc)),
        backoff_(acceptor_.get_executor()),
        what_(std::move(what)),
        limits_(limits),
        on_accept_(std::move(on_accept)) {}

  core::Status open(const tcp::endpoint& at) {
    auto st = open_acceptor(acceptor_, at, what_);
    if (st.ok()) port_ = acceptor_.local_endpoint().port();
    return st;
  }
  void start() { accept(); }
  std::uint16_t port() const override { return port_; }
  void close() override {
    asio::post(acceptor_.get_executor(), [self = this->shared_from_this()] {
      boost::system::error_code ec;
      self->acceptor_.close(ec);
      self->backoff_.cancel();
      self->on_accept_.close_all();
    });
  }

 private:
  void accept() {
    acceptor_.async_accept(asio::make_strand(session_ioc_),
                           [self = this->shared_from_this()](const boost::system::error_code& ec,
                                                             StrandSocket socket) {
                             if (ec == asio::error::operation_aborted || !self->acceptor_.is_open())
                               return;
                             if (ec) return self->accept_failed(ec);
                             self->admit(std::move(socket));
                             self->accept();
                           });
  }

  void admit(StrandSocket socket) {
    if (limits_.max_connections > 0 && open_->load() >= limits_.max_connections) {
      limits_.counters->hit(Limit::Connections, what_ + ": connection from " + peer_name(socket) +
                                                    " closed (" +
                                                    std::to_string(limits_.max_connections) +
                                                    " open, --max-connections)");
      boost::system::error_code ignore;
      socket.close(ignore);
      return;
    }
    open_->fetch_add(1);
    ConnectionSlot slot(nullptr, [open = open_](void*) { open->fetch_sub(1); });
    on_accept_(std::move(socket), std::move(slot));
  }

  // Out of descriptors (or memory) nothing can be accepted until something closes:
  // retrying at once would spin. Wait, then accept again.
  void accept_failed(const boost::system::error_code& ec) {
    // errno values (system category); comparing with errc enums trips UBSan's vptr check
    // across Boost's error categories.
    const int v = ec.value();
    const bool exhausted = v == EMFILE || v == ENFILE || v == ENOBUFS || v == ENOMEM;
    const auto wait = exhausted ? std::chrono::milliseconds(100) : std::chrono::milliseconds(10);
    if (exhausted) {
      limits_.counters->hit(Limit::FileDescriptors, what_ + ": accept failed: " + ec.message() +
                                                        "; retrying every " +
                                                        std::to_string(wait.count()) + " ms");
    } else if (auto suppressed = other_errors_.admit()) {
      spdlog::warn("{}: accept failed: {} ({} more in the last 10 s)", what_, ec.message(),
                   *suppressed);
    }
    backoff_.expires_after(wait);
    backoff_.async_wait([self = this->shared_from_this()](const boost::system::error_code& e) {
      if (!e && self->acceptor_.is_open()) self->accept();
    });
  }

  asio::io_context& session_ioc_;
  StrandAcceptor acceptor_;
  StrandTimer backoff_;
  std::string what_;
  ListenerLimits limits_;
  LogLimiter other_errors_;
  std::shared_ptr<std::atomic<std::size_t>> open_ = std::make_shared<std::atomic<std::size_t>>(0);
  OnAccept on_accept_;
  std::uint16_t port_ = 0;
};

// Keeps weak references to what it accepted, to close them at shutdown.
template <class T>
struct Tracked {
  std::mutex mu;
  std::vector<std::weak_ptr<T>> items;
  void add(const std::shared_ptr<T>& t) {
    std::lock_guard lock(mu);
    std::erase_if(items, [](const auto& w) { return w.expired(); });
    items.push_back(t);
  }
  std::vector<std::shared_ptr<T>> live() {
    std::lock_guard lock(mu);
    std::vector<std::shared_ptr<T>> out;
    for (auto& w : items) {
      if (auto p = w.lock()) out.push_back(std::move(p));
    }
    return out;
  }
};

template <class OnAccept>
ListenerResult start_acceptor(asio::io_context& ioc, asio::io_context& session_ioc,
                              const tcp::endpoint& at, std::string what, ListenerLimits limits,
                              OnAccept on_accept) {
  if (limits.max_connections > 0) limits.counters->set(Limit::Connections, limits.max_connections);
  auto a = std::make_shared<Acceptor<OnAccept>>(ioc, session_ioc, std::move(what), limits,
                                                std::move(on_accept));
  if (auto st = a->open(at); !st.ok()) return st;
  a->start();
  return std::shared_ptr<Listener>(a);
}

}  // namespace pigstream::server
