// Process-wide counters of the server (Prometheus text at /metrics). Every member is an
// atomic: any thread updates them without locks; rendering reads a near-consistent view.
#pragma once

#include "limits.hpp"

#include "pigstream/protocol/messages.hpp"

#include <array>
#include <atomic>
#include <chrono>
#include <cstdint>
#include <string>
#include <string_view>

namespace pigstream::server {

enum class Transport : std::uint8_t { Udp, Tcp, Ws, Nats };
inline constexpr std::size_t kTransportCount = 4;
std::string_view name(Transport t);  // "udp" "tcp" "ws" "nats"

inline constexpr std::size_t kErrorKindCount = 6;  // protocol::ErrorKind values

// Fixed-bucket histogram of seconds, buckets from 10 us to 1 s.
class LatencyHistogram {
 public:
  static constexpr std::array<double, 16> kBounds = {10e-6, 20e-6, 50e-6, 100e-6, 200e-6, 500e-6,
                                                     1e-3,  2e-3,  5e-3,  10e-3,  20e-3,  50e-3,
                                                     0.1,   0.25,  0.5,   1.0};
  void observe(std::chrono::nanoseconds d);
  void render(std::string_view name, std::string& out) const;

 private:
  std::array<std::atomic<std::uint64_t>, kBounds.size() + 1> counts_{};
  std::atomic<std::uint64_t> sum_ns_{0};
};

struct Metrics {
  std::array<std::atomic<std::uint64_t>, kErrorKindCount> parse_errors{};
  std::atomic<std::uint64_t> dropped_limit{0};  // frames of subjects refused by --max-subjects
  std::atomic<std::uint64_t> subscriber_dropped{0};
  std::atomic<std::uint64_t> subscribers_stalled{0};  // disconnected for no progress
  std::array<std::atomic<std::int64_t>, kTransportCount> subscribers{};
  std::array<std::atomic<std::uint64_t>, kTransportCount> connections_total{};
  std::atomic<std::int64_t> ingest_connections{0};
  std::atomic<std::uint64_t> control_requests{0};
  std::atomic<std::uint64_t> control_errors{0};
  // NATS (--nats, nats_node.cpp): messages published, and not published by reason.
  std::atomic<std::uint64_t> nats_published{0}, nats_dropped_queue_full{0},
      nats_dropped_disconnected{0}, nats_dropped_error{0};
  std::atomic<std::uint64_t> nats_frames_not_owned{0};      // markers of a subject leased elsewhere
  std::atomic<std::uint64_t> nats_local_frames_refused{0};  // UDP/TCP frames, lease not ours
  std::atomic<std::int64_t> nats_connected{0}, nats_leases{0};
  LatencyHistogram latency;           // received -> frame in every subscriber queue
  LatencyHistogram delivery_latency;  // received -> write to one subscriber socket started
  // Security and limits (docs/security.md).
  LimitCounters limits;
  std::array<std::atomic<std::uint64_t>, 4>
      refused{};  // kRefusedReasons: token origin host subject
  std::atomic<std::uint64_t> subjects_expired{0};
  std::atomic<std::int64_t> subscriber_sessions{0};  // session objects alive (open or not)
  std::size_t metrics_max_subjects = 1000;           // set once at start-up
  static constexpr std::array<std::string_view, 4> kRefusedReasons = {"token", "origin", "host",
                                                                      "subject"};
  void count_refused(std::string_view reason) {
    for (std::size_t i = 0; i < kRefusedReasons.size(); ++i) {
      if (kRefusedReasons[i] == reason) refused[i].fetch_add(1, std::memory_order_relaxed);
    }
  }

  void count(protocol::ErrorKind k) {
    parse_errors[static_cast<std::size_t>(k)].fetch_add(1, std::memory_order_relaxed);
  }
};

class Hub;
// The Prometheus text of /metrics: these counters and every subject's and session's.
void render_metrics(const Hub& hub, const Metrics& metrics, std::string& out);

// Appends `name{labels} value\n`.
void append_sample(std::string& out, std::string_view name, std::string_view labels, double value);
// Prometheus label value escaping (\\, \", \n).
std::string label_value(std::string_view v);

}  // namespace pigstream::server
