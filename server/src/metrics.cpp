#include "metrics.hpp"

#include "hub.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <memory>
#include <span>
#include <vector>

namespace pigstream::server {

std::string_view name(Transport t) {
  switch (t) {
    case Transport::Udp:
      return "udp";
    case Transport::Tcp:
      return "tcp";
    case Transport::Ws:
      return "ws";
    case Transport::Nats:
      return "nats";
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

void render_metrics(const Hub& hub, const Metrics& metrics, std::string& out) {
  const std::vector<std::shared_ptr<Subject>> subs = hub.subjects();
  const std::vector<std::shared_ptr<SubscriberSession>> sessions = hub.sessions();
  auto help = [&](std::string_view n, std::string_view type, std::string_view text) {
    out += "# HELP ";
    out += n;
    out += ' ';
    out += text;
    out += "\n# TYPE ";
    out += n;
    out += ' ';
    out += type;
    out += '\n';
  };
  // Per-subject series for the first metrics_max_subjects subjects (by name); every
  // subject's counters are summed in pigstream_all_subjects_total, so that /metrics stays
  // small at any number of subjects.
  const std::size_t shown = std::min(subs.size(), metrics.metrics_max_subjects);
  const auto shown_subs = std::span(subs).first(shown);
  std::vector<protocol::SubjectCounters> counters;
  counters.reserve(shown);
  protocol::SubjectCounters all;
  std::array<std::uint64_t, kTransportCount> all_in{};
  std::array<std::uint64_t, 3> states{};
  for (std::size_t i = 0; i < subs.size(); ++i) {
    const auto c = subs[i]->counters();  // sums its atomics: once per subject
    for (Transport t : {Transport::Udp, Transport::Tcp})
      all_in[static_cast<std::size_t>(t)] += subs[i]->frames_in(t);
    all.frames_out += c.frames_out;
    all.late += c.late;
    all.lost += c.lost;
    all.invalid += c.invalid;
    all.sequences += c.sequences;
    ++states[static_cast<std::size_t>(subs[i]->state()) % states.size()];
    if (i < shown) counters.push_back(c);
  }
  help("pigstream_frames_in_total", "counter", "Marker frames accepted, by subject and transport.");
  for (auto& s : shown_subs) {
    const std::string subj = "subject=\"" + label_value(s->name()) + "\"";
    for (Transport t : {Transport::Udp, Transport::Tcp, Transport::Nats}) {
      append_sample(out, "pigstream_frames_in_total",
                    subj + ",transport=\"" + std::string(name(t)) + "\"",
                    static_cast<double>(s->frames_in(t)));
    }
  }
  help("pigstream_frames_out_total", "counter", "Kinematics frames encoded and fanned out.");
  for (std::size_t i = 0; i < shown; ++i) {
    append_sample(out, "pigstream_frames_out_total",
                  "subject=\"" + label_value(subs[i]->name()) + "\"",
                  static_cast<double>(counters[i].frames_out));
  }
  help("pigstream_parse_errors_total", "counter", "Ingest messages rejected, by kind.");
  for (std::size_t i = 0; i < kErrorKindCount; ++i) {
    append_sample(
        out, "pigstream_parse_errors_total",
        "kind=\"" + std::string(protocol::name(static_cast<protocol::ErrorKind>(i))) + "\"",
        static_cast<double>(metrics.parse_errors[i].load()));
  }
  help("pigstream_frames_dropped_total", "counter",
       "Frames not processed, by subject and reason (late, lost, invalid, limit).");
  for (std::size_t i = 0; i < shown; ++i) {
    const std::string subj = "subject=\"" + label_value(subs[i]->name()) + "\",reason=";
    const auto& c = counters[i];
    append_sample(out, "pigstream_frames_dropped_total", subj + "\"late\"",
                  static_cast<double>(c.late));
    append_sample(out, "pigstream_frames_dropped_total", subj + "\"lost\"",
                  static_cast<double>(c.lost));
    append_sample(out, "pigstream_frames_dropped_total", subj + "\"invalid\"",
                  static_cast<double>(c.invalid));
  }
  append_sample(out, "pigstream_frames_dropped_total", "subject=\"\",reason=\"limit\"",
                static_cast<double>(metrics.dropped_limit.load()));
  help("pigstream_sequences_total", "counter", "Frame sequences started, by subject.");
  for (std::size_t i = 0; i < shown; ++i) {
    append_sample(out, "pigstream_sequences_total",
                  "subject=\"" + label_value(subs[i]->name()) + "\"",
                  static_cast<double>(counters[i].sequences));
  }
  help("pigstream_subject_state", "gauge", "1 for the state each subject is in.");
  for (auto& s : shown_subs) {
    append_sample(out, "pigstream_subject_state",
                  "subject=\"" + label_value(s->name()) + "\",state=\"" +
                      std::string(core::name(s->state())) + "\"",
                  1);
  }
  help("pigstream_subject_pending_frames", "gauge",
       "Frames waiting for a subject's pipeline (its strand queue depth).");
  for (auto& s : shown_subs) {
    append_sample(out, "pigstream_subject_pending_frames",
                  "subject=\"" + label_value(s->name()) + "\"", static_cast<double>(s->pending()));
  }
  help("pigstream_subjects", "gauge", "Subjects that exist.");
  append_sample(out, "pigstream_subjects", "", static_cast<double>(subs.size()));
  help("pigstream_subjects_by_state", "gauge", "Subjects in each state.");
  for (std::size_t i = 0; i < states.size(); ++i) {
    append_sample(out, "pigstream_subjects_by_state",
                  "state=\"" + std::string(core::name(static_cast<core::State>(i))) + "\"",
                  static_cast<double>(states[i]));
  }
  help("pigstream_metrics_subjects_omitted", "gauge",
       "Subjects beyond --metrics-max-subjects: no series of their own, summed in "
       "pigstream_all_subjects_total.");
  append_sample(out, "pigstream_metrics_subjects_omitted", "",
                static_cast<double>(subs.size() - shown));
  help("pigstream_all_subjects_total", "counter", "Every subject's counters summed.");
  for (Transport t : {Transport::Udp, Transport::Tcp}) {
    append_sample(out, "pigstream_all_subjects_total",
                  "counter=\"frames_in\",transport=\"" + std::string(name(t)) + "\"",
                  static_cast<double>(all_in[static_cast<std::size_t>(t)]));
  }
  append_sample(out, "pigstream_all_subjects_total", "counter=\"frames_out\"",
                static_cast<double>(all.frames_out));
  append_sample(out, "pigstream_all_subjects_total", "counter=\"late\"",
                static_cast<double>(all.late));
  append_sample(out, "pigstream_all_subjects_total", "counter=\"lost\"",
                static_cast<double>(all.lost));
  append_sample(out, "pigstream_all_subjects_total", "counter=\"invalid\"",
                static_cast<double>(all.invalid));
  append_sample(out, "pigstream_all_subjects_total", "counter=\"sequences\"",
                static_cast<double>(all.sequences));
  help("pigstream_subjects_expired_total", "counter",
       "Idle subjects never configured nor calibrated, removed after --subject-expiry-s.");
  append_sample(out, "pigstream_subjects_expired_total", "",
                static_cast<double>(metrics.subjects_expired.load()));
  help("pigstream_limit", "gauge", "Each configured limit (0: none).");
  for (std::size_t i = 0; i < kLimitCount; ++i) {
    append_sample(out, "pigstream_limit",
                  "limit=\"" + std::string(name(static_cast<Limit>(i))) + "\"",
                  static_cast<double>(metrics.limits.value[i].load()));
  }
  help("pigstream_limit_hits_total", "counter", "Times each limit refused something.");
  for (std::size_t i = 0; i < kLimitCount; ++i) {
    append_sample(out, "pigstream_limit_hits_total",
                  "limit=\"" + std::string(name(static_cast<Limit>(i))) + "\"",
                  static_cast<double>(metrics.limits.hits[i].load()));
  }
  help("pigstream_refused_total", "counter",
       "Requests refused by access control: token, origin, host, subject (not in --subjects).");
  for (std::size_t i = 0; i < Metrics::kRefusedReasons.size(); ++i) {
    append_sample(out, "pigstream_refused_total",
                  "reason=\"" + std::string(Metrics::kRefusedReasons[i]) + "\"",
                  static_cast<double>(metrics.refused[i].load()));
  }
  help("pigstream_subscriber_sessions", "gauge",
       "Subscriber session objects in memory (open or closing); returns to the open ones.");
  append_sample(out, "pigstream_subscriber_sessions", "",
                static_cast<double>(metrics.subscriber_sessions.load()));
  help("pigstream_subscriber_dropped_total", "counter",
       "Queued messages dropped (oldest first) because a subscriber fell behind.");
  append_sample(out, "pigstream_subscriber_dropped_total", "",
                static_cast<double>(metrics.subscriber_dropped.load()));
  help("pigstream_subscribers_stalled_total", "counter",
       "Subscribers disconnected after making no progress for the stall timeout.");
  append_sample(out, "pigstream_subscribers_stalled_total", "",
                static_cast<double>(metrics.subscribers_stalled.load()));
  help("pigstream_subscribers", "gauge", "Connected subscribers, by transport.");
  for (Transport t : {Transport::Tcp, Transport::Ws}) {
    append_sample(out, "pigstream_subscribers", "transport=\"" + std::string(name(t)) + "\"",
                  static_cast<double>(metrics.subscribers[static_cast<std::size_t>(t)].load()));
  }
  help("pigstream_subscriber_queue_depth", "gauge",
       "Messages queued for each subscriber (id is the session number in the logs).");
  std::size_t depth_total = 0, depth_max = 0, depth_series = 0;
  for (auto& s : sessions) {
    if (s->closed()) continue;
    const std::size_t d = s->queue_depth();
    depth_total += d;
    depth_max = std::max(depth_max, d);
    if (++depth_series > metrics.metrics_max_subjects) continue;
    append_sample(out, "pigstream_subscriber_queue_depth",
                  "transport=\"" + std::string(name(s->transport())) + "\",id=\"" +
                      std::to_string(s->id()) + "\"",
                  static_cast<double>(d));
  }
  help("pigstream_subscriber_queue_depth_max", "gauge", "Deepest subscriber queue.");
  append_sample(out, "pigstream_subscriber_queue_depth_max", "", static_cast<double>(depth_max));
  help("pigstream_subscriber_queue_depth_total", "gauge", "Messages queued for all subscribers.");
  append_sample(out, "pigstream_subscriber_queue_depth_total", "",
                static_cast<double>(depth_total));
  help("pigstream_ingest_connections", "gauge", "Open TCP ingest (bridge) connections.");
  append_sample(out, "pigstream_ingest_connections", "",
                static_cast<double>(metrics.ingest_connections.load()));
  help("pigstream_control_requests_total", "counter", "HTTP requests served.");
  append_sample(out, "pigstream_control_requests_total", "",
                static_cast<double>(metrics.control_requests.load()));
  help("pigstream_control_errors_total", "counter", "HTTP requests answered with 4xx/5xx.");
  append_sample(out, "pigstream_control_errors_total", "",
                static_cast<double>(metrics.control_errors.load()));
  // --nats (nats_node.cpp): one sample per series but the drop reasons.
  struct Series {
    const char* name;
    const char* type;
    const char* help;
    const char* labels;
    double value;
  };
  const Series nats[] = {
      {"pigstream_nats_published_total", "counter", "Messages published to NATS (--nats).", "",
       static_cast<double>(metrics.nats_published.load())},
      {"pigstream_nats_dropped_total", "counter",
       "Messages for NATS not published, by reason (queue_full, disconnected, error).",
       "reason=\"queue_full\"", static_cast<double>(metrics.nats_dropped_queue_full.load())},
      {"pigstream_nats_dropped_total", nullptr, nullptr, "reason=\"disconnected\"",
       static_cast<double>(metrics.nats_dropped_disconnected.load())},
      {"pigstream_nats_dropped_total", nullptr, nullptr, "reason=\"error\"",
       static_cast<double>(metrics.nats_dropped_error.load())},
      {"pigstream_nats_frames_not_owned_total", "counter",
       "Marker frames from NATS ignored because another server (or nobody yet) holds the lease.",
       "", static_cast<double>(metrics.nats_frames_not_owned.load())},
      {"pigstream_nats_local_frames_refused_total", "counter",
       "Marker frames from UDP/TCP refused because another server (or nobody yet) holds the lease.",
       "", static_cast<double>(metrics.nats_local_frames_refused.load())},
      {"pigstream_nats_connected", "gauge", "1 while connected to NATS.", "",
       static_cast<double>(metrics.nats_connected.load())},
      {"pigstream_nats_leases", "gauge", "Subjects this server holds the NATS lease of.", "",
       static_cast<double>(metrics.nats_leases.load())},
  };
  for (const Series& x : nats) {
    if (x.help) help(x.name, x.type, x.help);
    append_sample(out, x.name, x.labels, x.value);
  }
  help("pigstream_latency_seconds", "histogram",
       "Marker datagram or line received -> its kinematics frame handed to the subscriber queues.");
  metrics.latency.render("pigstream_latency_seconds", out);
  help("pigstream_delivery_latency_seconds", "histogram",
       "Marker datagram or line received -> the write of its kinematics (or raw markers) to one "
       "subscriber socket started; one observation per subscriber and message.");
  metrics.delivery_latency.render("pigstream_delivery_latency_seconds", out);
}

}  // namespace pigstream::server
