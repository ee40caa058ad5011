// Test plumbing for integration tests that run the REAL pigstream-server on loopback:
// spawn it with port 0 everywhere and --ports-file, read its ports, HTTP requests, a TCP
// line reader with deadlines, a UDP sender, /metrics lookups. Plain POSIX sockets (no
// Asio), blocking with timeouts. Reusable by any test (browser, clients): link
// pigstream::server_harness. Each object has one owner thread; not thread-safe.
#pragma once

#include <chrono>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace pigstream::testing {

struct ServerPorts {
  std::uint16_t ingest_udp = 0, ingest_tcp = 0, subscribe_tcp = 0, http = 0;
};

class ServerProcess {
 public:
  // Starts build/bin/pigstream-server with every port 0 and --ports-file in `work_dir`
  // (a fresh temporary directory when empty), plus `extra_args`; waits until the ports
  // file appears (the server writes it once every listener is open). nullptr + a message
  // in `error` when it does not start within `timeout`. fd_limit > 0: its RLIMIT_NOFILE.
  static std::unique_ptr<ServerProcess> start(
      const std::vector<std::string>& extra_args, std::string* error,
      std::filesystem::path work_dir = {},
      std::chrono::milliseconds timeout = std::chrono::seconds(30), int fd_limit = 0);
  // SIGTERM, then SIGKILL if it has not exited after 10 s. A temporary directory made by
  // start() is removed, unless the current test has failed (its server.log is kept).
  ~ServerProcess();
  ServerProcess(const ServerProcess&) = delete;
  ServerProcess& operator=(const ServerProcess&) = delete;

  const ServerPorts& ports() const { return ports_; }
  int pid() const { return pid_; }
  const std::filesystem::path& dir() const { return dir_; }
  // The --ports-file this server wrote (for programs that read it).
  std::string ports_file() const { return (dir_ / "ports.json").string(); }
  // Sends `signal` and waits; returns the exit code (128+N if killed by signal N), or
  // nullopt if it did not exit within `timeout`.
  std::optional<int> stop(int signal, std::chrono::milliseconds timeout = std::chrono::seconds(10));
  bool running();
  std::string log() const;  // its stderr so far

 private:
  ServerProcess() = default;
  int pid_ = -1;
  std::optional<int> exit_code_;
  ServerPorts ports_;
  std::filesystem::path dir_;
  bool own_dir_ = false;
};

struct HttpReply {
  int status = 0;  // 0: no answer (connection failed or timed out)
  std::string headers;
  std::string body;
};
// One request on a fresh connection (Connection: close).
HttpReply http_request(std::uint16_t port, std::string_view method, std::string_view target,
                       std::string_view body = {},
                       std::chrono::milliseconds timeout = std::chrono::seconds(10));
// The same with `headers` (each line ending "\r\n", Host included) instead of the Host line.
HttpReply http_request_with(std::uint16_t port, std::string_view method, std::string_view target,
                            std::string_view headers, std::string_view body = {},
                            std::chrono::milliseconds timeout = std::chrono::seconds(10));
// Sends `request` as is on a fresh connection and reads the answer until the server closes
// (or `timeout`; an upgrade answer is returned when the server stops sending).
HttpReply http_exchange(std::uint16_t port, std::string_view request,
                        std::chrono::milliseconds timeout = std::chrono::seconds(10));
inline HttpReply http_get(std::uint16_t port, std::string_view target) {
  return http_request(port, "GET", target);
}

// A TCP client reading newline-delimited messages.
class LineClient {
 public:
  // receive_buffer > 0 sets SO_RCVBUF before connecting (to make a slow reader's
  // backlog reach the server quickly).
  static std::unique_ptr<LineClient> connect(std::uint16_t port, int receive_buffer = 0);
  ~LineClient();
  LineClient(const LineClient&) = delete;
  LineClient& operator=(const LineClient&) = delete;

  bool send(std::string_view bytes);  // all of it, or false
  // The next line without "\n"; nullopt on timeout or when the peer closed (see eof()).
  std::optional<std::string> read_line(std::chrono::milliseconds timeout);
  bool eof() const { return eof_; }
  // True if the peer closes (EOF or reset) within `timeout`, discarding what arrives.
  bool wait_closed(std::chrono::milliseconds timeout);
  void close();

 private:
  explicit LineClient(int fd) : fd_(fd) {}
  int fd_ = -1;
  std::string buffer_;
  bool eof_ = false;
};

class UdpSender {
 public:
  explicit UdpSender(std::uint16_t port);
  ~UdpSender();
  UdpSender(const UdpSender&) = delete;
  UdpSender& operator=(const UdpSender&) = delete;
  bool send(std::string_view datagram);

 private:
  int fd_ = -1;
  std::uint16_t port_;
};

// The value of the sample `series` (e.g. `pigstream_frames_in_total{subject="S01",
// transport="udp"}`, labels exactly as the server writes them) in Prometheus text.
std::optional<double> metric(const std::string& metrics_text, std::string_view series);
// GET /metrics and look one series up (nullopt if absent or no answer).
std::optional<double> metric(std::uint16_t http_port, std::string_view series);

void sleep_for_ms(int ms);
void sleep_for_us(int us);

// Sleeps until `pred()` is true or `timeout` passes; returns pred()'s last value.
template <class Pred>
bool eventually(Pred pred, std::chrono::milliseconds timeout = std::chrono::seconds(10)) {
  const auto end = std::chrono::steady_clock::now() + timeout;
  while (true) {
    if (pred()) return true;
    if (std::chrono::steady_clock::now() > end) return false;
    sleep_for_ms(20);
  }
}
}  // namespace pigstream::testing
