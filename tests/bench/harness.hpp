// What pigstream-bench's loopback modes share (e2e.cpp, capacity.cpp): clocks, the few JSON
// fields the driver reads, loopback sockets, the started programs and their CPU and
// memory, paced sending and the frames sent. POSIX only; not thread-safe unless stated.
#pragma once

#include "pigstream/core/types.hpp"

#include <sys/types.h>

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace pigstream::bench {

std::int64_t now_ns();  // CLOCK_MONOTONIC; thread-safe
// Sleeps until 50 µs before `deadline_ns` (CLOCK_MONOTONIC), then spins to it.
void pace_until(std::int64_t deadline_ns);

// The unsigned integer after `"key":` in `s`, if any; the string after `"key":"` (no
// escapes: the subject names of this tool are plain), empty if none.
std::optional<std::int64_t> int_field(std::string_view s, std::string_view key);
std::string_view string_field(std::string_view s, std::string_view key);

// "1,16,64" -> {1, 16, 64}.
std::vector<int> int_list(const char* s);

// A blocking socket connected to 127.0.0.1:port (TCP_NODELAY for TCP), or -1.
int connect_loopback(int type, std::uint16_t port);

struct Ports {
  std::uint16_t ingest_udp = 0, ingest_tcp = 0, subscribe_tcp = 0, http = 0;
};

struct Target {
  std::string label;              // "relay" or "server"
  std::vector<std::string> argv;  // --ports-file FILE is appended
};
// The relay (this program) and pigstream-server on loopback, every port 0, logs at warn;
// `extra` is appended to the server's arguments.
Target relay_target(const std::string& self_path);
Target server_target(const std::string& server, const std::vector<std::string>& extra = {});
// pigstream-server beside `self_path`.
std::string default_server(const std::string& self_path);

// A started program; killed (SIGTERM, then SIGKILL) by the destructor.
class Child {
 public:
  Child(const Target& t, const std::string& ports_file);
  ~Child();
  Child(const Child&) = delete;
  Child& operator=(const Child&) = delete;
  pid_t pid() const { return pid_; }
  bool alive() const;

 private:
  pid_t pid_ = -1;
};

// The ports `child` wrote to `file` (waits up to 10 s); nullopt if it died or never did.
std::optional<Ports> wait_for_ports(const std::string& file, const Child& child);

// utime + stime of `pid` in seconds (/proc/PID/stat); its resident memory now and at its
// peak in KiB (/proc/PID/status VmRSS, VmHWM), 0 when unknown.
double cpu_seconds(pid_t pid);
long rss_kib(pid_t pid);
long peak_rss_kib(pid_t pid);

// The marker frames sent: the synthetic subject walking (tests/core/pose.hpp), 1024 poses.
std::vector<core::MarkerFrame> poses();

}  // namespace pigstream::bench
