#include "listeners.hpp"

#include <sys/socket.h>
#include <sys/uio.h>

#include "acceptor.hpp"
#include "lines.hpp"

#include <spdlog/spdlog.h>

#include <array>
#include <cerrno>
#include <cstring>
#include <mutex>
#include <optional>
#include <vector>

namespace pigstream::server {

core::Status open_acceptor(StrandAcceptor& acceptor, const tcp::endpoint& at,
                           std::string_view what) {
  boost::system::error_code ec;
  acceptor.open(at.protocol(), ec);
  if (!ec) acceptor.set_option(asio::socket_base::reuse_address(true), ec);
  if (!ec) acceptor.bind(at, ec);
  if (!ec) acceptor.listen(asio::socket_base::max_listen_connections, ec);
  if (ec) {
    return core::Status::Error("cannot listen for " + std::string(what) + " on " +
                               at.address().to_string() + ":" + std::to_string(at.port()) + ": " +
                               ec.message());
  }
  return core::Status::Ok();
}

void apply_send_buffer(StrandSocket& socket, int bytes) {
  boost::system::error_code ec;
  socket.set_option(tcp::no_delay(true), ec);
  if (bytes > 0) socket.set_option(asio::socket_base::send_buffer_size(bytes), ec);
}

std::string peer_name(const StrandSocket& socket) {
  boost::system::error_code ec;
  const auto ep = socket.remote_endpoint(ec);
  if (ec) return "?";
  return ep.address().to_string() + ":" + std::to_string(ep.port());
}

namespace {

// ------------------------------------------------------------------ UDP ingest

// Readiness, then one recvmmsg for everything queued (up to kBatch datagrams): one wake-up
// and one receive per burst, and no receive that finds nothing ahead of a frame. Each
// datagram's frame runs in this handler when the frame context has one thread
// (Ingest::Handoff::Dispatch), so its lines are written before the next system call; the
// wait is re-armed afterwards (Asio re-checks readiness then: what is still queued is seen
// at once).
class UdpIngest final : public Listener, public std::enable_shared_from_this<UdpIngest> {
 public:
  UdpIngest(asio::io_context& ioc, Ingest& ingest, ListenerLimits limits)
      : socket_(asio::make_strand(ioc)),
        ingest_(ingest),
        limits_(limits),
        slot_bytes_(limits.max_message_bytes + 1),
        buffer_(kBatch * slot_bytes_) {}

  core::Status open(const udp::endpoint& at) {
    boost::system::error_code ec;
    socket_.open(at.protocol(), ec);
    if (!ec) socket_.bind(at, ec);
    if (ec) {
      return core::Status::Error("cannot bind UDP ingest on " + at.address().to_string() + ":" +
                                 std::to_string(at.port()) + ": " + ec.message());
    }
    // Room for bursts while a thread is busy (best effort).
    socket_.set_option(asio::socket_base::receive_buffer_size(4 << 20), ec);
    socket_.non_blocking(true, ec);
    port_ = socket_.local_endpoint().port();
    return core::Status::Ok();
  }
  void start() { wait(); }
  std::uint16_t port() const override { return port_; }
  void close() override {
    asio::post(socket_.get_executor(), [self = shared_from_this()] {
      boost::system::error_code ec;
      self->socket_.close(ec);
    });
  }

 private:
  static constexpr std::size_t kBatch = 8;  // datagrams per recvmmsg

