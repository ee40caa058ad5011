#include "harness.hpp"

#include "refdata.hpp"

#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <sys/resource.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>
#include <cerrno>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <sstream>
#include <thread>

namespace pigstream::testing {

namespace {

using Clock = std::chrono::steady_clock;

std::string read_file(const std::filesystem::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

std::optional<std::uint16_t> json_port(const std::string& text, const std::string& key) {
  const auto at = text.find("\"" + key + "\"");
  if (at == std::string::npos) return std::nullopt;
  const auto colon = text.find(':', at);
  if (colon == std::string::npos) return std::nullopt;
  return static_cast<std::uint16_t>(std::strtoul(text.c_str() + colon + 1, nullptr, 10));
}

sockaddr_in loopback(std::uint16_t port) {
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(port);
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  return a;
}

int connect_tcp(std::uint16_t port, int receive_buffer) {
  const int fd = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  if (fd < 0) return -1;
  if (receive_buffer > 0)
    ::setsockopt(fd, SOL_SOCKET, SO_RCVBUF, &receive_buffer, sizeof receive_buffer);
  const int one = 1;
  ::setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
  const sockaddr_in a = loopback(port);
  if (::connect(fd, reinterpret_cast<const sockaddr*>(&a), sizeof a) != 0) {
    ::close(fd);
    return -1;
  }
  return fd;
}

bool send_all(int fd, std::string_view bytes) {
  while (!bytes.empty()) {
    const ssize_t n = ::send(fd, bytes.data(), bytes.size(), MSG_NOSIGNAL);
    if (n < 0) {
      if (errno == EINTR) continue;
      return false;
    }
    bytes.remove_prefix(static_cast<std::size_t>(n));
  }
  return true;
}

// Waits for readability until `end`; true if readable.
bool wait_readable(int fd, Clock::time_point end) {
  while (true) {
    const auto left =
        std::chrono::duration_cast<std::chrono::milliseconds>(end - Clock::now()).count();
    pollfd p{fd, POLLIN, 0};
    const int r = ::poll(&p, 1, static_cast<int>(std::max<long long>(0, left)));
    if (r > 0) return true;
    if (r == 0) return false;
    if (errno != EINTR) return false;
  }
}

}  // namespace

void sleep_for_ms(int ms) { std::this_thread::sleep_for(std::chrono::milliseconds(ms)); }
void sleep_for_us(int us) { std::this_thread::sleep_for(std::chrono::microseconds(us)); }

// ------------------------------------------------------------------ server process

std::unique_ptr<ServerProcess> ServerProcess::start(const std::vector<std::string>& extra_args,
                                                    std::string* error,
                                                    std::filesystem::path work_dir,
                                                    std::chrono::milliseconds timeout,
                                                    int fd_limit) {
  auto fail = [&](std::string why) -> std::unique_ptr<ServerProcess> {
    if (error) *error = std::move(why);
    return nullptr;
  };
  const bool own_dir = work_dir.empty();
  if (work_dir.empty()) {
    std::string tmpl =
        (std::filesystem::temp_directory_path() / "pigstream-server-test-XXXXXX").string();
    if (!::mkdtemp(tmpl.data())) return fail("mkdtemp failed");
    work_dir = tmpl;
  }
  std::filesystem::create_directories(work_dir);
  const auto ports_file = work_dir / "ports.json";
  std::filesystem::remove(ports_file);
  const auto log_file = work_dir / "server.log";
  const auto binary = bin_dir() / "pigstream-server";
  if (!std::filesystem::exists(binary)) return fail("no server binary at " + binary.string());

  std::vector<std::string> args = {binary.string(),
                                   "--ingest-udp",
                                   "0",
                                   "--ingest-tcp",
                                   "0",
                                   "--subscribe-tcp",
                                   "0",
                                   "--http",
                                   "0",
                                   "--ports-file",
                                   ports_file.string()};
  args.insert(args.end(), extra_args.begin(), extra_args.end());
  std::vector<char*> argv;
  for (auto& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);

  const pid_t pid = ::fork();
  if (pid < 0) return fail("fork failed");
  if (pid == 0) {
    const int log_fd = ::open(log_file.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
    if (log_fd >= 0) ::dup2(log_fd, 2);
    const int null_fd = ::open("/dev/null", O_WRONLY);
    if (null_fd >= 0) ::dup2(null_fd, 1);
    if (fd_limit > 0) {
      const rlimit r{static_cast<rlim_t>(fd_limit), static_cast<rlim_t>(fd_limit)};
      ::setrlimit(RLIMIT_NOFILE, &r);
    }
    ::execv(argv[0], argv.data());
    ::_exit(127);
  }
  std::unique_ptr<ServerProcess> p(new ServerProcess());
  p->pid_ = pid;
  p->dir_ = work_dir;
  p->own_dir_ = own_dir;
  const auto end = Clock::now() + timeout;
  while (Clock::now() < end) {
    if (std::filesystem::exists(ports_file)) {
      const std::string text = read_file(ports_file);
      auto u = json_port(text, "ingest_udp"), t = json_port(text, "ingest_tcp"),
           s = json_port(text, "subscribe_tcp"), h = json_port(text, "http");
      if (u && t && s && h) {
        p->ports_ = ServerPorts{*u, *t, *s, *h};
        return p;
      }
    }
    if (!p->running()) return fail("server exited early: " + p->log());
    sleep_for_ms(10);
  }
  return fail("server did not write its ports file in time: " + p->log());
}

ServerProcess::~ServerProcess() {
  if (running() && !stop(SIGTERM, std::chrono::seconds(10))) {
    ::kill(pid_, SIGKILL);
    int status = 0;
    ::waitpid(pid_, &status, 0);
  }
  if (own_dir_) {
    if (::testing::Test::HasFailure()) {
      std::fprintf(stderr, "pigstream-server log kept in %s\n", (dir_ / "server.log").c_str());
    } else {
      std::error_code ec;
      std::filesystem::remove_all(dir_, ec);
    }
  }
}

bool ServerProcess::running() {
  if (exit_code_) return false;
  int status = 0;
  const pid_t r = ::waitpid(pid_, &status, WNOHANG);
  if (r == pid_) {
    exit_code_ = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
    return false;
  }
  return r == 0;
}

std::optional<int> ServerProcess::stop(int signal, std::chrono::milliseconds timeout) {
  if (running()) ::kill(pid_, signal);
  const auto end = Clock::now() + timeout;
  while (running() && Clock::now() < end) sleep_for_ms(5);
  return exit_code_;
}

std::string ServerProcess::log() const { return read_file(dir_ / "server.log"); }

// ------------------------------------------------------------------ HTTP

HttpReply http_request(std::uint16_t port, std::string_view method, std::string_view target,
                       std::string_view body, std::chrono::milliseconds timeout) {
  return http_request_with(port, method, target, "Host: 127.0.0.1\r\n", body, timeout);
}

HttpReply http_request_with(std::uint16_t port, std::string_view method, std::string_view target,
                            std::string_view headers, std::string_view body,
                            std::chrono::milliseconds timeout) {
  std::string req = std::string(method) + " " + std::string(target) + " HTTP/1.1\r\n" +
                    std::string(headers) + "Connection: close\r\n";
  if (!body.empty() || method == "PUT" || method == "POST") {
    if (headers.find("Content-Type:") == std::string_view::npos)
      req += "Content-Type: application/json\r\n";
    req += "Content-Length: " + std::to_string(body.size()) + "\r\n";
  }
  req += "\r\n";
  req += body;
  return http_exchange(port, req, timeout);
}

HttpReply http_exchange(std::uint16_t port, std::string_view req,
                        std::chrono::milliseconds timeout) {
  HttpReply reply;
  const int fd = connect_tcp(port, 0);
  if (fd < 0) return reply;
  std::string in;
  // The server may answer before reading everything (413): read even if sending failed.
  (void)send_all(fd, req);
  {
    const auto end = Clock::now() + timeout;
    char buf[65536];
    while (wait_readable(fd, end)) {
      const ssize_t n = ::recv(fd, buf, sizeof buf, 0);
      if (n <= 0) break;
      in.append(buf, static_cast<std::size_t>(n));
      if (in.rfind("HTTP/1.1 101", 0) == 0 && in.find("\r\n\r\n") != std::string::npos) break;
    }
  }
  ::close(fd);
  const auto head_end = in.find("\r\n\r\n");
  if (in.rfind("HTTP/1.", 0) != 0 || head_end == std::string::npos) return reply;
  reply.status = std::atoi(in.c_str() + 9);
  reply.headers = in.substr(0, head_end);
  reply.body = in.substr(head_end + 4);
  return reply;
}

// ------------------------------------------------------------------ TCP lines

std::unique_ptr<LineClient> LineClient::connect(std::uint16_t port, int receive_buffer) {
  const int fd = connect_tcp(port, receive_buffer);
  if (fd < 0) return nullptr;
  return std::unique_ptr<LineClient>(new LineClient(fd));
}

LineClient::~LineClient() { close(); }

void LineClient::close() {
  if (fd_ >= 0) ::close(fd_);
  fd_ = -1;
}

bool LineClient::send(std::string_view bytes) { return fd_ >= 0 && send_all(fd_, bytes); }

std::optional<std::string> LineClient::read_line(std::chrono::milliseconds timeout) {
  const auto end = Clock::now() + timeout;
  while (true) {
    const auto nl = buffer_.find('\n');
    if (nl != std::string::npos) {
      std::string line = buffer_.substr(0, nl);
      buffer_.erase(0, nl + 1);
      return line;
    }
    if (eof_ || fd_ < 0 || !wait_readable(fd_, end)) return std::nullopt;
    char buf[65536];
    const ssize_t n = ::recv(fd_, buf, sizeof buf, 0);
    if (n <= 0) {
      eof_ = true;
      return std::nullopt;
    }
    buffer_.append(buf, static_cast<std::size_t>(n));
  }
}

bool LineClient::wait_closed(std::chrono::milliseconds timeout) {
  const auto end = Clock::now() + timeout;
  while (!eof_ && fd_ >= 0) {
    if (!wait_readable(fd_, end)) return false;
    char buf[65536];
    const ssize_t n = ::recv(fd_, buf, sizeof buf, 0);
    if (n <= 0) eof_ = true;
  }
  return eof_;
}

// ------------------------------------------------------------------ UDP

UdpSender::UdpSender(std::uint16_t port)
    : fd_(::socket(AF_INET, SOCK_DGRAM | SOCK_CLOEXEC, 0)), port_(port) {}
UdpSender::~UdpSender() {
  if (fd_ >= 0) ::close(fd_);
}
bool UdpSender::send(std::string_view datagram) {
  const sockaddr_in a = loopback(port_);
  return ::sendto(fd_, datagram.data(), datagram.size(), 0, reinterpret_cast<const sockaddr*>(&a),
                  sizeof a) == static_cast<ssize_t>(datagram.size());
}

// ------------------------------------------------------------------ metrics

std::optional<double> metric(const std::string& text, std::string_view series) {
  std::size_t pos = 0;
  while (pos < text.size()) {
    const std::size_t eol = text.find('\n', pos);
    const std::string_view line(text.data() + pos,
                                (eol == std::string::npos ? text.size() : eol) - pos);
    if (line.size() > series.size() && line.substr(0, series.size()) == series &&
        line[series.size()] == ' ') {
      return std::strtod(std::string(line.substr(series.size() + 1)).c_str(), nullptr);
    }
    if (eol == std::string::npos) break;
    pos = eol + 1;
  }
  return std::nullopt;
}

std::optional<double> metric(std::uint16_t http_port, std::string_view series) {
  const HttpReply r = http_get(http_port, "/metrics");
  if (r.status != 200) return std::nullopt;
  return metric(r.body, series);
}

}  // namespace pigstream::testing
