// Plumbing of the NATS tests (tests/nats/): a real nats-server started on 127.0.0.1 at a
// free port, its JetStream store in a temporary directory that survives kill() + start(),
// and libnats released at the end of the test program. One owner thread; not thread-safe.
// PIGSTREAM_NATS_SERVER is the binary (tests/nats/CMakeLists.txt).
#pragma once

#include "harness.hpp"

#include <gtest/gtest.h>
#include <nats/nats.h>

#include <arpa/inet.h>
#include <netinet/in.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

namespace pigstream::testing {

// A loopback TCP port nobody listens on (at the time of the call).
inline std::uint16_t free_port() {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  ::bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a);
  socklen_t len = sizeof a;
  ::getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len);
  ::close(fd);
  return ntohs(a.sin_port);
}

inline bool port_open(std::uint16_t port) {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  a.sin_port = htons(port);
  const bool ok = ::connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0;
  ::close(fd);
  return ok;
}

// libnats's own threads and memory are released at the end (LeakSanitizer).
class NatsLibrary : public ::testing::Environment {
 public:
  void TearDown() override { nats_Close(); }
};
inline ::testing::Environment* const kNatsLibrary =
    ::testing::AddGlobalTestEnvironment(new NatsLibrary);

class NatsServer {
 public:
  NatsServer() : port_(free_port()) {
    std::string t = (std::filesystem::temp_directory_path() / "pigstream-nats-XXXXXX").string();
    if (::mkdtemp(t.data())) dir_ = t;
  }
  ~NatsServer() {
    kill();
    if (!dir_.empty()) std::filesystem::remove_all(dir_);
  }
  NatsServer(const NatsServer&) = delete;
  NatsServer& operator=(const NatsServer&) = delete;

  // `flags`: nats-server's options besides the address, port and log file (empty: JetStream
  // with its store in store_dir()). Waits until the port accepts connections.
  bool start(std::vector<std::string> flags = {}) {
    if (flags.empty()) flags = {"-js", "-sd", store_dir()};
    flags_ = flags;
    std::vector<std::string> args = {
        PIGSTREAM_NATS_SERVER,       "-a", "127.0.0.1", "-p", std::to_string(port_), "-l",
        (dir_ / "nats.log").string()};
    args.insert(args.end(), flags.begin(), flags.end());
    pid_ = ::fork();
    if (pid_ == 0) {
      std::vector<char*> argv;
      for (auto& a : args) argv.push_back(a.data());
      argv.push_back(nullptr);
      ::execv(PIGSTREAM_NATS_SERVER, argv.data());
      ::_exit(127);
    }
    return eventually([&] { return port_open(port_); }, std::chrono::seconds(10));
  }
  // Starts it again with the flags of the last start().
  bool restart() { return start(flags_); }
  void kill() {
    if (pid_ <= 0) return;
    ::kill(pid_, SIGKILL);
    ::waitpid(pid_, nullptr, 0);
    pid_ = -1;
  }
  std::string url() const { return "nats://127.0.0.1:" + std::to_string(port_); }
  std::uint16_t port() const { return port_; }
  std::string store_dir() const { return (dir_ / "js").string(); }

 private:
  std::uint16_t port_;
  std::filesystem::path dir_;
  std::vector<std::string> flags_;
  int pid_ = -1;
};

}  // namespace pigstream::testing
