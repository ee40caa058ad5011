// The only Beast translation unit: HTTP sessions (routes in control.cpp) and WebSocket
// subscribers at /ws.
#include "acceptor.hpp"
#include "control.hpp"
#include "listeners.hpp"

#include "pigstream/protocol/control_api.hpp"

#include <spdlog/spdlog.h>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>

namespace pigstream::server {

namespace {

namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;

using Stream = beast::basic_stream<tcp, Strand, beast::unlimited_rate_policy>;
constexpr auto kHttpIdle = std::chrono::seconds(60);

// ------------------------------------------------------------------ WebSocket subscriber

class WsSubscriber final : public SubscriberSession {
 public:
  WsSubscriber(StrandSocket&& socket, Hub& hub, const SubscriberOptions& options, std::string peer,
               ConnectionSlot slot)
      : SubscriberSession(socket.get_executor(), hub.metrics(), Transport::Ws, options.limits,
                          std::move(peer)),
        ws_(std::move(socket)),
        hub_(hub),
        max_message_(options.listener.max_message_bytes),
        slot_(std::move(slot)) {}

  void start(http::request<http::string_body> req) {
    req_ = std::move(req);
    ws_.set_option(websocket::stream_base::timeout::suggested(beast::role_type::server));
    ws_.set_option(websocket::stream_base::decorator(
        [](websocket::response_type& res) { res.set(http::field::server, "pigstream-server"); }));
    ws_.read_message_max(max_message_);
    ws_.text(true);
    auto self = std::static_pointer_cast<WsSubscriber>(shared_from_this());
    ws_.async_accept(req_, [self](const beast::error_code& ec) {
      if (ec) {
        spdlog::info("ws subscriber {}: handshake failed: {}", self->peer(), ec.message());
        self->mark_closed();
        return;
      }
      self->hub_.attach(self, self->subscription_);
      self->start_watchdog();
      self->read();
    });
  }

 protected:
  void do_write(const std::vector<Message>& batch) override {
    ws_.async_write(asio::buffer(*batch.front()),
                    [self = std::static_pointer_cast<WsSubscriber>(shared_from_this())](
                        const beast::error_code& ec, std::size_t) { self->write_done(ec); });
  }
  void do_close(bool graceful) override {
    if (graceful && ws_.is_open()) {
      ws_.async_close(websocket::close_code::going_away,
                      [self = std::static_pointer_cast<WsSubscriber>(shared_from_this())](
                          const beast::error_code& ec) {
                        spdlog::info("ws subscriber {} #{} closed{} ({} dropped)", self->peer(),
                                     self->id(), ec ? " (" + ec.message() + ")" : "",
                                     self->dropped_total());
                      });
      return;
    }
    beast::error_code ec;
    beast::get_lowest_layer(ws_).socket().close(ec);
    spdlog::info("ws subscriber {} #{} closed ({} dropped)", peer(), id(), dropped_total());
  }

 private:
  void read() {
    ws_.async_read(buffer_, [self = std::static_pointer_cast<WsSubscriber>(shared_from_this())](
                                const beast::error_code& ec, std::size_t) { self->on_read(ec); });
  }
  void on_read(const beast::error_code& ec) {
    if (ec) {
      if (ec == websocket::error::message_too_big) hub_.metrics().limits.count(Limit::MessageBytes);
      if (!closed()) {
        spdlog::info("ws subscriber {} #{} disconnected ({})", peer(), id(),
                     ec == websocket::error::closed ? "close frame" : ec.message());
        mark_closed();
        beast::error_code ignore;
        beast::get_lowest_layer(ws_).socket().close(ignore);
      }
      return;
    }
    const std::string text = beast::buffers_to_string(buffer_.data());
    buffer_.consume(buffer_.size());
    hub_.subscriber_message(shared_from_this(), text, subscription_);
    read();
  }

  websocket::stream<Stream> ws_;
  Hub& hub_;
  std::size_t max_message_;
  ConnectionSlot slot_;
  http::request<http::string_body> req_;
  beast::flat_buffer buffer_;
};

// ------------------------------------------------------------------ HTTP session

class HttpSession final : public std::enable_shared_from_this<HttpSession> {
 public:
  HttpSession(StrandSocket&& socket, Hub& hub, SubscriberOptions options, ConnectionSlot slot)
      : stream_(std::move(socket)), hub_(hub), options_(options), slot_(std::move(slot)) {}

