#include "hub.hpp"

#include <spdlog/spdlog.h>

#include <fcntl.h>
#include <unistd.h>
#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <sstream>

namespace pigstream::server {

namespace {

constexpr std::string_view kStateSuffix = ".calibration.json";

const protocol::PartsFilter kAllParts{};

}  // namespace

bool same_parts(const protocol::PartsFilter& a, const protocol::PartsFilter& b) {
  return a.joints == b.joints && a.segments == b.segments && a.angles == b.angles &&
         a.nexus_bones == b.nexus_bones && a.named_only == b.named_only &&
         a.joint_only == b.joint_only && a.segment_only == b.segment_only &&
         a.angle_only == b.angle_only;
}

bool Subscription::wants(std::string_view subject) const {
  if (req.subjects.empty()) return true;
  return std::find(req.subjects.begin(), req.subjects.end(), subject) != req.subjects.end();
}

Subject::Subject(std::string subject_name, Strand strand_executor)
    : name(std::move(subject_name)), strand(std::move(strand_executor)) {}

Hub::Hub(asio::io_context& ioc, HubOptions options, Metrics& metrics)
    : ioc_(ioc), options_(std::move(options)), metrics_(metrics) {}

// ------------------------------------------------------------------ ingest

void Hub::ingest(std::string_view bytes, Transport transport, Clock::time_point received) {
  thread_local protocol::MarkerMessage msg;
  if (bytes.size() > protocol::kMaxMessageBytes) {
    reject(protocol::ErrorKind::TooLarge, name(transport),
           "message of " + std::to_string(bytes.size()) + " bytes over the limit of " +
               std::to_string(protocol::kMaxMessageBytes));
    return;
  }
  msg.subject.clear();
  if (auto err = protocol::decode_markers(bytes, msg)) {
    metrics_.count(err->kind);
    if (protocol::valid_subject_name(msg.subject)) {
      if (auto s = find(msg.subject)) s->invalid.fetch_add(1, std::memory_order_relaxed);
    }
    log_rejected(name(transport), err->message);
    return;
  }
  std::shared_ptr<Subject> s = find(msg.subject);
  if (!s) {
    auto created = get_or_create(msg.subject, name(transport));
    if (!created.ok()) {
      metrics_.dropped_limit.fetch_add(1, std::memory_order_relaxed);
      log_rejected(name(transport), created.status().message());
      return;
    }
    s = std::move(created.value());
  }
  s->frames_in[static_cast<std::size_t>(transport)].fetch_add(1, std::memory_order_relaxed);
  Message raw;
  if (s->markers_subscribers.load(std::memory_order_relaxed) > 0) {
    raw = std::make_shared<const std::string>(bytes);
  }
  s->pending.fetch_add(1, std::memory_order_relaxed);
  asio::post(s->strand, [this, s, frame = msg.frame, received, raw = std::move(raw)]() mutable {
    s->pending.fetch_sub(1, std::memory_order_relaxed);
    process(s, frame, received, raw);
  });
}

void Hub::process(const std::shared_ptr<Subject>& sp, core::MarkerFrame& frame,
                  Clock::time_point received, const Message& raw) {
  Subject& s = *sp;
  if (s.removed.load(std::memory_order_relaxed)) return;
  const core::InputConvention& input = s.input ? *s.input : options_.input;
  if (input.up != core::UpAxis::Z || input.units != core::Units::Millimetres) {
    core::to_lab_mm(input, frame);
  }
  const core::FrameOutcome outcome = s.pipeline.process(frame, s.k);

  // Drop subscriptions that ended (swap-and-pop keeps this O(1) per entry).
  for (std::size_t i = 0; i < s.entries.size();) {
    if (!s.entries[i].sub->active()) {
      if (s.entries[i].sub->req.markers) s.markers_subscribers.fetch_sub(1);
      s.entries[i] = std::move(s.entries.back());
      s.entries.pop_back();
    } else {
      ++i;
    }
  }
  if (raw) {
    for (auto& e : s.entries) {
      if (e.sub->req.markers) e.sub->session->enqueue(raw, received);
    }
  }
  if (outcome.new_sequence) s.sequences.fetch_add(1, std::memory_order_relaxed);
  if (outcome.lost > 0)
    s.lost.fetch_add(static_cast<std::uint64_t>(outcome.lost), std::memory_order_relaxed);
  if (!outcome.processed) {
    s.late.fetch_add(1, std::memory_order_relaxed);
    return;
  }
  if (outcome.progression_changed) {
    spdlog::info("subject {}: progression now {}", s.name,
                 s.pipeline.progression() ? core::name(*s.pipeline.progression()) : "none");
    announce_calibration(s);
  }

  const auto t_encode = Clock::now();
  const auto latency_us =
      std::chrono::duration_cast<std::chrono::microseconds>(t_encode - received).count();
  auto encoded = std::make_shared<std::string>();
  encoded->reserve(s.last_encoded_size + 256);
  protocol::encode_kinematics(s.name, s.k, latency_us, kAllParts, *encoded);
  s.last_encoded_size = encoded->size();
  const Message main_msg = std::move(encoded);

  s.variants.clear();
  for (auto& e : s.entries) {
    const Subscription& sub = *e.sub;
    if (!sub.req.kinematics) continue;
    if (sub.min_interval.count() > 0) {
      if (received < e.next_due) continue;
      e.next_due = (e.next_due + sub.min_interval > received) ? e.next_due + sub.min_interval
                                                              : received + sub.min_interval;
    }
    if (sub.default_parts) {
      sub.session->enqueue(main_msg, received);
      continue;
    }
    Message* variant = nullptr;
    for (auto& [filter, m] : s.variants) {
      if (same_parts(*filter, sub.req.parts)) variant = &m;
    }
    if (!variant) {
      auto v = std::make_shared<std::string>();
      protocol::encode_kinematics(s.name, s.k, latency_us, sub.req.parts, *v);
      s.variants.emplace_back(&sub.req.parts, std::move(v));
      variant = &s.variants.back().second;
    }
    sub.session->enqueue(*variant, received);
  }
  s.variants.clear();
  s.frames_out.fetch_add(1, std::memory_order_relaxed);
  metrics_.latency.observe(Clock::now() - received);
}

void Hub::reject(protocol::ErrorKind kind, std::string_view source, std::string_view message) {
  metrics_.count(kind);
  log_rejected(source, message);
}

void Hub::log_rejected(std::string_view source, std::string_view message) {
  const std::int64_t now = Clock::now().time_since_epoch().count();
  std::int64_t last = last_reject_log_ns_.load(std::memory_order_relaxed);
  if (now - last >= 1'000'000'000 &&
      last_reject_log_ns_.compare_exchange_strong(last, now, std::memory_order_relaxed)) {
    const std::uint64_t suppressed = suppressed_rejects_.exchange(0);
    if (suppressed > 0) {
      spdlog::warn("{} ingest: rejected: {} ({} more rejected in the last second, see /metrics)",
                   source, message, suppressed);
    } else {
      spdlog::warn("{} ingest: rejected: {}", source, message);
    }
  } else {
    suppressed_rejects_.fetch_add(1, std::memory_order_relaxed);
    spdlog::debug("{} ingest: rejected: {}", source, message);
  }
}

// ------------------------------------------------------------------ subjects

std::shared_ptr<Subject> Hub::find(std::string_view name) const {
  std::lock_guard lock(mu_);
  auto it = subjects_.find(name);
  return it == subjects_.end() ? nullptr : it->second;
}

core::Result<std::shared_ptr<Subject>> Hub::get_or_create(std::string_view name,
                                                          std::string_view why) {
  if (!protocol::valid_subject_name(name)) {
    return core::Status::Error("bad subject name '" + std::string(name.substr(0, 80)) +
                               "' (expected [A-Za-z0-9_.-]{1,64})");
  }
  std::lock_guard lock(mu_);
  if (auto it = subjects_.find(name); it != subjects_.end()) return it->second;
  if (subjects_.size() >= options_.max_subjects) {
    return core::Status::Error("subject '" + std::string(name) + "' refused: --max-subjects " +
                               std::to_string(options_.max_subjects) + " reached");
  }
  auto s = std::make_shared<Subject>(std::string(name), asio::make_strand(ioc_.get_executor()));
  if (options_.calibration_limits.any()) {
    core::SubjectConfig cfg = s->pipeline.config();
    cfg.limits = options_.calibration_limits;
    s->pipeline.configure(cfg);
  }
  subjects_.emplace(s->name, s);
  spdlog::info("subject {} created ({}); {} subject(s)", s->name, why, subjects_.size());
  std::vector<std::shared_ptr<Subscription>> subs;
  for (auto& sub : subscriptions_) {
    if (sub->active() && sub->wants(s->name)) {
      subs.push_back(sub);
      // Counted now, so that the raw bytes of this very first frame are kept.
      if (sub->req.markers) s->markers_subscribers.fetch_add(1);
    }
  }
  asio::post(s->strand, [this, s, subs = std::move(subs)] {
    for (auto& sub : subs) add_entry(*s, sub, true);
  });
  return s;
}

bool Hub::remove(std::string_view name) {
  std::shared_ptr<Subject> s;
  {
    std::lock_guard lock(mu_);
    auto it = subjects_.find(name);
    if (it == subjects_.end()) return false;
    s = it->second;
    subjects_.erase(it);
  }
  s->removed.store(true);
  asio::post(s->strand, [s] { s->entries.clear(); });
  forget_state(name);
  spdlog::info("subject {} deleted", name);
  return true;
}

std::vector<std::shared_ptr<Subject>> Hub::subjects() const {
  std::lock_guard lock(mu_);
  std::vector<std::shared_ptr<Subject>> out;
  out.reserve(subjects_.size());
  for (auto& [n, s] : subjects_) out.push_back(s);
  return out;
}

// ------------------------------------------------------------------ subscribers

std::shared_ptr<Subscription> Hub::subscribe(std::shared_ptr<SubscriberSession> session,
                                             const protocol::SubscribeRequest& req,
                                             const std::shared_ptr<Subscription>& previous) {
  auto sub = std::make_shared<Subscription>();
  sub->session = std::move(session);
  sub->req = req;
  sub->default_parts = same_parts(req.parts, kAllParts);
  if (req.max_rate_hz > 0) {
    sub->min_interval = std::chrono::duration_cast<Clock::duration>(
        std::chrono::duration<double>(1.0 / req.max_rate_hz));
  }
  if (previous) previous->cancelled.store(true);
  std::lock_guard lock(mu_);
  std::erase_if(subscriptions_, [](const auto& s) { return !s->active(); });
  subscriptions_.push_back(sub);
  for (auto& [n, s] : subjects_) {
    if (!sub->wants(n)) continue;
    if (sub->req.markers) s->markers_subscribers.fetch_add(1);
    asio::post(s->strand, [this, s = s, sub] { add_entry(*s, sub, true); });
  }
  return sub;
}

void Hub::attach(const std::shared_ptr<SubscriberSession>& session,
                 std::shared_ptr<Subscription>& current) {
  if (session->closed()) return;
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
  if (auto err = protocol::decode_subscribe(bytes, req)) {
    metrics_.count(err->kind);
    spdlog::warn("{} subscriber {} #{}: bad message: {}", name(session->transport()),
                 session->peer(), session->id(), err->message);
    protocol::encode_error(err->message, *reply);
    session->enqueue(std::move(reply));
    return;
  }
  protocol::encode_subscribed(req, *reply);
  session->enqueue(std::move(reply));
  std::string subjects;
  for (const auto& s : req.subjects) subjects += (subjects.empty() ? "" : ",") + s;
  spdlog::info("{} subscriber {} #{}: subscribed (subjects: {}, markers: {}, max rate: {} Hz)",
               name(session->transport()), session->peer(), session->id(),
               subjects.empty() ? "all" : subjects, req.markers, req.max_rate_hz);
  current = subscribe(session, req, current);
}

void Hub::add_entry(Subject& s, const std::shared_ptr<Subscription>& sub, bool send_calibration) {
  // markers_subscribers was counted by the caller.
  if (!sub->active() || s.removed.load()) {
    if (sub->req.markers) s.markers_subscribers.fetch_sub(1);
    return;
  }
  s.entries.push_back({sub, {}});
  if (send_calibration && sub->req.calibrations) sub->session->enqueue(calibration_message(s));
}

void Hub::track(const std::shared_ptr<SubscriberSession>& session) {
  std::lock_guard lock(mu_);
  std::erase_if(sessions_, [](const auto& w) { return w.expired(); });
  sessions_.push_back(session);
}

void Hub::shutdown_sessions() {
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

// ------------------------------------------------------------------ calibration

Message Hub::calibration_message(Subject& s) const {
  auto m = std::make_shared<std::string>();
  if (const auto& c = s.pipeline.calibration()) {
    protocol::encode_calibration(s.name, *c, s.pipeline.progression(), *m);
  } else {
    protocol::encode_no_calibration(s.name, s.pipeline.config(), s.pipeline.progression(), *m);
  }
  return m;
}

void Hub::announce_calibration(Subject& s) {
  Message m = calibration_message(s);
  for (auto& e : s.entries) {
    if (e.sub->active() && e.sub->req.calibrations) e.sub->session->enqueue(m);
  }
}

void Hub::mirror_state(Subject& s) { s.state.store(static_cast<std::uint8_t>(s.pipeline.state())); }

std::filesystem::path Hub::state_file(std::string_view name) const {
  return options_.state_dir / (std::string(name) + std::string(kStateSuffix));
}

core::Status Hub::persist(Subject& s) {
  if (options_.state_dir.empty() || !s.pipeline.calibration()) return core::Status::Ok();
  const std::string bytes = protocol::encode_calibration_state(s.name, *s.pipeline.calibration());
  const std::filesystem::path final_path = state_file(s.name);
  const std::filesystem::path tmp_path = final_path.string() + ".tmp";
  const int fd = ::open(tmp_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) {
    return core::Status::Error("cannot write " + tmp_path.string() + ": " + std::strerror(errno));
  }
  std::size_t done = 0;
  while (done < bytes.size()) {
    const ssize_t n = ::write(fd, bytes.data() + done, bytes.size() - done);
    if (n < 0) {
      if (errno == EINTR) continue;
      const std::string why = std::strerror(errno);
      ::close(fd);
      ::unlink(tmp_path.c_str());
      return core::Status::Error("cannot write " + tmp_path.string() + ": " + why);
    }
    done += static_cast<std::size_t>(n);
  }
  const bool synced = ::fsync(fd) == 0;
  ::close(fd);
  if (!synced || ::rename(tmp_path.c_str(), final_path.c_str()) != 0) {
    const std::string why = std::strerror(errno);
    ::unlink(tmp_path.c_str());
    return core::Status::Error("cannot replace " + final_path.string() + ": " + why);
  }
  // Make the rename itself durable.
  if (const int dfd = ::open(options_.state_dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
      dfd >= 0) {
    ::fsync(dfd);
    ::close(dfd);
  }
  spdlog::info("subject {}: calibration saved to {}", s.name, final_path.string());
  return core::Status::Ok();
}

void Hub::forget_state(std::string_view name) {
  if (options_.state_dir.empty()) return;
  std::error_code ec;
  if (std::filesystem::remove(state_file(name), ec)) {
    spdlog::info("subject {}: saved calibration removed", name);
  }
}

void Hub::load_state() {
  if (options_.state_dir.empty()) return;
  std::error_code ec;
  std::filesystem::create_directories(options_.state_dir, ec);
  if (ec) {
    spdlog::error("state dir {}: {}", options_.state_dir.string(), ec.message());
    return;
  }
  std::vector<std::filesystem::path> files;
  for (const auto& entry : std::filesystem::directory_iterator(options_.state_dir, ec)) {
    const std::string fname = entry.path().filename().string();
    if (fname.size() > kStateSuffix.size() && fname.ends_with(kStateSuffix)) {
      files.push_back(entry.path());
    }
  }
  std::sort(files.begin(), files.end());
  for (const auto& path : files) {
    std::ifstream in(path, std::ios::binary);
    std::stringstream ss;
    ss << in.rdbuf();
    std::string subject;
    auto cal = protocol::decode_calibration_state(ss.str(), &subject);
    if (!cal.ok()) {
      spdlog::error("state file {} ignored: {}", path.string(), cal.status().message());
      continue;
    }
    const std::string stem =
        path.filename().string().substr(0, path.filename().string().size() - kStateSuffix.size());
    if (subject.empty()) subject = stem;
    auto s = get_or_create(subject, "state dir");
    if (!s.ok()) {
      spdlog::error("state file {} ignored: {}", path.string(), s.status().message());
      continue;
    }
    Subject& subj = **s;
    subj.pipeline.configure(cal->config);
    if (auto st = subj.pipeline.import_calibration(*cal); !st.ok()) {
      spdlog::error("state file {} ignored: {}", path.string(), st.message());
      continue;
    }
    mirror_state(subj);
    spdlog::info("subject {}: calibration loaded from {} ({})", subj.name, path.string(),
                 core::name(subj.pipeline.state()));
  }
}

// ------------------------------------------------------------------ metrics

void Hub::render_metrics(std::string& out) const {
  std::vector<std::shared_ptr<Subject>> subs = subjects();
  std::vector<std::shared_ptr<SubscriberSession>> sessions;
  {
    std::lock_guard lock(mu_);
    for (auto& w : sessions_) {
      if (auto s = w.lock()) sessions.push_back(std::move(s));
    }
  }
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
  help("pigstream_frames_in_total", "counter", "Marker frames accepted, by subject and transport.");
  for (auto& s : subs) {
    const std::string subj = "subject=\"" + label_value(s->name) + "\"";
    for (Transport t : {Transport::Udp, Transport::Tcp}) {
      append_sample(out, "pigstream_frames_in_total",
                    subj + ",transport=\"" + std::string(name(t)) + "\"",
                    static_cast<double>(s->frames_in[static_cast<std::size_t>(t)].load()));
    }
  }
  help("pigstream_frames_out_total", "counter", "Kinematics frames encoded and fanned out.");
  for (auto& s : subs) {
    append_sample(out, "pigstream_frames_out_total", "subject=\"" + label_value(s->name) + "\"",
                  static_cast<double>(s->frames_out.load()));
  }
  help("pigstream_parse_errors_total", "counter", "Ingest messages rejected, by kind.");
  for (std::size_t i = 0; i < kErrorKindCount; ++i) {
    append_sample(
        out, "pigstream_parse_errors_total",
        "kind=\"" + std::string(protocol::name(static_cast<protocol::ErrorKind>(i))) + "\"",
        static_cast<double>(metrics_.parse_errors[i].load()));
  }
  help("pigstream_frames_dropped_total", "counter",
       "Frames not processed, by subject and reason (late, lost, invalid, limit).");
  for (auto& s : subs) {
    const std::string subj = "subject=\"" + label_value(s->name) + "\",reason=";
    append_sample(out, "pigstream_frames_dropped_total", subj + "\"late\"",
                  static_cast<double>(s->late.load()));
    append_sample(out, "pigstream_frames_dropped_total", subj + "\"lost\"",
                  static_cast<double>(s->lost.load()));
    append_sample(out, "pigstream_frames_dropped_total", subj + "\"invalid\"",
                  static_cast<double>(s->invalid.load()));
  }
  append_sample(out, "pigstream_frames_dropped_total", "subject=\"\",reason=\"limit\"",
                static_cast<double>(metrics_.dropped_limit.load()));
  help("pigstream_sequences_total", "counter", "Frame sequences started, by subject.");
  for (auto& s : subs) {
    append_sample(out, "pigstream_sequences_total", "subject=\"" + label_value(s->name) + "\"",
                  static_cast<double>(s->sequences.load()));
  }
  help("pigstream_subject_state", "gauge", "1 for the state each subject is in.");
  for (auto& s : subs) {
    append_sample(out, "pigstream_subject_state",
                  "subject=\"" + label_value(s->name) + "\",state=\"" +
                      std::string(core::name(s->current_state())) + "\"",
                  1);
  }
  help("pigstream_subject_pending_frames", "gauge",
       "Frames waiting for a subject's pipeline (its strand queue depth).");
  for (auto& s : subs) {
    append_sample(out, "pigstream_subject_pending_frames",
                  "subject=\"" + label_value(s->name) + "\"",
                  static_cast<double>(s->pending.load()));
  }
  help("pigstream_subjects", "gauge", "Subjects that exist.");
  append_sample(out, "pigstream_subjects", "", static_cast<double>(subs.size()));
  help("pigstream_subscriber_dropped_total", "counter",
       "Queued messages dropped (oldest first) because a subscriber fell behind.");
  append_sample(out, "pigstream_subscriber_dropped_total", "",
                static_cast<double>(metrics_.subscriber_dropped.load()));
  help("pigstream_subscribers_stalled_total", "counter",
       "Subscribers disconnected after making no progress for the stall timeout.");
  append_sample(out, "pigstream_subscribers_stalled_total", "",
                static_cast<double>(metrics_.subscribers_stalled.load()));
  help("pigstream_subscribers", "gauge", "Connected subscribers, by transport.");
  for (Transport t : {Transport::Tcp, Transport::Ws}) {
    append_sample(out, "pigstream_subscribers", "transport=\"" + std::string(name(t)) + "\"",
                  static_cast<double>(metrics_.subscribers[static_cast<std::size_t>(t)].load()));
  }
  help("pigstream_subscriber_queue_depth", "gauge",
       "Messages queued for each subscriber (id is the session number in the logs).");
  std::size_t depth_total = 0, depth_max = 0;
  for (auto& s : sessions) {
    if (s->closed()) continue;
    const std::size_t d = s->queue_depth();
    depth_total += d;
    depth_max = std::max(depth_max, d);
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
                static_cast<double>(metrics_.ingest_connections.load()));
  help("pigstream_control_requests_total", "counter", "HTTP requests served.");
  append_sample(out, "pigstream_control_requests_total", "",
                static_cast<double>(metrics_.control_requests.load()));
  help("pigstream_control_errors_total", "counter", "HTTP requests answered with 4xx/5xx.");
  append_sample(out, "pigstream_control_errors_total", "",
                static_cast<double>(metrics_.control_errors.load()));
  help("pigstream_latency_seconds", "histogram",
       "Marker datagram or line received -> its kinematics frame handed to the subscriber queues.");
  metrics_.latency.render("pigstream_latency_seconds", out);
  help("pigstream_delivery_latency_seconds", "histogram",
       "Marker datagram or line received -> the write of its kinematics (or raw markers) to one "
       "subscriber socket started; one observation per subscriber and message.");
  metrics_.delivery_latency.render("pigstream_delivery_latency_seconds", out);
}

}  // namespace pigstream::server
