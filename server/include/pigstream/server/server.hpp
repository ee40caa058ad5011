// pigstream-server as a library: options (flags and --config JSON, docs/server.md) and the
// Server that owns the io_context, its threads, the listeners and the subjects.
// Server: construct, start() (opens every listener, loads --state-dir, writes
// --ports-file), run() (blocks on the calling thread plus the other worker threads
// until stop()). stop() is thread-safe and async-signal-safe use is not required: the server
// installs its own SIGINT/SIGTERM handling through Asio.
#pragma once

#include "pigstream/core/model.hpp"
#include "pigstream/core/status.hpp"
#include "pigstream/core/types.hpp"

#include <cstdint>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

namespace pigstream::server {

struct Options {
  std::string bind = "127.0.0.1";
  std::uint16_t ingest_udp = 9870;
  std::uint16_t ingest_tcp = 9871;
  std::uint16_t subscribe_tcp = 9872;
  std::uint16_t http = 9873;
  std::string state_dir;   // empty: calibrations are not persisted
  std::string ports_file;  // empty: not written
  std::size_t max_subjects = 64;
  core::InputConvention input;
  std::size_t queue_length = 1024;        // per-subscriber queue, messages
  std::uint32_t stall_timeout_ms = 5000;  // no write progress for this long: disconnect
  int subscriber_sndbuf = 0;              // SO_SNDBUF of subscriber sockets; 0: OS default
  int threads = 1;                        // ingest, pipelines and HTTP (one io_context)
  int subscriber_threads = 1;             // subscriber sessions' writes (a second io_context)
  int frame_nice = -5;  // nice value the frame threads ask for (0: left as started; docs/server.md)
  std::string log_level = "info";
  core::CalibrationLimits calibration_limits;  // --lock-min-frames, --lock-max-*-motion
  struct Nats {                                // --nats* (docs/scaling.md)
    std::string url;                           // empty: no NATS
    std::string id;                            // name in leases; empty: HOST:HTTP-PORT
    std::size_t queue_length = 8192;           // messages waiting to be published
    std::uint32_t lease_ttl_ms = 3000;         // a dead server's subjects free after this
    bool record = false;                       // JetStream stream of markers+kinematics
    std::uint64_t record_max_age_s = 0;        // 0: no age limit
    std::uint64_t record_max_bytes = 0;        // 0: no size limit
  } nats;

  // Security and limits (docs/security.md).
  std::string token;                         // --token / --token-file; empty: none
  bool allow_no_token = false;               // --allow-no-token: waive it on a non-loopback bind
  std::vector<std::string> allowed_origins;  // --allowed-origins, besides the same origin
  std::vector<std::string> allowed_hosts;    // --allowed-hosts (Host header names)
  std::size_t max_connections = 0;           // per TCP listener; 0: from RLIMIT_NOFILE
  std::size_t max_subscribers = 256;         // TCP + WebSocket
  std::size_t max_message_bytes = 65536;     // datagram, line, WebSocket message
  std::size_t max_header_bytes = 8192;       // HTTP request header
  std::size_t max_body_bytes = 1 << 20;      // HTTP request body
  std::vector<std::string> subjects;         // --subjects allow-list; empty: any name
  std::uint32_t subject_expiry_s = 300;      // idle uncalibrated subjects removed; 0: never
  std::int64_t max_frame_jump = 250;         // frame-number jump starting a new sequence
  std::size_t metrics_max_subjects = 1000;   // per-subject /metrics series (the rest summed)
};

// Parses the command line (and --config FILE; flags given on the command line win).
// Returns the options, or a one-line error (a positional argument is one). With --help or
// --version, `help` receives the text and the result is an error whose message is empty.
core::Result<Options> parse_options(int argc, const char* const* argv, std::string* help);
// The --config JSON text (already read from `path`, which only names it in errors) applied
// onto `o`. A pure function over the bytes (tests/fuzz/ drives it); thread-safe.
core::Status parse_config_text(Options& o, std::string_view json_text, const std::string& path);

struct Ports {
  std::uint16_t ingest_udp = 0, ingest_tcp = 0, subscribe_tcp = 0, http = 0;
};

class Server {
 public:
  explicit Server(Options options);
  ~Server();
  Server(const Server&) = delete;
  Server& operator=(const Server&) = delete;

  // Opens every listener; on failure nothing stays open and the reason is returned.
  core::Status start();
  // Runs until stop() (or SIGINT/SIGTERM) and a graceful shutdown complete.
  void run();
  // Thread-safe: stop accepting, flush and close sessions, let run() return.
  void stop();
  Ports ports() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace pigstream::server
