// The only Boost.Beast translation unit of the clients: the HTTP control client and the
// subscribers (TCP lines and WebSocket). Everything runs on a private io_context per
// object, driven with deadlines by the calling thread.
#include "asio.hpp"
#include "pigstream/clients/http_client.hpp"
#include "pigstream/clients/subscriber.hpp"

#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>

#include <charconv>
#include <deque>

namespace pigstream::clients {

namespace asio = boost::asio;
namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
using tcp = asio::ip::tcp;
using error_code = boost::system::error_code;

namespace {

// Runs handlers until `done()` or the deadline; true when done.
template <class Done>
bool run_until(asio::io_context& ioc, Done done, std::chrono::steady_clock::time_point deadline) {
  while (!done() && std::chrono::steady_clock::now() < deadline) {
    ioc.restart();
    // 0 handlers: timed out (the loop ends) or out of work (nothing will complete).
    if (ioc.run_one_until(deadline) == 0 && ioc.stopped()) break;
  }
  return done();
}

// One asynchronous read that may span several deadline-bounded calls: started once,
// then driven until it completes.
struct PendingRead {
  bool pending = false, done = false;
  error_code ec;
  std::size_t n = 0;
  template <class Start>
  bool await(asio::io_context& ioc, Start start, std::chrono::steady_clock::time_point deadline) {
    if (!pending) {
      pending = true;
      done = false;
      start([this](error_code e, std::size_t k) {
        ec = e;
        n = k;
        done = true;
      });
    }
    if (!run_until(
            ioc, [this] { return done; }, deadline))
      return false;
    pending = false;
    return true;
  }
};

beast::string_view sv(std::string_view s) { return {s.data(), s.size()}; }

std::chrono::steady_clock::duration seconds(double s) {
  return std::chrono::duration_cast<std::chrono::steady_clock::duration>(
      std::chrono::duration<double>(s));
}

}  // namespace

// ---------------------------------------------------------------- HTTP

core::Result<HttpResponse> HttpClient::request(std::string_view method, std::string_view target,
                                               std::string_view body) const {
  asio::io_context ioc;
  tcp::resolver resolver(ioc);
  beast::tcp_stream stream(ioc);
  error_code ec;
  const auto where = "http://" + host_ + ":" + std::to_string(port_);
  auto endpoints = resolver.resolve(host_, std::to_string(port_), ec);
  if (ec) return core::Status::Error("cannot resolve " + host_ + ": " + ec.message());

  http::request<http::string_body> req{http::string_to_verb(sv(method)), sv(target), 11};
  req.set(http::field::host, host_);
  req.set(http::field::user_agent, "pigstream-clients");
  if (!body.empty()) req.set(http::field::content_type, "application/json");
  req.body() = std::string(body);
  req.prepare_payload();

  http::response<http::string_body> res;
  beast::flat_buffer buffer;
  bool done = false;
  error_code result;
  const char* stage = "connect to";
  stream.expires_after(seconds(timeout_s_));
  stream.async_connect(endpoints, [&](error_code e, const tcp::endpoint&) {
    if (e) {
      result = e;
      done = true;
      return;
    }
    stage = "send to";
    http::async_write(stream, req, [&](error_code e2, std::size_t) {
      if (e2) {
        result = e2;
        done = true;
        return;
      }
      stage = "read from";
      http::async_read(stream, buffer, res, [&](error_code e3, std::size_t) {
        result = e3;
        done = true;
      });
    });
  });
  ioc.run();
  if (!done || result) {
    return core::Status::Error(std::string("cannot ") + stage + " " + where + ": " +
                               (result ? result.message() : std::string("no answer")));
  }
  stream.socket().shutdown(tcp::socket::shutdown_both, ec);
  return HttpResponse{static_cast<int>(res.result_int()), std::move(res.body())};
}

// ---------------------------------------------------------------- subscribers

core::Result<SubscriberEndpoint> parse_ws_url(std::string_view url) {
  constexpr std::string_view scheme = "ws://";
  if (url.substr(0, scheme.size()) != scheme) {
    return core::Status::Error("--ws '" + std::string(url) + "': expected ws://HOST:PORT/PATH");
  }
  std::string_view rest = url.substr(scheme.size());
  SubscriberEndpoint e;
  e.websocket = true;
  e.port = 80;
  e.path = "/";
  if (const auto slash = rest.find('/'); slash != std::string_view::npos) {
    e.path = std::string(rest.substr(slash));
    rest = rest.substr(0, slash);
  }
  if (const auto colon = rest.rfind(':'); colon != std::string_view::npos) {
    const std::string_view p = rest.substr(colon + 1);
    unsigned port = 0;
    const auto [ptr, ec] = std::from_chars(p.data(), p.data() + p.size(), port);
    if (ec != std::errc() || ptr != p.data() + p.size() || port == 0 || port > 65535) {
      return core::Status::Error("--ws '" + std::string(url) + "': bad port '" + std::string(p) +
                                 "'");
    }
    e.port = static_cast<std::uint16_t>(port);
    rest = rest.substr(0, colon);
  }
  if (rest.empty()) return core::Status::Error("--ws '" + std::string(url) + "': no host");
  e.host = std::string(rest);
  return e;
}

std::string describe(const SubscriberEndpoint& e) {
  return (e.websocket ? "ws://" : "tcp://") + e.host + ":" + std::to_string(e.port) +
         (e.websocket ? e.path : "");
}

namespace {

tcp::resolver::results_type resolve(asio::io_context& ioc, const SubscriberEndpoint& e,
                                    error_code& ec) {
  tcp::resolver resolver(ioc);
  return resolver.resolve(e.host, std::to_string(e.port), ec);
}

class TcpSubscriber final : public Subscriber {
 public:
  core::Status connect(const SubscriberEndpoint& e, Clock::time_point deadline) {
    error_code ec;
    const auto endpoints = resolve(ioc_, e, ec);
    if (ec) return core::Status::Error("cannot resolve " + e.host + ": " + ec.message());
    bool done = false;
    asio::async_connect(socket_, endpoints, [&](error_code e2, const tcp::endpoint&) {
      ec = e2;
      done = true;
    });
    if (!run_until(
            ioc_, [&] { return done; }, deadline)) {
      socket_.close(ec);
      run_until(
          ioc_, [&] { return done; }, Clock::now() + std::chrono::seconds(1));
      return core::Status::Error("cannot connect to " + describe(e) + ": timed out");
    }
    if (ec) return core::Status::Error("cannot connect to " + describe(e) + ": " + ec.message());
    socket_.set_option(tcp::no_delay(true), ec);
    return {};
  }

