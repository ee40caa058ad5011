// Accept loop shared by the TCP listeners (plain Asio): each accepted socket gets its own
// strand and is handed to OnAccept (a callable with close_all() for shutdown). Tracked
// keeps weak references to connections to close them at shutdown (thread-safe).
#pragma once

#include "listeners.hpp"

#include <spdlog/spdlog.h>

#include <mutex>
#include <vector>

namespace pigstream::server {

template <class OnAccept>
class Acceptor final : public Listener, public std::enable_shared_from_this<Acceptor<OnAccept>> {
 public:
  // Accepts on `ioc`; each accepted socket gets a strand of `session_ioc`.
  Acceptor(asio::io_context& ioc, asio::io_context& session_ioc, std::string what,
           OnAccept on_accept)
      : session_ioc_(session_ioc),
        acceptor_(asio::make_strand(ioc)),
        what_(std::move(what)),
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
                             if (ec) {
                               spdlog::warn("{}: accept failed: {}", self->what_, ec.message());
                             } else {
                               self->on_accept_(std::move(socket));
                             }
                             self->accept();
                           });
  }

  asio::io_context& session_ioc_;
  StrandAcceptor acceptor_;
  std::string what_;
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
                              const tcp::endpoint& at, std::string what, OnAccept on_accept) {
  auto a =
      std::make_shared<Acceptor<OnAccept>>(ioc, session_ioc, std::move(what), std::move(on_accept));
  if (auto st = a->open(at); !st.ok()) return st;
  a->start();
  return std::shared_ptr<Listener>(a);
}

}  // namespace pigstream::server
