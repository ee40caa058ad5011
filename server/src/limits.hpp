// The server's configurable limits (docs/security.md): which ones exist, a per-limit
// counter of how often each was hit, and logging of a hit at most once per period.
// Thread safety: every member is atomic; hit() may be called from any thread.
#pragma once

#include "asio.hpp"

#include <array>
#include <atomic>
#include <cstdint>
#include <limits>
#include <optional>
#include <string_view>

namespace pigstream::server {

enum class Limit : std::uint8_t {
  Connections,      // --max-connections: open connections per TCP listener
  Subscribers,      // --max-subscribers: TCP + WebSocket subscribers
  Subjects,         // --max-subjects
  MessageBytes,     // --max-message-bytes: datagram, line or WebSocket message
  HeaderBytes,      // --max-header-bytes: HTTP request header
  BodyBytes,        // --max-body-bytes: HTTP request body
  FileDescriptors,  // the process ran out of file descriptors (EMFILE, ENFILE) on accept
};
inline constexpr std::size_t kLimitCount = 7;
std::string_view name(Limit l);  // "connections", "subscribers", ...

// Admits one event per period; the events refused in between are counted and handed to
// the next admitted one.
class LogLimiter {
 public:
  LogLimiter() = default;
  explicit LogLimiter(std::chrono::seconds period) : period_(period) {}
  // The number of events suppressed since the last admitted one, or nullopt (do not log).
  std::optional<std::uint64_t> admit();

 private:
  std::chrono::seconds period_{10};
  std::atomic<std::int64_t> last_ns_{std::numeric_limits<std::int64_t>::min() / 2};
  std::atomic<std::uint64_t> suppressed_{0};
};

struct LimitCounters {
  std::array<std::atomic<std::int64_t>, kLimitCount> value{};  // configured (0: none)
  std::array<std::atomic<std::uint64_t>, kLimitCount> hits{};
  std::array<LogLimiter, kLimitCount> logs{};

  void set(Limit l, std::int64_t v) { value[static_cast<std::size_t>(l)].store(v); }
  // Counts one hit and logs `what` (a warning naming the limit) at most once per 10 s.
  void hit(Limit l, std::string_view what);
  // Counts one hit that the caller logs itself (rate-limited elsewhere).
  void count(Limit l) { hits[static_cast<std::size_t>(l)].fetch_add(1, std::memory_order_relaxed); }
  std::uint64_t hits_of(Limit l) const { return hits[static_cast<std::size_t>(l)].load(); }
};

// What a listener enforces (docs/security.md); `counters` outlives the listener.
struct ListenerLimits {
  std::size_t max_connections = 0;        // open connections (TCP listeners); 0: none
  std::size_t max_message_bytes = 65536;  // a datagram or a line
  LimitCounters* counters = nullptr;      // required
};

}  // namespace pigstream::server