  core::Status send(std::string_view message) override {
    std::string line(message);
    line.push_back('\n');
    error_code ec;
    asio::write(socket_, asio::buffer(line), ec);
    if (ec) return core::Status::Error("send failed: " + ec.message());
    return {};
  }

  core::Result<std::optional<std::string>> read(Clock::time_point deadline) override {
    while (true) {
      const auto start = [this](auto handler) {
        asio::async_read_until(socket_, buffer_, '\n', handler);
      };
      if (!read_.await(ioc_, start, deadline)) return std::optional<std::string>{};
      if (read_.ec) {
        return core::Status::Error(read_.ec == asio::error::eof
                                       ? std::string("connection closed by the server")
                                       : read_.ec.message());
      }
      const auto begin = asio::buffers_begin(buffer_.data());
      std::string line(begin, begin + static_cast<std::ptrdiff_t>(read_.n));
      buffer_.consume(read_.n);
      while (!line.empty() && (line.back() == '\n' || line.back() == '\r')) line.pop_back();
      if (!line.empty()) return std::optional<std::string>(std::move(line));
    }
  }

  void close() override {
    error_code ec;
    socket_.shutdown(tcp::socket::shutdown_both, ec);
    socket_.close(ec);
  }

 private:
  asio::io_context ioc_;
  tcp::socket socket_{ioc_};
  asio::streambuf buffer_;
  PendingRead read_;
};

class WsSubscriber final : public Subscriber {
 public:
  core::Status connect(const SubscriberEndpoint& e, Clock::time_point deadline) {
    error_code ec;
    const auto endpoints = resolve(ioc_, e, ec);
    if (ec) return core::Status::Error("cannot resolve " + e.host + ": " + ec.message());
    bool done = false;
    const char* stage = "connect to";
    beast::get_lowest_layer(ws_).expires_at(deadline);
    beast::get_lowest_layer(ws_).async_connect(endpoints, [&](error_code e2, const tcp::endpoint&) {
      if (e2) {
        ec = e2;
        done = true;
        return;
      }
      stage = "open a WebSocket at";
      ws_.async_handshake(e.host + ":" + std::to_string(e.port), e.path, [&](error_code e3) {
        ec = e3;
        done = true;
      });
    });
    ioc_.run();
    if (!done || ec) {
      return core::Status::Error(std::string("cannot ") + stage + " " + describe(e) + ": " +
                                 (ec ? ec.message() : std::string("timed out")));
    }
    beast::get_lowest_layer(ws_).expires_never();
    ws_.set_option(websocket::stream_base::timeout::suggested(beast::role_type::client));
    ws_.text(true);
    return {};
  }

