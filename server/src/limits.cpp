#include "limits.hpp"

#include <spdlog/spdlog.h>

namespace pigstream::server {

std::string_view name(Limit l) {
  switch (l) {
    case Limit::Connections:
      return "connections";
    case Limit::Subscribers:
      return "subscribers";
    case Limit::Subjects:
      return "subjects";
    case Limit::MessageBytes:
      return "message_bytes";
    case Limit::HeaderBytes:
      return "header_bytes";
    case Limit::BodyBytes:
      return "body_bytes";
    case Limit::FileDescriptors:
      return "file_descriptors";
  }
  return "unknown";
}

std::optional<std::uint64_t> LogLimiter::admit() {
  const std::int64_t now = Clock::now().time_since_epoch().count();
  const std::int64_t period = std::chrono::duration_cast<Clock::duration>(period_).count();
  std::int64_t last = last_ns_.load(std::memory_order_relaxed);
  if (now - last >= period &&
      last_ns_.compare_exchange_strong(last, now, std::memory_order_relaxed)) {
    return suppressed_.exchange(0);
  }
  suppressed_.fetch_add(1, std::memory_order_relaxed);
  return std::nullopt;
}

void LimitCounters::hit(Limit l, std::string_view what) {
  const auto i = static_cast<std::size_t>(l);
  hits[i].fetch_add(1, std::memory_order_relaxed);
  if (auto suppressed = logs[i].admit()) {
    spdlog::warn("limit {} reached: {} ({} more in the last 10 s; see /metrics)", name(l), what,
                 *suppressed);
  }
}

}  // namespace pigstream::server
