#include "hub.hpp"

#include <spdlog/spdlog.h>

#include <algorithm>

namespace pigstream::server {

bool Subscription::wants(std::string_view subject) const {
  if (req.subjects.empty()) return true;
  return std::find(req.subjects.begin(), req.subjects.end(), subject) != req.subjects.end();
}

Hub::Hub(asio::io_context& ioc, HubOptions options, StateStore& store, Metrics& metrics)
    : ioc_(ioc),
      options_(std::move(options)),
      store_(store),
      metrics_(metrics),
      env_{options_.input, options_.calibration_limits, store_,
           metrics_,       options_.biofeedback_store,  options_.max_frame_jump},
      expiry_timer_(asio::make_strand(ioc)) {}

// ------------------------------------------------------------------ subjects

std::shared_ptr<Subject> Hub::find(std::string_view name) const {
  std::lock_guard lock(mu_);
  auto it = subjects_.find(name);
  return it == subjects_.end() ? nullptr : it->second;
}

core::Result<std::shared_ptr<Subject>> Hub::get_or_create(std::string_view name,
                                                          std::string_view why,
                                                          std::function<void(Subject&)> init) {
  if (!protocol::valid_subject_name(name)) {
    return core::Status::InvalidArgument("bad subject name '" + std::string(name.substr(0, 80)) +
                                         "' (expected [A-Za-z0-9_.-]{1,64})");
  }
  const auto& allowed = options_.allowed_subjects;
  if (!allowed.empty() && std::find(allowed.begin(), allowed.end(), name) == allowed.end()) {
    metrics_.count_refused("subject");
    return core::Status::InvalidArgument("subject '" + std::string(name) +
                                         "' refused: not in --subjects");
  }
  std::lock_guard lock(mu_);
  if (auto it = subjects_.find(name); it != subjects_.end()) return it->second;
  if (subjects_.size() >= options_.max_subjects) {
    metrics_.limits.hit(Limit::Subjects, "subject '" + std::string(name) + "' refused");
    return core::Status::ResourceExhausted("subject '" + std::string(name) +
                                           "' refused: --max-subjects " +
                                           std::to_string(options_.max_subjects) + " reached");
  }
  auto s =
      std::make_shared<Subject>(std::string(name), asio::make_strand(ioc_.get_executor()), env_);
  subjects_.emplace(s->name(), s);
  spdlog::info("subject {} created ({}); {} subject(s)", s->name(), why, subjects_.size());
  std::vector<std::shared_ptr<Subscription>> subs;
  for (auto& sub : subscriptions_) {
    if (sub->active() && sub->wants(s->name())) {
      subs.push_back(sub);
      // Counted now, so that the raw bytes of this very first frame are kept.
      if (sub->req.markers) s->expect_markers_subscriber();
    }
  }
  asio::post(s->strand(), [s, subs = std::move(subs), init = std::move(init)] {
    if (init) init(*s);
    for (auto& sub : subs) s->attach(sub);
  });
  return s;
}

bool Hub::remove(std::string_view name, std::function<void(const core::Status&)> done, bool log) {
  std::shared_ptr<Subject> s;
  {
    std::lock_guard lock(mu_);
    auto it = subjects_.find(name);
    if (it == subjects_.end()) return false;
    s = it->second;
    subjects_.erase(it);
  }
  asio::post(s->strand(), [s, done = std::move(done), log] {
    const core::Status st = s->remove();
    if (!st.ok()) spdlog::error("subject {}: {}", s->name(), st.message());
    if (log) spdlog::info("subject {} deleted", s->name());
    if (done) done(st);
  });
  return true;
}

std::vector<std::shared_ptr<Subject>> Hub::subjects() const {
  std::lock_guard lock(mu_);
  std::vector<std::shared_ptr<Subject>> out;
  out.reserve(subjects_.size());
  for (auto& [n, s] : subjects_) out.push_back(s);
  return out;
}

std::vector<std::shared_ptr<SubscriberSession>> Hub::sessions() const {
  std::lock_guard lock(mu_);
  std::vector<std::shared_ptr<SubscriberSession>> out;
  for (auto& w : sessions_) {
    if (auto s = w.lock()) out.push_back(std::move(s));
  }
  return out;
}

void Hub::load_state() {
  for (auto& record : store_.load_all()) {
    if (!record.bytes.ok()) {
      spdlog::error("state file {} ignored: {}", record.where, record.bytes.status().message());
      continue;
    }
    std::string subject;
    std::optional<core::InputConvention> input;
    auto cal = protocol::decode_calibration_state(*record.bytes, &subject, &input);
    if (!cal.ok()) {
      spdlog::error("state file {} ignored: {}", record.where, cal.status().message());
      continue;
    }
    if (subject.empty()) subject = record.name;
    if (subject != record.name) {
      // Loading it would make a subject whose reset and DELETE never remove this file.
      spdlog::error(
          "state file {} ignored: it holds subject '{}', not '{}' (rename it to "
          "{}.calibration.json "
          "or delete it)",
          record.where, subject.substr(0, 80), record.name, subject.substr(0, 80));
      continue;
    }
    auto s = get_or_create(subject, "state dir");
    if (!s.ok()) {
      spdlog::error("state file {} ignored: {}", record.where, s.status().message());
      continue;
    }
    // Before the threads run: the strand is not needed yet.
    Subject& subj = **s;
    if (auto st = subj.restore(*cal, input); !st.ok()) {
      spdlog::error("state file {} ignored: {}", record.where, st.message());
      continue;
    }
    spdlog::info("subject {}: calibration loaded from {} ({})", subj.name(), record.where,
                 core::name(subj.state()));
  }
  load_biofeedback_state();
}

// ------------------------------------------------------------------ subscribers

std::shared_ptr<Subscription> Hub::subscribe(std::shared_ptr<SubscriberSession> session,
                                             const protocol::SubscribeRequest& req,
                                             const std::shared_ptr<Subscription>& previous) {
  auto sub = std::make_shared<Subscription>();
  sub->session = std::move(session);
  sub->req = req;
  sub->default_parts = req.parts == kAllParts;
  if (req.max_rate_hz > 0) {
    sub->min_interval = std::chrono::duration_cast<Clock::duration>(
        std::chrono::duration<double>(1.0 / req.max_rate_hz));
  }
  if (previous) previous->cancelled.store(true);
  std::lock_guard lock(mu_);
  std::erase_if(subscriptions_, [](const auto& s) { return !s->active(); });
  subscriptions_.push_back(sub);
  for (auto& [n, s] : subjects_) {
    if (previous && previous->wants(n)) {
      asio::post(s->strand(), [s = s, previous] { s->detach(previous.get()); });
    }
    if (!sub->wants(n)) continue;
    if (sub->req.markers) s->expect_markers_subscriber();
    asio::post(s->strand(), [s = s, sub] { s->attach(sub); });
  }
  return sub;
}

void Hub::attach(const std::shared_ptr<SubscriberSession>& session,
                 std::shared_ptr<Subscription>& current) {
  if (session->closed()) return;
  const auto open = metrics_.subscribers[static_cast<std::size_t>(Transport::Tcp)].load() +
                    metrics_.subscribers[static_cast<std::size_t>(Transport::Ws)].load();
  if (open >= static_cast<std::int64_t>(options_.max_subscribers)) {
    metrics_.limits.hit(Limit::Subscribers, std::string(name(session->transport())) +
                                                " subscriber " + session->peer() + " refused");
    auto reply = std::make_shared<std::string>();
    protocol::encode_error(
        "too many subscribers (--max-subscribers " + std::to_string(options_.max_subscribers) + ")",
        *reply);
    session->enqueue(std::move(reply));
    session->shutdown();
    return;
  }
  session->on_close([this](std::shared_ptr<Subscription> sub) { release(sub); });
  spdlog::info("{} subscriber {} #{} connected", name(session->transport()), session->peer(),
               session->id());
  track(session);
  current = subscribe(session, protocol::SubscribeRequest{}, nullptr);
  session->count_connected();
}

void Hub::subscriber_message(const std::shared_ptr<SubscriberSession>& session,
                             std::string_view bytes, std::shared_ptr<Subscription>& current) {
  if (session->closed()) return;  // (a subscription would hold a closed session alive)
  protocol::SubscribeRequest req;
  auto reply = std::make_shared<std::string>();
  if (auto err = protocol::decode_subscribe(bytes, req); !err.ok()) {
    metrics_.count(protocol::error_kind(err));
    spdlog::warn("{} subscriber {} #{}: bad message: {}", name(session->transport()),
                 session->peer(), session->id(), err.message());
    protocol::encode_error(err.message(), *reply);
    session->enqueue(std::move(reply));
    return;
  }
  protocol::encode_subscribed(req, *reply);
  // The old subscription ends as the answer is queued, under the session's ring mutex, so
  // that nothing it still had to send (a calibration message of a subject attached just
  // now, on another thread) follows the answer.
  if (current) {
    session->cancel_then_enqueue(current->cancelled, std::move(reply));
  } else {
    session->enqueue(std::move(reply));
  }
  std::string subjects;
  for (const auto& s : req.subjects) subjects += (subjects.empty() ? "" : ",") + s;
  spdlog::info("{} subscriber {} #{}: subscribed (subjects: {}, markers: {}, max rate: {} Hz)",
               name(session->transport()), session->peer(), session->id(),
               subjects.empty() ? "all" : subjects, req.markers, req.max_rate_hz);
  current = subscribe(session, req, current);
}

void Hub::track(const std::shared_ptr<SubscriberSession>& session) {
  std::lock_guard lock(mu_);
  std::erase_if(sessions_, [](const auto& w) { return w.expired(); });
  sessions_.push_back(session);
}

void Hub::release(const std::shared_ptr<Subscription>& sub) {
  sub->cancelled.store(true);
  std::lock_guard lock(mu_);
  std::erase(subscriptions_, sub);
  // Weak references: a handler left in a stopped io_context (a session closing after the
  // frame threads returned) must own neither the subject nor the session, which would
  // then outlive the subscriber context their sockets belong to.
  const std::weak_ptr<Subscription> weak = sub;
  for (auto& [n, s] : subjects_) {
    if (!sub->wants(n)) continue;
    asio::post(s->strand(), [subject = std::weak_ptr<Subject>(s), weak] {
      auto live = weak.lock();
      auto subj = subject.lock();
      if (live && subj) subj->detach(live.get());
    });
  }
}

void Hub::start_expiry() {
  if (options_.subject_expiry.count() <= 0) return;
  expiry_timer_.expires_after(std::chrono::seconds(1));
  expiry_timer_.async_wait([this](const boost::system::error_code& ec) {
    if (ec || expiry_stopped_) return;
    expire();
    start_expiry();
  });
}

void Hub::expire() {
  const auto now = Clock::now();
  std::vector<std::string> idle;
  {
    std::lock_guard lock(mu_);
    for (auto& [n, s] : subjects_) {
      if (s->expirable(now, options_.subject_expiry)) idle.push_back(n);
    }
  }
  for (const auto& n : idle) {
    if (remove(n, {}, false)) metrics_.subjects_expired.fetch_add(1, std::memory_order_relaxed);
  }
  if (!idle.empty()) {
    spdlog::info("{} idle subject(s) never configured removed (--subject-expiry-s {}), first {}",
                 idle.size(), options_.subject_expiry.count(), idle.front());
  }
}

void Hub::shutdown_sessions() {
  asio::post(expiry_timer_.get_executor(), [this] {
    expiry_stopped_ = true;
    expiry_timer_.cancel();
  });
  std::vector<std::shared_ptr<SubscriberSession>> live;
  {
    std::lock_guard lock(mu_);
    for (auto& w : sessions_) {
      if (auto s = w.lock()) live.push_back(std::move(s));
    }
    subscriptions_.clear();
  }
  for (auto& s : live) s->shutdown();
}

}  // namespace pigstream::server