  core::Status send(std::string_view message) override {
    bool done = false;
    error_code ec;
    ws_.async_write(asio::buffer(message.data(), message.size()), [&](error_code e, std::size_t) {
      ec = e;
      done = true;
    });
    if (!run_until(
            ioc_, [&] { return done; }, Clock::now() + std::chrono::seconds(5))) {
      return core::Status::Error("send timed out");
    }
    if (ec) return core::Status::Error("send failed: " + ec.message());
    return {};
  }

  core::Result<std::optional<std::string>> read(Clock::time_point deadline) override {
    while (lines_.empty()) {
      const auto start = [this](auto handler) { ws_.async_read(buffer_, handler); };
      if (!read_.await(ioc_, start, deadline)) return std::optional<std::string>{};
      if (read_.ec) {
        return core::Status::Error(read_.ec == websocket::error::closed
                                       ? std::string("WebSocket closed by the server")
                                       : read_.ec.message());
      }
      // One message is normally one JSON object; split defensively on newlines.
      const std::string message = beast::buffers_to_string(buffer_.data());
      buffer_.consume(buffer_.size());
      std::size_t from = 0;
      while (from <= message.size()) {
        auto end = message.find('\n', from);
        if (end == std::string::npos) end = message.size();
        std::string line = message.substr(from, end - from);
        while (!line.empty() && line.back() == '\r') line.pop_back();
        if (!line.empty()) lines_.push_back(std::move(line));
        from = end + 1;
      }
    }
    std::string line = std::move(lines_.front());
    lines_.pop_front();
    return std::optional<std::string>(std::move(line));
  }

  void close() override {
    bool done = false;
    ws_.async_close(websocket::close_code::normal, [&](error_code) { done = true; });
    run_until(
        ioc_, [&] { return done && !(read_.pending && !read_.done); },
        Clock::now() + std::chrono::seconds(1));
  }

 private:
  asio::io_context ioc_;
  websocket::stream<beast::tcp_stream> ws_{ioc_};
  beast::flat_buffer buffer_;
  PendingRead read_;
  std::deque<std::string> lines_;
};

}  // namespace

core::Result<std::unique_ptr<Subscriber>> Subscriber::connect(const SubscriberEndpoint& e,
                                                              Clock::time_point deadline) {
  if (e.websocket) {
    auto s = std::make_unique<WsSubscriber>();
    if (auto st = s->connect(e, deadline); !st.ok()) return st;
    return std::unique_ptr<Subscriber>(std::move(s));
  }
  auto s = std::make_unique<TcpSubscriber>();
  if (auto st = s->connect(e, deadline); !st.ok()) return st;
  return std::unique_ptr<Subscriber>(std::move(s));
}

}  // namespace pigstream::clients