  void start() {
    asio::dispatch(stream_.get_executor(), [self = shared_from_this()] { self->read(); });
  }
  void close() {
    asio::post(stream_.get_executor(), [self = shared_from_this()] {
      self->closing_ = true;
      if (!self->busy_) self->shut();
    });
  }

 private:
  void read() {
    if (closing_) return shut();
    parser_.emplace();
    parser_->body_limit(options_.max_body_bytes);
    parser_->header_limit(static_cast<std::uint32_t>(options_.max_header_bytes));
    stream_.expires_after(kHttpIdle);
    http::async_read(stream_, buffer_, *parser_,
                     [self = shared_from_this()](const beast::error_code& ec, std::size_t) {
                       self->on_read(ec);
                     });
  }

  void on_read(const beast::error_code& ec) {
    if (ec == http::error::end_of_stream || ec == asio::error::operation_aborted ||
        ec == beast::error::timeout || ec == asio::error::eof ||
        ec == asio::error::connection_reset) {
      return shut();
    }
    if (ec) {
      keep_alive_ = false;
      linger_ = true;  // the peer may still be sending: drain before closing
      hub_.metrics().control_requests.fetch_add(1);
      HttpResponse r;
      if (ec == http::error::body_limit) {
        r.status = 413;
        hub_.metrics().limits.hit(
            Limit::BodyBytes, "HTTP request body over " + std::to_string(options_.max_body_bytes) +
                                  " bytes from " + peer_name(stream_.socket()));
        protocol::encode_api_error(
            "body over " + std::to_string(options_.max_body_bytes) + " bytes", r.body);
      } else if (ec == http::error::header_limit) {
        r.status = 431;
        hub_.metrics().limits.hit(Limit::HeaderBytes,
                                  "HTTP request header over " +
                                      std::to_string(options_.max_header_bytes) + " bytes from " +
                                      peer_name(stream_.socket()));
        protocol::encode_api_error(
            "header over " + std::to_string(options_.max_header_bytes) + " bytes", r.body);
      } else {
        r.status = 400;
        protocol::encode_api_error("bad HTTP request: " + ec.message(), r.body);
      }
      hub_.metrics().control_errors.fetch_add(1);
      return write(std::move(r));
    }
    http::request<http::string_body> req = parser_->release();
    keep_alive_ = req.keep_alive();
    version_ = req.version();
    head_ = req.method() == http::verb::head;
    const AccessDecision access =
        check_http(*options_.access, AccessRequest{sv(req.target()), sv(req[http::field::host]),
                                                   sv(req[http::field::origin]),
                                                   sv(req[http::field::authorization])});
    if (access.status != 0) {
      hub_.metrics().control_requests.fetch_add(1);
      hub_.metrics().control_errors.fetch_add(1);
      hub_.metrics().count_refused(access.reason);
      if (auto suppressed = refusals_log().admit()) {
        spdlog::warn("http {} {}: refused ({}) ({} more in the last 10 s)",
                     peer_name(stream_.socket()), std::string(without_query(sv(req.target()))),
                     access.message, *suppressed);
      }
      HttpResponse r;
      r.status = access.status;
      protocol::encode_api_error(access.message, r.body);
      return write(std::move(r));
    }
    if (websocket::is_upgrade(req)) {
      const std::string_view target(req.target().data(), req.target().size());
      if (target == "/ws" || target.starts_with("/ws?")) {
        // Subscriber sessions run on their own io_context (server.md): move the socket.
        StrandSocket http_socket = stream_.release_socket();
        beast::error_code move_ec;
        const auto protocol = http_socket.local_endpoint(move_ec).protocol();
        StrandSocket socket(asio::make_strand(*options_.session_context));
        socket.assign(protocol, http_socket.release(move_ec), move_ec);
        if (move_ec) {
          spdlog::warn("ws subscriber: cannot take over the connection: {}", move_ec.message());
          return;
        }
        apply_send_buffer(socket, options_.send_buffer_bytes);
        std::string peer = peer_name(socket);
        auto ws = std::make_shared<WsSubscriber>(std::move(socket), hub_, options_, std::move(peer),
                                                 std::move(slot_));
        ws->start(std::move(req));
        return;
      }
    }
    busy_ = true;
    // The query (it may hold the token) never reaches routing, answers or logs.
    HttpRequest r{std::string(req.method_string()), std::string(without_query(sv(req.target()))),
                  std::move(req.body())};
    Respond respond = [self = shared_from_this()](HttpResponse resp) {
      asio::post(self->stream_.get_executor(),
                 [self, resp = std::move(resp)]() mutable { self->write(std::move(resp)); });
    };
    if (r.target == "/metrics") {
      // Rendered on a subscriber thread, never on the frame threads (docs/security.md).
      asio::post(*options_.session_context,
                 [hub = &hub_, r = std::move(r), respond = std::move(respond)]() mutable {
                   handle_http(*hub, r, std::move(respond));
                 });
      return;
    }
    handle_http(hub_, r, std::move(respond));
  }

