#include "pigstream/clients/sender.hpp"

#include "asio.hpp"
#include "pigstream/clients/pacing.hpp"

#include <spdlog/spdlog.h>

#include <thread>

namespace pigstream::clients {

namespace asio = boost::asio;
using asio::ip::tcp;
using asio::ip::udp;

struct MarkerSender::Impl {
  Transport transport;
  std::string host;
  std::uint16_t port;
  const std::atomic<bool>* stop;
  asio::io_context ioc;
  udp::socket udp_socket{ioc};
  udp::endpoint udp_target;
  tcp::socket tcp_socket{ioc};
  tcp::resolver::results_type tcp_targets;
  std::string buffer;
  std::uint64_t reconnects = 0, send_errors = 0;

  bool stopped() const { return stop && stop->load(); }

  core::Status connect_tcp() {
    boost::system::error_code ec;
    tcp_socket.close(ec);
    asio::connect(tcp_socket, tcp_targets, ec);
    if (ec)
      return core::Status::Error("cannot connect to " + host + ":" + std::to_string(port) + ": " +
                                 ec.message());
    tcp_socket.set_option(tcp::no_delay(true), ec);
    return {};
  }

  // Retries the connection with backoff until it succeeds, `deadline` passes or stop.
  core::Status connect_with_backoff(std::optional<std::chrono::steady_clock::time_point> deadline,
                                    bool reconnect) {
    Backoff backoff;
    core::Status last;
    while (!stopped()) {
      last = connect_tcp();
      if (last.ok()) {
        if (reconnect)
          spdlog::info("reconnected to {}:{} (tcp) after {} retries", host, port,
                       backoff.attempts());
        return last;
      }
      const auto delay = backoff.next();
      if (deadline && std::chrono::steady_clock::now() + delay > *deadline) return last;
      spdlog::warn("{}; retrying in {} ms", last.message(), delay.count());
      // Sleep in slices so that a stop request is seen quickly.
      const auto until = std::chrono::steady_clock::now() + delay;
      while (!stopped() && std::chrono::steady_clock::now() < until) {
        std::this_thread::sleep_for(std::chrono::milliseconds(20));
      }
    }
    return core::Status::Error("stopped");
  }
};

MarkerSender::MarkerSender(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
MarkerSender::~MarkerSender() = default;

core::Result<std::unique_ptr<MarkerSender>> MarkerSender::open(Transport transport,
                                                               const std::string& host,
                                                               std::uint16_t port,
                                                               double connect_timeout_s,
                                                               const std::atomic<bool>* stop) {
  auto impl = std::make_unique<Impl>();
  impl->transport = transport;
  impl->host = host;
  impl->port = port;
  impl->stop = stop;
  boost::system::error_code ec;
  if (transport == Transport::Udp) {
    udp::resolver resolver(impl->ioc);
    auto results = resolver.resolve(udp::v4(), host, std::to_string(port), ec);
    if (ec || results.empty())
      return core::Status::Error("cannot resolve " + host + ": " + ec.message());
    impl->udp_target = *results.begin();
    impl->udp_socket.open(udp::v4(), ec);
    if (ec) return core::Status::Error("cannot open a UDP socket: " + ec.message());
    // A large send buffer absorbs bursts (--max).
    impl->udp_socket.set_option(asio::socket_base::send_buffer_size(4 << 20), ec);
  } else {
    tcp::resolver resolver(impl->ioc);
    impl->tcp_targets = resolver.resolve(host, std::to_string(port), ec);
    if (ec) return core::Status::Error("cannot resolve " + host + ": " + ec.message());
    const auto deadline = std::chrono::steady_clock::now() +
                          std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                              std::chrono::duration<double>(connect_timeout_s));
    if (auto st = impl->connect_with_backoff(deadline, false); !st.ok()) return st;
    spdlog::info("connected to {}:{} (tcp)", host, port);
  }
  return std::unique_ptr<MarkerSender>(new MarkerSender(std::move(impl)));
}

core::Status MarkerSender::send(std::string_view message) {
  Impl& m = *impl_;
  boost::system::error_code ec;
  if (m.transport == Transport::Udp) {
    m.udp_socket.send_to(asio::buffer(message.data(), message.size()), m.udp_target, 0, ec);
    if (ec) {
      ++m.send_errors;
      return core::Status::Error("UDP send to " + m.host + ":" + std::to_string(m.port) + ": " +
                                 ec.message());
    }
    return {};
  }
  m.buffer.assign(message);
  m.buffer.push_back('\n');
  while (true) {
    asio::write(m.tcp_socket, asio::buffer(m.buffer), ec);
    if (!ec) return {};
    ++m.send_errors;
    spdlog::warn("connection to {}:{} lost ({}); reconnecting", m.host, m.port, ec.message());
    ++m.reconnects;
    if (auto st = m.connect_with_backoff(std::nullopt, true); !st.ok()) return st;
  }
}

std::uint64_t MarkerSender::reconnects() const { return impl_->reconnects; }
std::uint64_t MarkerSender::send_errors() const { return impl_->send_errors; }

}  // namespace pigstream::clients