  void wait() {
    socket_.async_wait(udp::socket::wait_read,
                       [self = shared_from_this()](const boost::system::error_code& ec) {
                         self->on_readable(ec);
                       });
  }
  void on_readable(const boost::system::error_code& ec) {
    if (ec == asio::error::operation_aborted || !socket_.is_open()) return;
    if (ec) {
      spdlog::warn("udp ingest: wait error: {}", ec.message());
    } else {
      receive_batch();
    }
    wait();
  }
  void receive_batch() {
    for (std::size_t i = 0; i < kBatch; ++i) {
      iov_[i] = {buffer_.data() + i * slot_bytes_, slot_bytes_};
      msgs_[i] = {};
      msgs_[i].msg_hdr.msg_name = from_[i].data();
      msgs_[i].msg_hdr.msg_namelen = static_cast<socklen_t>(from_[i].capacity());
      msgs_[i].msg_hdr.msg_iov = &iov_[i];
      msgs_[i].msg_hdr.msg_iovlen = 1;
    }
    const int n = ::recvmmsg(socket_.native_handle(), msgs_.data(), kBatch, MSG_DONTWAIT, nullptr);
    if (n < 0) {
      const int err = errno;
      if (err != EAGAIN && err != EWOULDBLOCK && err != EINTR)
        spdlog::warn("udp ingest: receive error: {}", std::strerror(err));
      return;
    }
    // One time for the batch: a datagram's wait behind the ones before it is its latency.
    const auto received = Clock::now();
    // A backlog: each subscriber gets the batch's lines in one write at its end.
    std::optional<WriteBatch> writes;
    if (n > 1) writes.emplace();
    for (std::size_t i = 0; i < static_cast<std::size_t>(n); ++i) {
      const std::size_t len = msgs_[i].msg_len;
      if (len > limits_.max_message_bytes) {
        limits_.counters->count(Limit::MessageBytes);
        from_[i].resize(msgs_[i].msg_hdr.msg_namelen);
        ingest_.reject(protocol::ErrorKind::TooLarge, "udp",
                       "datagram from " + from_[i].address().to_string() + " over " +
                           std::to_string(limits_.max_message_bytes) + " bytes");
      } else {
        ingest_.message(std::string_view(buffer_.data() + i * slot_bytes_, len), Transport::Udp,
                        received, {}, Ingest::Handoff::Dispatch);
      }
    }
  }

  StrandUdpSocket socket_;
  Ingest& ingest_;
  ListenerLimits limits_;
  const std::size_t slot_bytes_;  // one datagram: the limit plus one byte to see it broken
  std::vector<char> buffer_;      // kBatch slots
  std::array<mmsghdr, kBatch> msgs_{};
  std::array<iovec, kBatch> iov_{};
  std::array<udp::endpoint, kBatch> from_{};
  std::uint16_t port_ = 0;
};

// ------------------------------------------------------------------ TCP ingest

class IngestConnection final : public std::enable_shared_from_this<IngestConnection> {
 public:
  IngestConnection(StrandSocket socket, Ingest& ingest, ListenerLimits limits, ConnectionSlot slot)
      : socket_(std::move(socket)),
        ingest_(ingest),
        limits_(limits),
        slot_(std::move(slot)),
        lines_(limits.max_message_bytes),
        peer_(peer_name(socket_)) {}

  void start() {
    ingest_.metrics().ingest_connections.fetch_add(1);
    spdlog::info("tcp ingest: bridge {} connected", peer_);
    read();
  }
  void close() {
    asio::post(socket_.get_executor(), [self = shared_from_this()] {
      boost::system::error_code ec;
      self->socket_.shutdown(tcp::socket::shutdown_both, ec);
      self->socket_.close(ec);
    });
  }

 private:
  void read() {
    socket_.async_read_some(asio::buffer(chunk_),
                            [self = shared_from_this()](const boost::system::error_code& ec,
                                                        std::size_t n) { self->on_read(ec, n); });
  }
  void on_read(const boost::system::error_code& ec, std::size_t n) {
    if (ec) {
      ingest_.metrics().ingest_connections.fetch_sub(1);
      if (ec == asio::error::eof) {
        spdlog::info("tcp ingest: bridge {} disconnected ({} lines)", peer_, lines_seen_);
      } else if (ec != asio::error::operation_aborted) {
        spdlog::info("tcp ingest: bridge {} closed: {} ({} lines)", peer_, ec.message(),
                     lines_seen_);
      } else {
        spdlog::info("tcp ingest: bridge {} closed by the server ({} lines)", peer_, lines_seen_);
      }
      return;
    }
    const auto received = Clock::now();
    // More than one line in this read (a backlog): each subscriber gets their lines in one
    // write once they all ran.
    std::optional<WriteBatch> writes;
    if (const char* nl = static_cast<const char*>(std::memchr(chunk_.data(), '\n', n));
        nl && std::memchr(nl + 1, '\n', n - static_cast<std::size_t>(nl + 1 - chunk_.data()))) {
      writes.emplace();
    }
    lines_.feed(
        std::string_view(chunk_.data(), n),
        [&](std::string_view line) {
          ++lines_seen_;
          ingest_.message(line, Transport::Tcp, received, {}, Ingest::Handoff::Dispatch);
        },
        [&] {
          ++lines_seen_;
          limits_.counters->count(Limit::MessageBytes);
          ingest_.reject(protocol::ErrorKind::TooLarge, "tcp",
                         "line from " + peer_ + " over " +
                             std::to_string(limits_.max_message_bytes) +
                             " bytes discarded up to its newline (connection kept)");
        });
    read();
  }

