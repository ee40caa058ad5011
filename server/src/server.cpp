#include "pigstream/server/server.hpp"

#include "asio.hpp"
#include "hub.hpp"
#include "ingest.hpp"
#include "listeners.hpp"
#include "state_store.hpp"
#ifdef PIGSTREAM_HAVE_NATS
#include "nats_node.hpp"
#include "nats_store.hpp"
#endif

#include "pigstream/protocol/ports.hpp"

#include <spdlog/spdlog.h>

#include <sys/resource.h>
#include <unistd.h>
#include <algorithm>
#include <cerrno>
#include <condition_variable>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <mutex>
#include <optional>
#include <thread>

namespace pigstream::server {

namespace {

// --frame-nice for the calling thread (on Linux nice is per thread: setpriority on
// PRIO_PROCESS 0 changes the caller only; threads it starts afterwards inherit it). A frame
// thread woken by a marker datagram wakes every subscriber it writes to; at the same weight
// as they have, the scheduler lets the first one woken run in its place before the other
// writes (docs/benchmarks.md). Never lowers a priority the process was started with. Logs
// one line.
void apply_frame_nice(int wanted) {
  if (wanted == 0) return;
  errno = 0;
  const int before = ::getpriority(PRIO_PROCESS, 0);
  if (errno != 0) {
    spdlog::info("frame threads: nice left as started: getpriority: {}", std::strerror(errno));
    return;
  }
  if (before <= wanted) {
    spdlog::info("frame threads: nice {} kept (--frame-nice {})", before, wanted);
    return;
  }
  if (::setpriority(PRIO_PROCESS, 0, wanted) == 0) {
    spdlog::info("frame threads: nice {} (--frame-nice)", wanted);
    return;
  }
  const int err = errno;
  spdlog::info(
      "frame threads: nice {} kept: cannot set {} ({}; needs CAP_SYS_NICE or RLIMIT_NICE, "
      "--frame-nice 0 asks for nothing)",
      before, wanted, std::strerror(err));
}

}  // namespace

struct Server::Impl {
  explicit Impl(Options o)
      : options(std::move(o)),
        ioc(options.threads),
        out_ioc(options.subscriber_threads),
        out_work(asio::make_work_guard(out_ioc)),
        signals(ioc, SIGINT, SIGTERM),
        store(make_store(options)),
        biofeedback_store(make_biofeedback_store(options)),
        hub(ioc,
            HubOptions{options.max_subjects, options.input, options.calibration_limits,
                       biofeedback_store.get(), options.max_subscribers, options.subjects,
                       std::chrono::seconds(options.subject_expiry_s), options.max_frame_jump},
            *store, metrics),
        ingest(hub) {}

  Options options;
  AccessPolicy access;
  // Before the contexts: handlers they still hold at destruction (after a forced stop)
  // may own sessions, whose destructors count in it.
  Metrics metrics;
  asio::io_context ioc;      // ingest, subject strands, HTTP
  asio::io_context out_ioc;  // subscriber sessions (their writes never queue ahead of frames)
  std::optional<asio::executor_work_guard<asio::io_context::executor_type>> out_work;
  asio::signal_set signals;
  std::unique_ptr<StateStore> store;
  std::unique_ptr<StateStore> biofeedback_store;
  Hub hub;
  Ingest ingest;
  std::vector<std::shared_ptr<Listener>> listeners;
  Ports ports;
  std::atomic<bool> stopping{false};
  std::mutex mu;
  std::condition_variable cv;
  bool finished = false;
  std::thread grace;  // started by begin_stop (an I/O thread), joined by finish()
#ifdef PIGSTREAM_HAVE_NATS
  std::unique_ptr<NatsNode> nats;  // --nats; goes before the Hub
#endif

  // With --nats, each store's changes go to the site's bucket too (nats_store.hpp).
  static std::unique_ptr<StateStore> site_store([[maybe_unused]] const Options& o,
                                                std::unique_ptr<StateStore> local) {
#ifdef PIGSTREAM_HAVE_NATS
    if (!o.nats.url.empty()) return std::make_unique<NatsSiteStore>(std::move(local));
#endif
    return local;
  }
  static std::unique_ptr<StateStore> make_store(const Options& o) {
    return site_store(
        o, o.state_dir.empty() ? make_null_state_store() : make_directory_state_store(o.state_dir));
  }
  static std::unique_ptr<StateStore> make_biofeedback_store(const Options& o) {
    return site_store(o, o.state_dir.empty()
                             ? make_null_state_store()
                             : make_directory_state_store(o.state_dir, ".biofeedback.json",
                                                          "biofeedback settings"));
  }

