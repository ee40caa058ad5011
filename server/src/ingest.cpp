#include "ingest.hpp"

#include <spdlog/spdlog.h>

#include <string>

namespace pigstream::server {

void Ingest::message(std::string_view bytes, Transport transport, Clock::time_point received,
                     std::string_view expected_subject, Handoff handoff) {
  thread_local protocol::MarkerMessage msg;
  // decode_markers enforces the size limit (TooLarge) with the other decode errors.
  msg.subject.clear();
  if (auto err = protocol::decode_markers(bytes, msg); !err.ok()) {
    metrics_.count(protocol::error_kind(err));
    if (protocol::valid_subject_name(msg.subject)) {
      if (auto s = hub_.find(msg.subject)) s->count_invalid();
    }
    log_rejected(name(transport), err.message());
    return;
  }
  if (!expected_subject.empty() && msg.subject != expected_subject) {
    metrics_.count(protocol::ErrorKind::BadSubject);
    log_rejected(name(transport), "subject '" + msg.subject + "' sent on the NATS subject of '" +
                                      std::string(expected_subject) + "'");
    return;
  }
  SiteGate* const site = transport == Transport::Nats ? nullptr : site_;
  if (site && !site->admit(msg.subject, bytes, transport, received)) return;
  std::shared_ptr<Subject> s = hub_.find(msg.subject);
  if (!s) {
    auto created = hub_.get_or_create(msg.subject, name(transport));
    if (!created.ok()) {
      // Not in --subjects (counted as refused by the Hub) or over --max-subjects.
      if (created.status().code() == core::StatusCode::ResourceExhausted)
        metrics_.dropped_limit.fetch_add(1, std::memory_order_relaxed);
      log_rejected(name(transport), created.status().message());
      return;
    }
    s = std::move(created.value());
  }
  s->count_received(transport, received);
  Message raw;
  if (s->wants_raw_markers()) raw = std::make_shared<const std::string>(bytes);
  s->count_posted();
  // The strand keeps one owner per subject and the frames in order either way: dispatch
  // runs the frame here only when no other thread runs the strand and nothing is queued on
  // it (then the strand is held for the call), else it queues the frame like post.
  auto run = [s, frame = msg.frame, received, raw = std::move(raw)]() mutable {
    s->ingest(frame, received, raw);
  };
  // Told before the frame runs, as when it is only posted: the site gets the markers
  // ahead of the kinematics made from them.
  if (site) site->accepted(msg.subject, bytes);
  if (handoff == Handoff::Dispatch && run_inline_) {
    asio::dispatch(s->strand(), std::move(run));
  } else {
    asio::post(s->strand(), std::move(run));
  }
}

void Ingest::reject(protocol::ErrorKind kind, std::string_view source, std::string_view message) {
  metrics_.count(kind);
  log_rejected(source, message);
}

void Ingest::log_rejected(std::string_view source, std::string_view message) {
  if (const auto suppressed = reject_log_.admit()) {
    if (*suppressed > 0) {
      spdlog::warn("{} ingest: rejected: {} ({} more rejected in the last second, see /metrics)",
                   source, message, *suppressed);
    } else {
      spdlog::warn("{} ingest: rejected: {}", source, message);
    }
  } else {
    spdlog::debug("{} ingest: rejected: {}", source, message);
  }
}

}  // namespace pigstream::server