  StrandSocket socket_;
  Ingest& ingest_;
  ListenerLimits limits_;
  ConnectionSlot slot_;
  LineSplitter lines_;
  std::string peer_;
  std::array<char, 65536> chunk_;
  std::uint64_t lines_seen_ = 0;
};

// ------------------------------------------------------------------ TCP subscribers

class TcpSubscriber final : public SubscriberSession {
 public:
  TcpSubscriber(StrandSocket socket, Hub& hub, Ingest& ingest, const SubscriberOptions& options,
                ConnectionSlot slot)
      : SubscriberSession(socket.get_executor(), hub.metrics(), Transport::Tcp, options.limits,
                          peer_name(socket)),
        socket_(std::move(socket)),
        hub_(hub),
        ingest_(ingest),
        max_line_(options.listener.max_message_bytes),
        lines_(max_line_),
        token_(options.access->token),
        slot_(std::move(slot)),
        auth_timer_(strand_) {
    buffers_.reserve(2 * kMaxBatch + 2);
  }

  void start() {
    auto self = std::static_pointer_cast<TcpSubscriber>(shared_from_this());
    asio::dispatch(strand_, [self] {
      if (self->token_.empty()) {
        self->attach();
      } else {
        // Nothing is sent until {"type":"auth","token":...} (docs/security.md).
        self->auth_timer_.expires_after(kAuthTimeout);
        self->auth_timer_.async_wait([self](const boost::system::error_code& ec) {
          if (!ec && !self->authenticated_) self->refuse("no auth message within 10 s");
        });
      }
      self->read();
    });
  }

 protected:
  std::size_t max_batch() const override { return kMaxBatch; }
  void do_write(const std::vector<Message>& batch) override {
    // One writev for everything queued (a backlog costs one syscall, not one per frame).
    buffers_.clear();
    for (const auto& m : batch) {
      const std::size_t skip = buffers_.empty() ? first_offset() : 0;  // sent directly
      if (skip < m->size()) buffers_.push_back(asio::buffer(*m) + skip);
      buffers_.push_back(asio::buffer("\n", 1));
    }
    asio::async_write(
        socket_, buffers_,
        [self = std::static_pointer_cast<TcpSubscriber>(shared_from_this())](
            const boost::system::error_code& ec, std::size_t) { self->write_done(ec); });
  }
  std::ptrdiff_t try_write_now(const std::string* const* msgs, std::size_t n) override {
    // One sendmsg of the lines and their newlines (the first kMaxBatch of them), never
    // blocking (MSG_DONTWAIT); an error is left for the strand's write to meet and report.
    std::array<iovec, 2 * kMaxBatch> iov;
    n = std::min(n, kMaxBatch);
    for (std::size_t i = 0; i < n; ++i) {
      iov[2 * i] = {const_cast<char*>(msgs[i]->data()), msgs[i]->size()};
      iov[2 * i + 1] = {const_cast<char*>("\n"), 1};
    }
    msghdr mh{};
    mh.msg_iov = iov.data();
    mh.msg_iovlen = 2 * n;
    const ssize_t sent = ::sendmsg(socket_.native_handle(), &mh, MSG_DONTWAIT | MSG_NOSIGNAL);
    return sent > 0 ? static_cast<std::ptrdiff_t>(sent) : -1;
  }
  std::size_t framed_size(const std::string& msg) const override { return msg.size() + 1; }
  bool direct_writes() const override { return true; }
  void do_close(bool graceful) override {
    boost::system::error_code ec;
    if (graceful) socket_.shutdown(tcp::socket::shutdown_send, ec);
    socket_.close(ec);
    spdlog::info("tcp subscriber {} #{} closed ({} dropped)", peer(), id(), dropped_total());
  }

 private:
  void read() {
    socket_.async_read_some(
        asio::buffer(chunk_),
        [self = std::static_pointer_cast<TcpSubscriber>(shared_from_this())](
            const boost::system::error_code& ec, std::size_t n) { self->on_read(ec, n); });
  }
  void on_read(const boost::system::error_code& ec, std::size_t n) {
    if (ec) {
      if (!closed()) {
        spdlog::info("tcp subscriber {} #{} disconnected ({})", peer(), id(),
                     ec == asio::error::eof ? "end of stream" : ec.message());
        mark_closed();
        boost::system::error_code ignore;
        socket_.close(ignore);
      }
      return;
    }
    auto self = shared_from_this();
    lines_.feed(
        std::string_view(chunk_.data(), n),
        [&](std::string_view line) {
          if (refused_) return;
          if (!token_.empty() && !authenticated_) return authenticate(line);
          hub_.subscriber_message(self, line, subscription_);
        },
        [&] {
          hub_.metrics().limits.count(Limit::MessageBytes);
          ingest_.reject(protocol::ErrorKind::TooLarge, "tcp subscriber",
                         "line from " + peer() + " over " + std::to_string(max_line_) +
                             " bytes (connection kept)");
          auto reply = std::make_shared<std::string>();
          protocol::encode_error("line over " + std::to_string(max_line_) + " bytes", *reply);
          enqueue(std::move(reply));
        });
    if (!refused_) read();
  }