  void begin_stop(std::string_view why) {
    if (stopping.exchange(true)) return;
    spdlog::info("shutting down ({}): closing listeners and sessions", why);
    boost::system::error_code ec;
    signals.cancel(ec);
    for (auto& l : listeners) l->close();
    hub.shutdown_sessions();
    out_work.reset();  // out_ioc returns once the sessions have closed
    // If a peer does not let go, stop the loop after a grace period.
    grace = std::thread([this] {
      std::unique_lock lock(mu);
      if (!cv.wait_for(lock, std::chrono::seconds(3), [this] { return finished; })) {
        spdlog::warn("shutdown: sessions still open after 3 s, stopping the event loop");
        ioc.stop();
        out_ioc.stop();
      }
    });
  }

  void finish() {
    {
      std::lock_guard lock(mu);
      finished = true;
    }
    cv.notify_all();
    if (grace.joinable()) grace.join();
  }
};

Server::Server(Options options) : impl_(std::make_unique<Impl>(std::move(options))) {}

Server::~Server() { impl_->finish(); }

namespace {

core::Status write_ports_file(const std::string& path, const Ports& p) {
  const std::string tmp = path + ".tmp";
  {
    std::ofstream out(tmp, std::ios::trunc);
    out << protocol::encode_ports({p.ingest_udp, p.ingest_tcp, p.subscribe_tcp, p.http});
    if (!out.flush()) return core::Status::Error("--ports-file: cannot write " + tmp);
  }
  if (std::rename(tmp.c_str(), path.c_str()) != 0) {
    return core::Status::Error("--ports-file: cannot rename " + tmp + " to " + path);
  }
  return core::Status::Ok();
}

// --max-connections 0: a quarter of the descriptors left after a reserve, so that the
// three TCP listeners together never exhaust them and /health stays reachable.
std::size_t default_max_connections() {
  rlimit r{};
  if (::getrlimit(RLIMIT_NOFILE, &r) != 0 || r.rlim_cur == RLIM_INFINITY) return 4096;
  const auto fds = static_cast<std::size_t>(r.rlim_cur);
  return std::clamp<std::size_t>(fds > 64 ? (fds - 64) / 4 : 4, 4, 4096);
}

}  // namespace

core::Status Server::start() {
  Impl& m = *impl_;
  boost::system::error_code ec;
  const auto address = asio::ip::make_address(m.options.bind, ec);
  if (ec) return core::Status::Error("--bind: bad address '" + m.options.bind + "'");
  if (!address.is_loopback() && m.options.token.empty() && !m.options.allow_no_token) {
    return core::Status::Error("--bind " + m.options.bind +
                               " is not a loopback address: set --token (or --token-file), or "
                               "--allow-no-token true to run open to the network");
  }
  m.access.token = m.options.token;
  m.access.allowed_origins = m.options.allowed_origins;
  m.access.allowed_hosts = m.options.allowed_hosts;
  m.access.loopback_bind = address.is_loopback();
  const std::size_t max_connections =
      m.options.max_connections > 0 ? m.options.max_connections : default_max_connections();
  LimitCounters& limits = m.metrics.limits;
  limits.set(Limit::Subscribers, static_cast<std::int64_t>(m.options.max_subscribers));
  limits.set(Limit::Subjects, static_cast<std::int64_t>(m.options.max_subjects));
  limits.set(Limit::MessageBytes, static_cast<std::int64_t>(m.options.max_message_bytes));
  limits.set(Limit::HeaderBytes, static_cast<std::int64_t>(m.options.max_header_bytes));
  limits.set(Limit::BodyBytes, static_cast<std::int64_t>(m.options.max_body_bytes));
  m.metrics.metrics_max_subjects = m.options.metrics_max_subjects;
  m.hub.load_state();
  // One frame thread: a frame runs in the handler that read it (Ingest::set_run_inline).
  m.ingest.set_run_inline(m.options.threads == 1);

  const ListenerLimits listener{max_connections, m.options.max_message_bytes, &limits};
  SubscriberOptions sub;
  sub.session_context = &m.out_ioc;
  sub.limits.queue_length = m.options.queue_length;
  sub.limits.stall_timeout = std::chrono::milliseconds(m.options.stall_timeout_ms);
  sub.send_buffer_bytes = m.options.subscriber_sndbuf;
  sub.listener = listener;
  sub.max_header_bytes = m.options.max_header_bytes;
  sub.max_body_bytes = m.options.max_body_bytes;
  sub.access = &m.access;

  auto fail = [&](const core::Status& st) {
    for (auto& l : m.listeners) l->close();
    m.listeners.clear();
    return st;
  };
  auto udp_l =
      start_udp_ingest(m.ioc, udp::endpoint(address, m.options.ingest_udp), m.ingest, listener);
  if (!udp_l.ok()) return fail(udp_l.status());
  m.listeners.push_back(*udp_l);
  auto tcp_l =
      start_tcp_ingest(m.ioc, tcp::endpoint(address, m.options.ingest_tcp), m.ingest, listener);
  if (!tcp_l.ok()) return fail(tcp_l.status());
  m.listeners.push_back(*tcp_l);
  auto sub_l = start_tcp_subscribers(m.ioc, tcp::endpoint(address, m.options.subscribe_tcp), m.hub,
                                     m.ingest, sub);
  if (!sub_l.ok()) return fail(sub_l.status());
  m.listeners.push_back(*sub_l);
  auto http_l = start_http(m.ioc, tcp::endpoint(address, m.options.http), m.hub, sub);
  if (!http_l.ok()) return fail(http_l.status());
  m.listeners.push_back(*http_l);

  m.ports = Ports{(*udp_l)->port(), (*tcp_l)->port(), (*sub_l)->port(), (*http_l)->port()};
  spdlog::info(
      "pigstream-server listening on {}: ingest udp {} tcp {}, subscribers tcp {}, http {} "
      "(web display http://{}:{}/, WebSocket /ws); {}+{} thread(s), max {} subjects, queue {}, "
      "stall timeout {} ms",
      m.options.bind, m.ports.ingest_udp, m.ports.ingest_tcp, m.ports.subscribe_tcp, m.ports.http,
      m.options.bind, m.ports.http, m.options.threads, m.options.subscriber_threads,
      m.options.max_subjects, m.options.queue_length, m.options.stall_timeout_ms);
#ifdef PIGSTREAM_HAVE_NATS
  if (!m.options.nats.url.empty()) {
    char host[256] = "localhost";
    ::gethostname(host, sizeof host - 1);
    m.nats = std::make_unique<NatsNode>(
        m.options.nats, std::string(host) + ":" + std::to_string(m.ports.http), m.hub, m.ingest,
        m.out_ioc, static_cast<NatsSiteStore&>(*m.store),
        static_cast<NatsSiteStore&>(*m.biofeedback_store));
    if (auto st = m.nats->start(); !st.ok()) return fail(st);
  }
#endif
  spdlog::info(
      "access: token {}, Origin same-origin{}, Host {}; limits: {} connections per listener, {} "
      "subscribers, {} B messages, {} B headers, {} B bodies; subjects {}, idle expiry {} s, "
      "frame jump {}",
      m.access.token.empty() ? "none" : "required",
      m.access.allowed_origins.empty() ? "" : " + list",
      !m.access.allowed_hosts.empty() ? "listed" : (m.access.loopback_bind ? "loopback" : "any"),
      max_connections, m.options.max_subscribers, m.options.max_message_bytes,
      m.options.max_header_bytes, m.options.max_body_bytes,
      m.options.subjects.empty() ? "any" : std::to_string(m.options.subjects.size()) + " allowed",
      m.options.subject_expiry_s, m.options.max_frame_jump);
  m.hub.start_expiry();
  if (!m.options.ports_file.empty()) {
    if (auto st = write_ports_file(m.options.ports_file, m.ports); !st.ok()) return fail(st);
  }
  m.signals.async_wait([this](const boost::system::error_code& e, int signo) {
    if (e) return;
    impl_->begin_stop(signo == SIGINT ? "SIGINT" : "SIGTERM");
  });
  return core::Status::Ok();
}

void Server::run() {
  Impl& m = *impl_;
  std::vector<std::thread> threads;
  for (int i = 0; i < m.options.subscriber_threads; ++i) {
    threads.emplace_back([&m] { m.out_ioc.run(); });
  }
  // After the subscriber threads started (they keep the nice they were started with); the
  // other frame threads inherit this thread's.
  apply_frame_nice(m.options.frame_nice);
  for (int i = 1; i < m.options.threads; ++i) threads.emplace_back([&m] { m.ioc.run(); });
  m.ioc.run();
  for (auto& t : threads) t.join();
#ifdef PIGSTREAM_HAVE_NATS
  if (m.nats) m.nats->stop();
#endif
  m.finish();
  spdlog::info("pigstream-server stopped");
}

void Server::stop() {
  asio::post(impl_->ioc, [this] { impl_->begin_stop("stop requested"); });
}

Ports Server::ports() const { return impl_->ports; }

}  // namespace pigstream::server