  static std::string_view sv(beast::string_view s) { return {s.data(), s.size()}; }
  static LogLimiter& refusals_log() {
    static LogLimiter log;
    return log;
  }

  void write(HttpResponse resp) {
    busy_ = true;
    auto res = std::make_shared<http::response<http::string_body>>(
        static_cast<http::status>(resp.status), version_);
    res->set(http::field::server, "pigstream-server");
    res->set(http::field::content_type, resp.content_type);
    res->set(http::field::cache_control, "no-store");
    if (!resp.allow.empty()) res->set(http::field::allow, resp.allow);
    res->keep_alive(keep_alive_ && !closing_);
    res->body() = std::move(resp.body);
    res->prepare_payload();
    if (head_) res->body().clear();
    stream_.expires_after(kHttpIdle);
    http::async_write(stream_, *res,
                      [self = shared_from_this(), res](const beast::error_code& ec, std::size_t) {
                        self->busy_ = false;
                        if (!ec && self->linger_) return self->linger();
                        if (ec || !res->keep_alive()) return self->shut();
                        self->read();
                      });
  }

  // Half-close, then read and discard until the peer closes (at most 2 s), so that an
  // early answer (413, 400) is not lost to a TCP reset from unread request bytes.
  void linger() {
    beast::error_code ec;
    stream_.socket().shutdown(tcp::socket::shutdown_send, ec);
    stream_.expires_after(std::chrono::seconds(2));
    stream_.async_read_some(asio::buffer(discard_),
                            [self = shared_from_this()](const beast::error_code& e, std::size_t) {
                              if (e) return self->shut();
                              self->linger();
                            });
  }

  void shut() {
    beast::error_code ec;
    stream_.socket().shutdown(tcp::socket::shutdown_send, ec);
    stream_.close();
  }

  Stream stream_;
  Hub& hub_;
  SubscriberOptions options_;
  ConnectionSlot slot_;  // moves to the WebSocket subscriber on an upgrade
  beast::flat_buffer buffer_;
  std::optional<http::request_parser<http::string_body>> parser_;
  bool keep_alive_ = false, head_ = false, busy_ = false, closing_ = false, linger_ = false;
  std::array<char, 16384> discard_{};
  unsigned version_ = 11;
};

struct HttpAccept {
  Hub* hub;
  SubscriberOptions options;
  std::shared_ptr<Tracked<HttpSession>> sessions = std::make_shared<Tracked<HttpSession>>();
  void operator()(StrandSocket socket, ConnectionSlot slot) {
    boost::system::error_code ec;
    socket.set_option(tcp::no_delay(true), ec);
    auto s = std::make_shared<HttpSession>(std::move(socket), *hub, options, std::move(slot));
    sessions->add(s);
    s->start();
  }
  void close_all() {
    for (auto& s : sessions->live()) s->close();
  }
};

}  // namespace

ListenerResult start_http(asio::io_context& ioc, const tcp::endpoint& at, Hub& hub,
                          SubscriberOptions options) {
  return start_acceptor(ioc, ioc, at, "HTTP", options.listener, HttpAccept{&hub, options});
}

}  // namespace pigstream::server