  void attach() {
    auto self = std::static_pointer_cast<TcpSubscriber>(shared_from_this());
    hub_.attach(self, subscription_);
    start_watchdog();
  }

  void authenticate(std::string_view line) {
    const auto given = decode_auth_line(line);
    if (!given)
      return refuse("authentication required: send {\"type\":\"auth\",\"token\":...} first");
    if (!token_equals(*given, token_)) return refuse("wrong token");
    authenticated_ = true;
    auth_timer_.cancel();
    attach();
  }

  // Answers `why`, then closes (never echoes what was sent: it may be a token).
  void refuse(const std::string& why) {
    if (refused_ || closed()) return;
    refused_ = true;
    auth_timer_.cancel();
    hub_.metrics().count_refused("token");
    if (auto suppressed = refusals_log().admit()) {
      spdlog::warn("tcp subscriber {} #{} refused: {} ({} more in the last 10 s)", peer(), id(),
                   why, *suppressed);
    }
    auto reply = std::make_shared<std::string>();
    protocol::encode_error(why, *reply);
    enqueue(std::move(reply));
    shutdown();
  }

  static LogLimiter& refusals_log() {
    static LogLimiter log;
    return log;
  }

  static constexpr std::size_t kMaxBatch = 32;  // messages per writev (64 iovecs)
  static constexpr auto kAuthTimeout = std::chrono::seconds(10);

  StrandSocket socket_;
  Hub& hub_;
  Ingest& ingest_;
  std::size_t max_line_;
  LineSplitter lines_;
  const std::string token_;  // empty: no auth message expected
  ConnectionSlot slot_;
  StrandTimer auth_timer_;
  bool authenticated_ = false, refused_ = false;
  std::array<char, 4096> chunk_;
  std::vector<asio::const_buffer> buffers_;
};

struct IngestAccept {
  Ingest* ingest;
  ListenerLimits limits;
  std::shared_ptr<Tracked<IngestConnection>> conns = std::make_shared<Tracked<IngestConnection>>();
  void operator()(StrandSocket socket, ConnectionSlot slot) {
    boost::system::error_code ec;
    socket.set_option(asio::socket_base::receive_buffer_size(1 << 20), ec);
    auto c =
        std::make_shared<IngestConnection>(std::move(socket), *ingest, limits, std::move(slot));
    conns->add(c);
    c->start();
  }
  void close_all() {
    for (auto& c : conns->live()) c->close();
  }
};

struct SubscriberAccept {
  Hub* hub;
  Ingest* ingest;
  SubscriberOptions options;
  void operator()(StrandSocket socket, ConnectionSlot slot) {
    apply_send_buffer(socket, options.send_buffer_bytes);
    auto s =
        std::make_shared<TcpSubscriber>(std::move(socket), *hub, *ingest, options, std::move(slot));
    s->start();
  }
  void close_all() {}  // sessions are closed through Hub::shutdown_sessions
};

}  // namespace

ListenerResult start_udp_ingest(asio::io_context& ioc, const udp::endpoint& at, Ingest& ingest,
                                ListenerLimits limits) {
  auto u = std::make_shared<UdpIngest>(ioc, ingest, limits);
  if (auto st = u->open(at); !st.ok()) return st;
  u->start();
  return std::shared_ptr<Listener>(u);
}

ListenerResult start_tcp_ingest(asio::io_context& ioc, const tcp::endpoint& at, Ingest& ingest,
                                ListenerLimits limits) {
  return start_acceptor(ioc, ioc, at, "TCP ingest", limits, IngestAccept{&ingest, limits});
}

ListenerResult start_tcp_subscribers(asio::io_context& ioc, const tcp::endpoint& at, Hub& hub,
                                     Ingest& ingest, SubscriberOptions options) {
  return start_acceptor(ioc, *options.session_context, at, "TCP subscribers", options.listener,
                        SubscriberAccept{&hub, &ingest, options});
}

}  // namespace pigstream::server
