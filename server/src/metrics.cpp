#include "metrics.hpp"

#include <cmath>
#include <cstdio>

namespace pigstream::server {

std::string_view name(Transport t) {
  switch (t) {
    case Transport::Udp:
      return "udp";
    case Transport::Tcp:
      return "tcp";
    case Transport::Ws:
      return "ws";
  }
  return "unknown";
}

void LatencyHistogram::observe(std::chrono::nanoseconds d) {
  const double s = std::chrono::duration<double>(d).count();
  std::size_t i = 0;
  while (i < kBounds.size() && s > kBounds[i]) ++i;
  counts_[i].fetch_add(1, std::memory_order_relaxed);
  sum_ns_.fetch_add(static_cast<std::uint64_t>(d.count() < 0 ? 0 : d.count()),
                    std::memory_order_relaxed);
}

void LatencyHistogram::render(std::string_view name, std::string& out) const {
  std::string bucket = std::string(name) + "_bucket";
  std::uint64_t cumulative = 0;
  char le[64];
  for (std::size_t i = 0; i < kBounds.size(); ++i) {
    cumulative += counts_[i].load(std::memory_order_relaxed);
    std::snprintf(le, sizeof le, "le=\"%g\"", kBounds[i]);
    append_sample(out, bucket, le, static_cast<double>(cumulative));
  }
  cumulative += counts_[kBounds.size()].load(std::memory_order_relaxed);
  append_sample(out, bucket, "le=\"+Inf\"", static_cast<double>(cumulative));
  append_sample(out, std::string(name) + "_sum", "",
                static_cast<double>(sum_ns_.load(std::memory_order_relaxed)) * 1e-9);
  append_sample(out, std::string(name) + "_count", "", static_cast<double>(cumulative));
}

void append_sample(std::string& out, std::string_view name, std::string_view labels, double value) {
  out.append(name);
  if (!labels.empty()) {
    out.push_back('{');
    out.append(labels);
    out.push_back('}');
  }
  out.push_back(' ');
  char buf[64];
  if (value == std::floor(value) && std::fabs(value) < 1e15) {
    std::snprintf(buf, sizeof buf, "%.0f", value);
  } else {
    std::snprintf(buf, sizeof buf, "%.9g", value);
  }
  out.append(buf);
  out.push_back('\n');
}

std::string label_value(std::string_view v) {
  std::string s;
  s.reserve(v.size());
  for (char c : v) {
    if (c == '\\' || c == '"') {
      s.push_back('\\');
      s.push_back(c);
    } else if (c == '\n') {
      s += "\\n";
    } else {
      s.push_back(c);
    }
  }
  return s;
}

}  // namespace pigstream::server
