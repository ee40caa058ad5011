// pigstream-bench relay / e2e (e2e.hpp): the do-nothing relay and the end-to-end driver.
// POSIX sockets and epoll only; the driver talks to the programs over loopback exactly as
// a bridge and subscribers do (UDP or TCP marker frames in, TCP or WebSocket lines out).
#include "e2e.hpp"

#include "harness.hpp"
#include "pigstream/core/rotation.hpp"
#include "pigstream/core/types.hpp"
#include "pigstream/protocol/messages.hpp"
#include "pose.hpp"

#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <signal.h>
#include <sys/epoll.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <memory>
#include <optional>
#include <sstream>
#include <string>
#include <string_view>
#include <thread>
#include <vector>

namespace pigstream::bench {

std::int64_t now_ns() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}

void pace_until(std::int64_t deadline) {
  const std::int64_t sleep_until = deadline - 50'000;
  if (now_ns() < sleep_until) {
    timespec ts{static_cast<time_t>(sleep_until / 1'000'000'000),
                static_cast<long>(sleep_until % 1'000'000'000)};
    clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr);
  }
  while (now_ns() < deadline) {
  }
}

namespace {

// Where the value of `"key":` starts in `s` (npos when absent).
std::size_t value_at(std::string_view s, std::string_view key) {
  for (std::size_t at = s.find(key); at != std::string_view::npos; at = s.find(key, at + 1)) {
    const std::size_t end = at + key.size();
    if (at > 0 && s[at - 1] == '"' && end + 1 < s.size() && s[end] == '"' && s[end + 1] == ':')
      return end + 2;
  }
  return std::string_view::npos;
}

}  // namespace

std::optional<std::int64_t> int_field(std::string_view s, std::string_view key) {
  std::size_t i = value_at(s, key);
  if (i == std::string_view::npos) return std::nullopt;
  if (i >= s.size() || s[i] < '0' || s[i] > '9') return std::nullopt;
  std::int64_t v = 0;
  for (; i < s.size() && s[i] >= '0' && s[i] <= '9'; ++i) v = v * 10 + (s[i] - '0');
  return v;
}

std::string_view string_field(std::string_view s, std::string_view key) {
  const std::size_t at = value_at(s, key);
  if (at == std::string_view::npos || at >= s.size() || s[at] != '"') return {};
  const auto from = at + 1;
  const auto end = s.find('"', from);
  if (end == std::string_view::npos) return {};
  return s.substr(from, end - from);
}

namespace {

int listen_on_loopback(int type, std::uint16_t& port) {
  const int fd = socket(AF_INET, type | SOCK_NONBLOCK | SOCK_CLOEXEC, 0);
  if (fd < 0) return -1;
  const int one = 1;
  setsockopt(fd, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  socklen_t len = sizeof a;
  if (bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0 ||
      (type == SOCK_STREAM && listen(fd, 512) != 0) ||
      getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len) != 0) {
    close(fd);
    return -1;
  }
  port = ntohs(a.sin_port);
  return fd;
}

}  // namespace

int connect_loopback(int type, std::uint16_t port) {
  const int fd = socket(AF_INET, type | SOCK_CLOEXEC, 0);
  if (fd < 0) return -1;
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  a.sin_port = htons(port);
  if (connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0) {
    close(fd);
    return -1;
  }
  if (type == SOCK_STREAM) {
    const int one = 1;
    setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
  }
  return fd;
}

namespace {

bool write_file_atomically(const std::string& path, const std::string& text) {
  const std::string tmp = path + ".tmp";
  {
    std::ofstream out(tmp);
    out << text;
    if (!out.flush()) return false;
  }
  return std::rename(tmp.c_str(), path.c_str()) == 0;
}

// ---------------------------------------------------------------- relay

constexpr std::size_t kRelayLineBytes = 2500;

// The relay's fixed line for one marker message: subject and frame copied, padded to
// kRelayLineBytes with the newline. Empty when the message has neither.
std::size_t relay_line(std::string_view msg, char* line) {
  const std::string_view subject = string_field(msg, "subject");
  const auto frame = int_field(msg, "frame");
  if (subject.empty() || !frame || subject.size() > 200) return 0;
  const int head = std::snprintf(line, kRelayLineBytes,
                                 "{\"type\":\"kinematics\",\"v\":1,\"subject\":\"%.*s\","
                                 "\"frame\":%lld,\"pad\":\"",
                                 static_cast<int>(subject.size()), subject.data(),
                                 static_cast<long long>(*frame));
  std::memset(line + head, 'x', kRelayLineBytes - static_cast<std::size_t>(head) - 3);
  std::memcpy(line + kRelayLineBytes - 3, "\"}\n", 3);
  return kRelayLineBytes;
}

}  // namespace

int relay_main(int argc, char** argv) {
  std::string ports_file;
  for (int i = 0; i + 1 < argc; ++i) {
    if (std::strcmp(argv[i], "--ports-file") == 0) ports_file = argv[i + 1];
  }
  std::uint16_t udp_port = 0, ingest_port = 0, sub_port = 0;
  const int udp = listen_on_loopback(SOCK_DGRAM, udp_port);
  const int ingest = listen_on_loopback(SOCK_STREAM, ingest_port);
  const int subl = listen_on_loopback(SOCK_STREAM, sub_port);
  if (udp < 0 || ingest < 0 || subl < 0) {
    std::perror("pigstream-bench relay: listen");
    return 1;
  }
  const int rcvbuf = 4 << 20;
  setsockopt(udp, SOL_SOCKET, SO_RCVBUF, &rcvbuf, sizeof rcvbuf);
  const int ep = epoll_create1(EPOLL_CLOEXEC);
  auto watch = [&](int fd) {
    epoll_event ev{};
    ev.events = EPOLLIN;
    ev.data.fd = fd;
    epoll_ctl(ep, EPOLL_CTL_ADD, fd, &ev);
  };
  watch(udp);
  watch(ingest);
  watch(subl);
  char ports[160];
  std::snprintf(ports, sizeof ports,
                "{\"ingest_udp\":%u,\"ingest_tcp\":%u,\"subscribe_tcp\":%u,\"http\":0}\n", udp_port,
                ingest_port, sub_port);
  if (!ports_file.empty() && !write_file_atomically(ports_file, ports)) return 1;

  std::vector<int> subscribers;
  struct Bridge {
    std::string buffer;
  };
  std::vector<std::unique_ptr<Bridge>> bridges(1024);
  char line[kRelayLineBytes];
  std::vector<char> datagram(65536);
  std::uint64_t dropped = 0;
  auto fan_out = [&](std::string_view msg) {
    const std::size_t n = relay_line(msg, line);
    if (n == 0) return;
    for (std::size_t i = 0; i < subscribers.size();) {
      const ssize_t w = send(subscribers[i], line, n, MSG_NOSIGNAL | MSG_DONTWAIT);
      if (w < 0 && errno != EAGAIN && errno != EWOULDBLOCK) {
        close(subscribers[i]);
        subscribers.erase(subscribers.begin() + static_cast<std::ptrdiff_t>(i));
        continue;
      }
      if (w != static_cast<ssize_t>(n)) ++dropped;  // a do-nothing relay does not queue
      ++i;
    }
  };
  epoll_event events[64];
  for (;;) {
    const int n = epoll_wait(ep, events, 64, -1);
    if (n < 0 && errno == EINTR) continue;
    if (n < 0) return 1;
    for (int e = 0; e < n; ++e) {
      const int fd = events[e].data.fd;
      if (fd == udp) {
        for (;;) {
          const ssize_t r = recv(udp, datagram.data(), datagram.size(), 0);
          if (r < 0) break;
          fan_out(std::string_view(datagram.data(), static_cast<std::size_t>(r)));
        }
      } else if (fd == subl || fd == ingest) {
        for (;;) {
          const int c = accept4(fd, nullptr, nullptr, SOCK_NONBLOCK | SOCK_CLOEXEC);
          if (c < 0) break;
          const int one = 1;
          setsockopt(c, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
          if (fd == subl) {
            subscribers.push_back(c);
          } else if (static_cast<std::size_t>(c) < bridges.size()) {
            bridges[static_cast<std::size_t>(c)] = std::make_unique<Bridge>();
            watch(c);
          } else {
            close(c);
          }
        }
      } else {
        Bridge& b = *bridges[static_cast<std::size_t>(fd)];
        for (;;) {
          const ssize_t r = read(fd, datagram.data(), datagram.size());
          if (r == 0 || (r < 0 && errno != EAGAIN && errno != EWOULDBLOCK)) {
            epoll_ctl(ep, EPOLL_CTL_DEL, fd, nullptr);
            close(fd);
            bridges[static_cast<std::size_t>(fd)].reset();
            break;
          }
          if (r < 0) break;
          b.buffer.append(datagram.data(), static_cast<std::size_t>(r));
          std::size_t from = 0;
          for (std::size_t nl; (nl = b.buffer.find('\n', from)) != std::string::npos;
               from = nl + 1) {
            fan_out(std::string_view(b.buffer).substr(from, nl - from));
          }
          b.buffer.erase(0, from);
        }
      }
    }
  }
}

namespace {

// ---------------------------------------------------------------- driver

enum class Ingest { Udp, Tcp };
enum class Transport { Tcp, Ws };
const char* name(Ingest i) { return i == Ingest::Udp ? "udp" : "tcp"; }
const char* name(Transport t) { return t == Transport::Tcp ? "tcp" : "ws"; }

struct Config {
  int rate_hz;
  int subscribers;
  Ingest ingest;
  Transport transport;
};

struct Outcome {
  bool ran = false;
  std::string error;
  std::int64_t sent = 0;
  std::int64_t received = 0;  // lines of our subject over all subscribers
  std::int64_t lost = 0;      // frames some subscriber never got (sum over subscribers)
  std::int64_t out_of_order = 0;
  double p50_us = 0, p99_us = 0, p999_us = 0, max_us = 0;
  double target_cpu_pct = 0;  // the relay's or server's CPU while frames were sent
};

}  // namespace

Child::Child(const Target& t, const std::string& ports_file) {
  std::vector<std::string> args = t.argv;
  args.push_back("--ports-file");
  args.push_back(ports_file);
  pid_ = fork();
  if (pid_ == 0) {
    std::vector<char*> cargs;
    for (auto& a : args) cargs.push_back(a.data());
    cargs.push_back(nullptr);
    execv(cargs[0], cargs.data());
    std::_Exit(127);
  }
}

Child::~Child() {
  if (pid_ <= 0) return;
  // The run is over: no graceful shutdown is waited for (a WebSocket close handshake
  // the driver does not answer would take seconds).
  kill(pid_, SIGTERM);
  for (int i = 0; i < 50; ++i) {
    if (waitpid(pid_, nullptr, WNOHANG) == pid_) return;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  kill(pid_, SIGKILL);
  waitpid(pid_, nullptr, 0);
}

bool Child::alive() const { return pid_ > 0 && waitpid(pid_, nullptr, WNOHANG) == 0; }

double cpu_seconds(pid_t pid) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/stat");
  std::string s((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const auto close_paren = s.rfind(')');
  if (close_paren == std::string::npos) return 0;
  std::istringstream fields(s.substr(close_paren + 2));
  std::string f;
  unsigned long long utime = 0, stime = 0;
  for (int i = 3; i <= 15 && fields >> f; ++i) {
    if (i == 14) utime = std::stoull(f);
    if (i == 15) stime = std::stoull(f);
  }
  return static_cast<double>(utime + stime) / static_cast<double>(sysconf(_SC_CLK_TCK));
}

namespace {

// The value in kB of `field` ("VmRSS:") in /proc/PID/status, 0 when absent.
long status_kib(pid_t pid, const std::string& field) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/status");
  for (std::string line; std::getline(in, line);) {
    if (line.rfind(field, 0) == 0) return std::atol(line.c_str() + field.size());
  }
  return 0;
}

}  // namespace

long rss_kib(pid_t pid) { return status_kib(pid, "VmRSS:"); }
long peak_rss_kib(pid_t pid) { return status_kib(pid, "VmHWM:"); }

std::optional<Ports> wait_for_ports(const std::string& file, const Child& child) {
  for (int i = 0; i < 1000; ++i) {
    std::ifstream in(file);
    if (in) {
      std::string s((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
      Ports p;
      p.ingest_udp = static_cast<std::uint16_t>(int_field(s, "ingest_udp").value_or(0));
      p.ingest_tcp = static_cast<std::uint16_t>(int_field(s, "ingest_tcp").value_or(0));
      p.subscribe_tcp = static_cast<std::uint16_t>(int_field(s, "subscribe_tcp").value_or(0));
      p.http = static_cast<std::uint16_t>(int_field(s, "http").value_or(0));
      if (p.ingest_udp && p.subscribe_tcp) return p;
    }
    if (!child.alive()) return std::nullopt;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  return std::nullopt;
}

namespace {

// A WebSocket client connection to /ws: true once the server answered 101.
bool websocket_handshake(int fd, std::uint16_t port, std::string& rest) {
  const std::string req = "GET /ws HTTP/1.1\r\nHost: 127.0.0.1:" + std::to_string(port) +
                          "\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
                          "Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n"
                          "Sec-WebSocket-Version: 13\r\n\r\n";
  if (send(fd, req.data(), req.size(), MSG_NOSIGNAL) != static_cast<ssize_t>(req.size()))
    return false;
  std::string got;
  char buf[4096];
  while (got.find("\r\n\r\n") == std::string::npos) {
    const ssize_t r = recv(fd, buf, sizeof buf, 0);
    if (r <= 0) return false;
    got.append(buf, static_cast<std::size_t>(r));
  }
  if (got.rfind("HTTP/1.1 101", 0) != 0) return false;
  rest = got.substr(got.find("\r\n\r\n") + 4);
  return true;
}

struct Subscriber {
  int fd = -1;
  Transport transport = Transport::Tcp;
  std::string buffer;
  std::int64_t count = 0;
  std::int64_t last = -1;
  std::int64_t out_of_order = 0;
};

// The messages complete in `s.buffer` (lines, or WebSocket frames' payloads), each given to
// `on_message`; what is incomplete stays.
template <class F>
void drain_messages(Subscriber& s, F&& on_message) {
  std::string_view b = s.buffer;
  std::size_t used = 0;
  if (s.transport == Transport::Tcp) {
    for (std::size_t nl; (nl = b.find('\n', used)) != std::string_view::npos; used = nl + 1) {
      on_message(b.substr(used, nl - used));
    }
  } else {
    for (;;) {
      const std::string_view f = b.substr(used);
      if (f.size() < 2) break;
      const auto b1 = static_cast<unsigned char>(f[1]);
      std::size_t header = 2;
      std::uint64_t len = b1 & 0x7f;
      if (len == 126) {
        if (f.size() < 4) break;
        len = (static_cast<std::uint64_t>(static_cast<unsigned char>(f[2])) << 8) |
              static_cast<unsigned char>(f[3]);
        header = 4;
      } else if (len == 127) {
        if (f.size() < 10) break;
        len = 0;
        for (int i = 2; i < 10; ++i) len = (len << 8) | static_cast<unsigned char>(f[i]);
        header = 10;
      }
      if (b1 & 0x80) header += 4;  // masked (servers do not mask)
      if (f.size() < header + len) break;
      if ((static_cast<unsigned char>(f[0]) & 0x0f) == 1) on_message(f.substr(header, len));
      used += header + len;
    }
  }
  s.buffer.erase(0, used);
}

double percentile_us(const std::vector<std::int64_t>& sorted, double q) {
  if (sorted.empty()) return 0;
  const auto i = static_cast<std::size_t>(std::min<double>(
      static_cast<double>(sorted.size() - 1), std::floor(q * static_cast<double>(sorted.size()))));
  return static_cast<double>(sorted[i]) / 1000.0;
}

}  // namespace

std::vector<core::MarkerFrame> poses() {
  std::vector<core::MarkerFrame> frames;
  for (int i = 0; i < 1024; ++i) {
    frames.push_back(testpose::moved(testpose::frame(i + 1),
                                     core::rotation_z(0.01 * std::sin(i * 0.1)),
                                     core::Vec3(-12.0 * i, 0, 0)));
  }
  return frames;
}

namespace {

Outcome run_one(const Target& target, const Config& cfg, double seconds, std::int64_t frames,
                double warmup_s) {
  Outcome out;
  char dir_template[] = "/tmp/pigstream-e2e-XXXXXX";
  const char* dir = mkdtemp(dir_template);
  if (!dir) {
    out.error = "mkdtemp failed";
    return out;
  }
  const std::string ports_file = std::string(dir) + "/ports.json";
  std::optional<Ports> ports;
  {
    Child child(target, ports_file);
    ports = wait_for_ports(ports_file, child);
    if (!ports) {
      out.error = target.label + " did not start (no ports file)";
    } else if (cfg.transport == Transport::Ws && ports->http == 0) {
      out.error = target.label + " has no WebSocket port";
    } else if (cfg.ingest == Ingest::Tcp && ports->ingest_tcp == 0) {
      out.error = target.label + " has no TCP ingest port";
    }
    if (!out.error.empty()) {
      std::remove(ports_file.c_str());
      rmdir(dir);
      return out;
    }
    std::vector<Subscriber> subs(static_cast<std::size_t>(cfg.subscribers));
    const int ep = epoll_create1(EPOLL_CLOEXEC);
    for (std::size_t i = 0; i < subs.size(); ++i) {
      Subscriber& s = subs[i];
      s.transport = cfg.transport;
      s.fd = connect_loopback(SOCK_STREAM,
                              cfg.transport == Transport::Tcp ? ports->subscribe_tcp : ports->http);
      if (s.fd < 0 ||
          (cfg.transport == Transport::Ws && !websocket_handshake(s.fd, ports->http, s.buffer))) {
        out.error = "cannot connect subscriber " + std::to_string(i);
        break;
      }
      const int rcvbuf = 4 << 20;
      setsockopt(s.fd, SOL_SOCKET, SO_RCVBUF, &rcvbuf, sizeof rcvbuf);
      fcntl(s.fd, F_SETFL, fcntl(s.fd, F_GETFL) | O_NONBLOCK);
      epoll_event ev{};
      ev.events = EPOLLIN;
      ev.data.u64 = i;
      epoll_ctl(ep, EPOLL_CTL_ADD, s.fd, &ev);
    }
    const int in_fd =
        out.error.empty()
            ? connect_loopback(cfg.ingest == Ingest::Udp ? SOCK_DGRAM : SOCK_STREAM,
                               cfg.ingest == Ingest::Udp ? ports->ingest_udp : ports->ingest_tcp)
            : -1;
    if (out.error.empty() && in_fd < 0) out.error = "cannot connect the ingest socket";
    if (!out.error.empty()) {
      for (auto& s : subs)
        if (s.fd >= 0) close(s.fd);
      close(ep);
      std::remove(ports_file.c_str());
      rmdir(dir);
      return out;
    }
    // Let the server register the subscribers before the first frame.
    std::this_thread::sleep_for(std::chrono::milliseconds(200));

    const std::int64_t n = frames > 0 ? frames : static_cast<std::int64_t>(seconds * cfg.rate_hz);
    const std::int64_t warm = static_cast<std::int64_t>(warmup_s * cfg.rate_hz);
    const std::int64_t first_frame = 1000;
    const std::string subject = "e2e-" + std::to_string(getpid());
    std::vector<std::atomic<std::int64_t>> sent_at(static_cast<std::size_t>(n));
    for (auto& a : sent_at) a.store(0, std::memory_order_relaxed);
    std::vector<std::int64_t> latencies;
    latencies.reserve(static_cast<std::size_t>(std::max<std::int64_t>(0, n - warm)) * subs.size());
    std::atomic<bool> stop{false};

    std::thread receiver([&] {
      epoll_event events[64];
      char buf[1 << 16];
      while (!stop.load(std::memory_order_relaxed)) {
        const int k = epoll_wait(ep, events, 64, 20);
        for (int e = 0; e < k; ++e) {
          Subscriber& s = subs[events[e].data.u64];
          for (;;) {
            const ssize_t r = recv(s.fd, buf, sizeof buf, 0);
            if (r <= 0) break;
            const std::int64_t t = now_ns();
            s.buffer.append(buf, static_cast<std::size_t>(r));
            drain_messages(s, [&](std::string_view m) {
              if (m.find("\"type\":\"kinematics\"") == std::string_view::npos) return;
              if (string_field(m, "subject") != subject) return;
              const auto f = int_field(m, "frame");
              if (!f || *f < first_frame || *f >= first_frame + n) return;
              const std::int64_t idx = *f - first_frame;
              if (idx <= s.last) ++s.out_of_order;
              s.last = std::max(s.last, idx);
              ++s.count;
              const std::int64_t at =
                  sent_at[static_cast<std::size_t>(idx)].load(std::memory_order_acquire);
              if (idx >= warm && at > 0) latencies.push_back(t - at);
            });
          }
        }
      }
    });

    const auto frames_sent = poses();
    std::string msg;
    const std::int64_t period = static_cast<std::int64_t>(1e9 / cfg.rate_hz);
    const double cpu0 = cpu_seconds(child.pid());
    const std::int64_t start = now_ns() + 1'000'000;
    for (std::int64_t i = 0; i < n; ++i) {
      core::MarkerFrame f = frames_sent[static_cast<std::size_t>(i % 1024)];
      f.frame = first_frame + i;
      f.time = static_cast<double>(i) / cfg.rate_hz;
      msg.clear();
      protocol::encode_markers(subject, f, msg);
      if (cfg.ingest == Ingest::Tcp) msg += '\n';
      pace_until(start + i * period);
      sent_at[static_cast<std::size_t>(i)].store(now_ns(), std::memory_order_release);
      const ssize_t w = send(in_fd, msg.data(), msg.size(), MSG_NOSIGNAL);
      if (w == static_cast<ssize_t>(msg.size())) ++out.sent;
    }
    const double send_s = static_cast<double>(now_ns() - start) / 1e9;
    const double cpu1 = cpu_seconds(child.pid());
    // Drain what is still on its way (a subscriber that keeps up is far below this).
    std::this_thread::sleep_for(std::chrono::milliseconds(300));
    stop = true;
    receiver.join();
    close(in_fd);
    for (auto& s : subs) {
      out.received += s.count;
      out.lost += std::max<std::int64_t>(0, out.sent - s.count);
      out.out_of_order += s.out_of_order;
      close(s.fd);
    }
    close(ep);
    std::sort(latencies.begin(), latencies.end());
    out.p50_us = percentile_us(latencies, 0.50);
    out.p99_us = percentile_us(latencies, 0.99);
    out.p999_us = percentile_us(latencies, 0.999);
    out.max_us = latencies.empty() ? 0 : static_cast<double>(latencies.back()) / 1000.0;
    out.target_cpu_pct = send_s > 0 ? 100.0 * (cpu1 - cpu0) / send_s : 0;
    out.ran = true;
  }
  std::remove(ports_file.c_str());
  rmdir(dir);
  return out;
}

std::string config_key(const Config& c) {
  return std::string(name(c.ingest)) + "_" + name(c.transport) + "_" + std::to_string(c.rate_hz) +
         "hz_" + std::to_string(c.subscribers) + "subs";
}

}  // namespace

std::string default_server(const std::string& self_path) {
  const auto slash = self_path.rfind('/');
  return (slash == std::string::npos ? std::string(".") : self_path.substr(0, slash)) +
         "/pigstream-server";
}

std::vector<int> int_list(const char* s) {
  std::vector<int> v;
  std::stringstream in(s);
  for (std::string item; std::getline(in, item, ',');) v.push_back(std::atoi(item.c_str()));
  return v;
}

Target relay_target(const std::string& self_path) { return {"relay", {self_path, "relay"}}; }

Target server_target(const std::string& server, const std::vector<std::string>& extra) {
  Target t{"server",
           {server, "--bind", "127.0.0.1", "--ingest-udp", "0", "--ingest-tcp", "0",
            "--subscribe-tcp", "0", "--http", "0", "--log-level", "warn"}};
  t.argv.insert(t.argv.end(), extra.begin(), extra.end());
  return t;
}

namespace {

struct Pair {
  Config config;
  Outcome relay, server;  // with repeats: the median of each figure over the runs
  int runs = 1;
};

void print_outcome(const Config& c, const char* who, const Outcome& o) {
  if (!o.ran) {
    std::printf("%-34s %-6s error: %s\n", config_key(c).c_str(), who, o.error.c_str());
    return;
  }
  std::printf(
      "%-34s %-6s p50 %8.1f  p99 %8.1f  p99.9 %8.1f  max %9.1f us  sent %lld  lost %lld  "
      "reordered %lld  cpu %5.1f%%\n",
      config_key(c).c_str(), who, o.p50_us, o.p99_us, o.p999_us, o.max_us,
      static_cast<long long>(o.sent), static_cast<long long>(o.lost),
      static_cast<long long>(o.out_of_order), o.target_cpu_pct);
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  const std::size_t n = v.size();
  return n == 0 ? 0 : (n % 2 ? v[n / 2] : (v[n / 2 - 1] + v[n / 2]) / 2);
}

// The runs of one program combined: each percentile and the CPU the median over the runs,
// the largest max, counts summed (docs/benchmarks.md, "End to end"). It ran only if every
// run ran: a failed run fails the whole (its error kept), never shrinks the sample.
Outcome combine(const std::vector<Outcome>& runs) {
  Outcome out;
  out.ran = !runs.empty();
  std::vector<double> p50, p99, p999, max, cpu;
  for (std::size_t r = 0; r < runs.size(); ++r) {
    const Outcome& o = runs[r];
    if (!o.ran) {
      if (out.ran) out.error = "run " + std::to_string(r + 1) + ": " + o.error;
      out.ran = false;
      continue;
    }
    out.sent += o.sent;
    out.received += o.received;
    out.lost += o.lost;
    out.out_of_order += o.out_of_order;
    p50.push_back(o.p50_us);
    p99.push_back(o.p99_us);
    p999.push_back(o.p999_us);
    max.push_back(o.max_us);
    cpu.push_back(o.target_cpu_pct);
  }
  out.p50_us = median(p50);
  out.p99_us = median(p99);
  out.p999_us = median(p999);
  out.max_us = max.empty() ? 0 : *std::max_element(max.begin(), max.end());
  out.target_cpu_pct = median(cpu);
  return out;
}

// Relay then server for each configuration, `repeat` times alternating (a fresh process
// each run); the relay has no WebSocket: a WebSocket configuration is compared with the
// relay's TCP subscribers at the same rate. `repeats_of` gives each configuration's count.
template <typename RepeatsOf>
std::vector<Pair> run_matrix(const std::string& self_path, const std::string& server,
                             const std::vector<Config>& configs, double seconds,
                             std::int64_t frames, double warmup_s, bool print,
                             RepeatsOf repeats_of) {
  const Target relay = relay_target(self_path);
  const Target srv = server_target(server);
  std::vector<Pair> pairs;
  for (const Config& c : configs) {
    const int repeat = std::max(1, repeats_of(c));
    Config relay_cfg = c;
    relay_cfg.transport = Transport::Tcp;
    std::vector<Outcome> relay_runs, server_runs;
    for (int r = 0; r < repeat; ++r) {
      relay_runs.push_back(run_one(relay, relay_cfg, seconds, frames, warmup_s));
      server_runs.push_back(run_one(srv, c, seconds, frames, warmup_s));
      if (print) {
        print_outcome(c, "relay", relay_runs.back());
        print_outcome(c, "server", server_runs.back());
        std::fflush(stdout);
      }
    }
    Pair p{c, combine(relay_runs), combine(server_runs), repeat};
    if (print) {
      if (repeat > 1) {
        std::printf("%-34s median of %d runs:\n", config_key(c).c_str(), repeat);
        print_outcome(c, "relay", p.relay);
        print_outcome(c, "server", p.server);
      }
      if (p.relay.ran && p.server.ran && p.relay.p50_us > 0 && p.relay.p99_us > 0) {
        std::printf("%-34s ratio  p50 %5.2f  p99 %5.2f  p99.9 %5.2f%s\n", config_key(c).c_str(),
                    p.server.p50_us / p.relay.p50_us, p.server.p99_us / p.relay.p99_us,
                    p.relay.p999_us > 0 ? p.server.p999_us / p.relay.p999_us : 0.0,
                    repeat > 1 ? "  (of the medians)" : "");
      }
      std::fflush(stdout);
    }
    pairs.push_back(p);
  }
  return pairs;
}

constexpr const char* kE2eUsage =
    "Usage: pigstream-bench e2e [options]\n"
    "Starts the do-nothing relay and pigstream-server in turn, sends each the same paced\n"
    "marker frames, reads the kinematics lines with the same subscribers and prints latency\n"
    "(send -> line received) p50/p99/p99.9/max, loss, reordering, the program's CPU and the\n"
    "server/relay ratios (docs/benchmarks.md).\n\n"
    "Options:\n"
    "  --server PATH      pigstream-server binary (default: beside pigstream-bench)\n"
    "  --rates LIST       frames/s, e.g. 100,1000,5000 (default 1000)\n"
    "  --subs LIST        subscribers per run, e.g. 1,16,64 (default 1,16,64)\n"
    "  --ingest LIST      udp,tcp (default udp)\n"
    "  --transport LIST   tcp,ws subscribers (default tcp)\n"
    "  --seconds S        sending time per run (default 4)\n"
    "  --warmup S         seconds left out of the percentiles (default 0.5)\n"
    "  --repeat N         run each configuration N times, relay and server alternating, and\n"
    "                     compare the medians of each percentile (default 1)\n"
    "  --frames N         send exactly N frames per run instead (a functional check)\n"
    "  --require-all      exit 1 unless every subscriber got every frame\n";

}  // namespace

int e2e_main(int argc, char** argv, const std::string& self_path) {
  std::string server = default_server(self_path);
  std::vector<int> rates{1000}, subs{1, 16, 64};
  std::vector<Ingest> ingests{Ingest::Udp};
  std::vector<Transport> transports{Transport::Tcp};
  double seconds = 4, warmup = 0.5;
  std::int64_t frames = 0;
  int repeat = 1;
  bool require_all = false;
  for (int i = 0; i < argc; ++i) {
    const std::string a = argv[i];
    const char* v = i + 1 < argc ? argv[i + 1] : nullptr;
    if (a == "-h" || a == "--help") {
      std::fputs(kE2eUsage, stdout);
      return 0;
    } else if (a == "--require-all") {
      require_all = true;
    } else if (!v) {
      std::fprintf(stderr, "pigstream-bench e2e: error: %s needs a value or is unknown\n",
                   a.c_str());
      return 2;
    } else if (a == "--server") {
      server = v, ++i;
    } else if (a == "--rates") {
      rates = int_list(v), ++i;
    } else if (a == "--subs") {
      subs = int_list(v), ++i;
    } else if (a == "--seconds") {
      seconds = std::atof(v), ++i;
    } else if (a == "--warmup") {
      warmup = std::atof(v), ++i;
    } else if (a == "--repeat") {
      repeat = std::atoi(v), ++i;
      if (repeat < 1 || repeat > 100) {
        std::fprintf(stderr, "pigstream-bench e2e: error: --repeat %s out of 1..100\n", v);
        return 2;
      }
    } else if (a == "--frames") {
      frames = std::atoll(v), ++i;
    } else if (a == "--ingest" || a == "--transport") {
      std::stringstream in(v);
      if (a == "--ingest") ingests.clear();
      if (a == "--transport") transports.clear();
      for (std::string item; std::getline(in, item, ',');) {
        if (a == "--ingest" && (item == "udp" || item == "tcp")) {
          ingests.push_back(item == "udp" ? Ingest::Udp : Ingest::Tcp);
        } else if (a == "--transport" && (item == "tcp" || item == "ws")) {
          transports.push_back(item == "tcp" ? Transport::Tcp : Transport::Ws);
        } else {
          std::fprintf(stderr, "pigstream-bench e2e: error: %s: unknown value %s\n", a.c_str(),
                       item.c_str());
          return 2;
        }
      }
      ++i;
    } else {
      std::fprintf(stderr, "pigstream-bench e2e: error: unknown option %s\n", a.c_str());
      return 2;
    }
  }
  for (int r : rates) {
    if (r <= 0 || r > 100000) {
      std::fprintf(stderr, "pigstream-bench e2e: error: rate %d out of 1..100000\n", r);
      return 2;
    }
  }
  for (int s : subs) {
    if (s <= 0 || s > 1000) {
      std::fprintf(stderr, "pigstream-bench e2e: error: subscribers %d out of 1..1000\n", s);
      return 2;
    }
  }
  std::vector<Config> configs;
  for (Ingest in : ingests)
    for (Transport t : transports)
      for (int r : rates)
        for (int s : subs) configs.push_back({r, s, in, t});
  const auto pairs = run_matrix(self_path, server, configs, seconds, frames, warmup, true,
                                [repeat](const Config&) { return repeat; });
  bool ok = true;
  for (const auto& p : pairs) {
    ok = ok && p.relay.ran && p.server.ran && p.server.received > 0 && p.relay.received > 0;
    if (require_all) ok = ok && p.server.lost == 0 && p.relay.lost == 0;
  }
  return ok ? 0 : 1;
}

constexpr int kJsonTargetRepeats = 3;

std::vector<Figure> e2e_figures(const std::string& self_path, const std::string& server) {
  std::vector<Config> configs;
  for (int r : {100, 1000, 5000})
    for (int s : {1, 16, 64}) configs.push_back({r, s, Ingest::Udp, Transport::Tcp});
  for (int s : {1, 16, 64}) configs.push_back({1000, s, Ingest::Tcp, Transport::Tcp});
  for (int s : {1, 16, 64}) configs.push_back({1000, s, Ingest::Udp, Transport::Ws});
  // The rows of issue 13's target (1000 Hz, UDP in, TCP out) are run kJsonTargetRepeats
  // times alternating and compared by their medians: one 3 s run's p99 is its 30 slowest
  // frames per subscriber, which one scheduling stall of either program decides.
  const auto target_row = [](const Config& c) {
    return c.rate_hz == 1000 && c.ingest == Ingest::Udp && c.transport == Transport::Tcp;
  };
  const auto pairs = run_matrix(
      self_path, server.empty() ? default_server(self_path) : server, configs, 3.0, 0, 0.5, false,
      [&](const Config& c) { return target_row(c) ? kJsonTargetRepeats : 1; });
  std::vector<Figure> figs;
  for (const auto& p : pairs) {
    const std::string k = config_key(p.config);
    auto add = [&](const std::string& prefix, const Outcome& o) {
      if (!o.ran) return;
      figs.push_back({prefix + k + "_p50_us", o.p50_us});
      figs.push_back({prefix + k + "_p99_us", o.p99_us});
      figs.push_back({prefix + k + "_p999_us", o.p999_us});
      figs.push_back({prefix + k + "_max_us", o.max_us});
      figs.push_back({prefix + k + "_lost_frames", static_cast<double>(o.lost)});
      figs.push_back({prefix + k + "_cpu_pct", o.target_cpu_pct});
    };
    add("e2e_", p.server);
    add("relay_", p.relay);
    figs.push_back({"e2e_runs_" + k, static_cast<double>(p.runs)});
    if (p.server.ran && p.relay.ran && p.relay.p50_us > 0 && p.relay.p99_us > 0) {
      figs.push_back({"e2e_ratio_" + k + "_p50", p.server.p50_us / p.relay.p50_us});
      figs.push_back({"e2e_ratio_" + k + "_p99", p.server.p99_us / p.relay.p99_us});
    }
  }
  return figs;
}

}  // namespace pigstream::bench
