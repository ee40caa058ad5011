#include "subject.hpp"

#include <spdlog/spdlog.h>

#include <atomic>
#include <cmath>
#include <string_view>

namespace pigstream::server {
Subject::Subject(std::string name, Strand strand, const SubjectEnv& env)
    : name_(std::move(name)), strand_(std::move(strand)), env_(env) {
  pipeline_.set_max_frame_jump(env_.max_frame_jump);
  last_active_.store(Clock::now().time_since_epoch().count(), std::memory_order_relaxed);
  if (env_.calibration_limits.any()) {
    core::SubjectConfig cfg = pipeline_.config();
    cfg.limits = env_.calibration_limits;
    pipeline_.configure(cfg);
  }
  // What a subscriber attached now receives; announce() sends only what differs from it.
  announced_ = *calibration_message();
}

void Subject::count_received(Transport t, Clock::time_point received) {
  frames_in_[static_cast<std::size_t>(t)].fetch_add(1, std::memory_order_relaxed);
  last_active_.store(received.time_since_epoch().count(), std::memory_order_relaxed);
}

bool Subject::expirable(Clock::time_point now, Clock::duration idle) const {
  const Clock::time_point last(Clock::duration(last_active_.load(std::memory_order_relaxed)));
  return !configured_.load() && state() == core::State::Uncalibrated && pending() == 0 &&
         now - last > idle;
}

protocol::SubjectCounters Subject::counters() const {
  protocol::SubjectCounters c;
  for (const auto& n : frames_in_) c.frames_in += n.load(std::memory_order_relaxed);
  c.frames_processed = frames_processed_.load(std::memory_order_relaxed);
  c.late = late_.load(std::memory_order_relaxed);
  c.lost = lost_.load(std::memory_order_relaxed);
  c.sequences = sequences_.load(std::memory_order_relaxed);
  c.invalid = invalid_.load(std::memory_order_relaxed);
  c.frames_out = frames_out_.load(std::memory_order_relaxed);
  return c;
}

// ------------------------------------------------------------------ frames

void Subject::ingest(core::MarkerFrame& frame, Clock::time_point received, const Message& raw) {
  pending_.fetch_sub(1, std::memory_order_relaxed);
  if (removed()) return;
  const core::InputConvention& in = input();
  if (in.up != core::UpAxis::Z || in.units != core::Units::Millimetres) {
    core::to_lab_mm(in, frame);
  }
  const double t_s = frame.time && std::isfinite(*frame.time)
                         ? *frame.time
                         : std::chrono::duration<double>(received.time_since_epoch()).count();
  prepare_frame(frame, t_s);
  const core::FrameOutcome outcome = pipeline_.process(frame, k_);
  finish_frame(outcome, t_s);
  const core::PipelineCounters& pc = pipeline_.counters();
  frames_processed_.store(pc.frames_processed, std::memory_order_relaxed);
  late_.store(pc.late, std::memory_order_relaxed);
  lost_.store(pc.lost, std::memory_order_relaxed);
  sequences_.store(pc.sequences, std::memory_order_relaxed);

  // Drop subscriptions that ended (swap-and-pop keeps this O(1) per entry).
  for (std::size_t i = 0; i < entries_.size();) {
    if (!entries_[i].sub->active()) {
      drop_entry(i);
    } else {
      ++i;
    }
  }
  if (raw) {
    for (auto& e : entries_) {
      if (e.sub->req.markers) e.sub->send(raw, received);
    }
  }
  if (!outcome.processed) return;
  if (outcome.progression_changed) {
    spdlog::info("subject {}: progression now {}", name_,
                 pipeline_.progression() ? core::name(*pipeline_.progression()) : "none");
    announce();
  }
  fan_out(received);
}

void Subject::fan_out(Clock::time_point received) {
  const auto t_encode = Clock::now();
  const auto latency_us =
      std::chrono::duration_cast<std::chrono::microseconds>(t_encode - received).count();
  // Each encoding is made once, the first time a subscriber needs it (none without one);
  // [1]: the raw frames (smoothing on, subscribers with "raw").
  Message main_msg[2];
  const protocol::FrameNotes notes[2] = {frame_notes(false), frame_notes(true)};
  for (auto& e : entries_) {
    const Subscription& sub = *e.sub;
    if (!sub.req.kinematics) continue;
    if (sub.min_interval.count() > 0) {
      if (received < e.next_due) continue;
      e.next_due = (e.next_due + sub.min_interval > received) ? e.next_due + sub.min_interval
                                                              : received + sub.min_interval;
    }
    const bool raw = sub.req.raw && raw_pipeline_;
    const core::Kinematics& k = raw ? raw_k_ : k_;
    const protocol::FrameNotes* n = notes[raw].any() ? &notes[raw] : nullptr;
    if (sub.default_parts) {
      if (!main_msg[raw]) {
        std::string& encoded = encoded_buffer(encoded_[raw]);
        protocol::encode_kinematics(name_, k, latency_us, kAllParts, encoded, n);
        last_encoded_size_ = encoded.size();
        main_msg[raw] = encoded_[raw];
      }
      sub.send(main_msg[raw], received);
      continue;
    }
    Message* variant = nullptr;
    for (auto& v : variants_) {
      if (v.raw == raw && *v.filter == sub.req.parts) {
        variant = &v.message;
        break;
      }
    }
    if (!variant) {
      auto v = std::make_shared<std::string>();
      protocol::encode_kinematics(name_, k, latency_us, sub.req.parts, *v, n);
      variants_.push_back({&sub.req.parts, raw, std::move(v)});
      variant = &variants_.back().message;
    }
    sub.send(*variant, received);
  }
  variants_.clear();
  frames_out_.fetch_add(1, std::memory_order_relaxed);
  env_.metrics.latency.observe(Clock::now() - received);
}

std::string& Subject::encoded_buffer(std::shared_ptr<std::string>& slot) {
  if (slot && slot.use_count() == 1) {
    // Every session that held it has let go; their releases happen before this reuse.
    std::atomic_thread_fence(std::memory_order_acquire);
    slot->clear();
  } else {
    slot = std::make_shared<std::string>();
    slot->reserve(last_encoded_size_ + 256);
  }
  return *slot;
}

// ------------------------------------------------------------------ commands

core::Status Subject::configure(const protocol::SubjectUpdate& u) {
  configured_.store(true);
  core::SubjectConfig cfg = pipeline_.config();
  u.apply(cfg);
  pipeline_.configure(cfg);
  sync_raw_pipeline();
  if (u.up_axis || u.units) {
    core::InputConvention in = input();
    u.apply(in);
    input_ = in;
  }
  spdlog::info(
      "subject {}: measurements and policies set (head offset {}, progression {}, input {})", name_,
      protocol::head_offset_policy_text(cfg.head_offset), core::name(cfg.progression),
      protocol::input_convention_text(input()));
  mirror_state();
  const core::Status saved = locked() ? save() : core::Status::Ok();
  announce();
  return logged(saved, "calibration changed but not saved: ");
}

core::Status Subject::start_calibration() {
  configured_.store(true);
  pipeline_.start_calibration();
  sync_raw_pipeline();
  mirror_state();
  announce();
  spdlog::info("subject {}: calibration started", name_);
  return core::Status::Ok();
}

core::Status Subject::lock(bool force) {
  if (pipeline_.state() != core::State::Calibrating) {
    return core::Status::FailedPrecondition(
        "subject '" + name_ + "' is not calibrating (POST .../calibration/start first)");
  }
  auto locked = pipeline_.lock(force);
  if (!locked.ok()) {
    const std::string& why = locked.status().message();
    spdlog::warn("subject {}: lock refused: {}", name_, why);
    return core::Status::FailedPrecondition("lock refused: " + why);
  }
  gaps_.set_reference(locked->cluster_shapes);
  sync_raw_pipeline();
  mirror_state();
  spdlog::info("subject {}: calibration locked ({} frames{}), progression {}", name_,
               locked->frames_used, force ? ", forced" : "",
               pipeline_.progression() ? core::name(*pipeline_.progression()) : "none");
  const core::Status saved = save();
  announce();
  return logged(saved, "calibration locked but not saved: ");
}

core::Status Subject::reset() {
  pipeline_.reset();
  gaps_.set_reference({});
  sync_raw_pipeline();
  mirror_state();
  const core::Status removed_file = save();
  announce();
  spdlog::info("subject {}: reset (uncalibrated)", name_);
  return logged(removed_file, "reset but the saved calibration not removed: ");
}

core::Status Subject::restore(const core::Calibration& calibration,
                              const std::optional<core::InputConvention>& input) {
  configured_.store(true);
  if (input) input_ = *input;
  pipeline_.configure(calibration.config);
  if (auto st = pipeline_.import_calibration(calibration); !st.ok()) {
    return core::Status::InvalidArgument(st.message());
  }
  gaps_.set_reference(calibration.cluster_shapes);  // none in an older state file
  sync_raw_pipeline();
  mirror_state();
  announce();
  return core::Status::Ok();
}

void Subject::attach(const std::shared_ptr<Subscription>& sub) {
  // markers_subscribers_ was counted by the caller (expect_markers_subscriber).
  if (!sub->active() || removed()) {
    if (sub->req.markers) markers_subscribers_.fetch_sub(1);
    return;
  }
  entries_.push_back({sub, {}});
  if (sub->req.calibrations) sub->send(calibration_message());
  if (sub->req.calibrations && !evaluator_.empty()) sub->send(targets_message());
}

void Subject::detach(const Subscription* sub) {
  for (std::size_t i = 0; i < entries_.size(); ++i) {
    if (entries_[i].sub.get() == sub) return drop_entry(i);
  }
}

core::Status Subject::remove() {
  removed_.store(true);
  while (!entries_.empty()) drop_entry(entries_.size() - 1);
  const core::Status feedback =
      env_.biofeedback_store ? env_.biofeedback_store->remove(name_) : core::Status::Ok();
  const core::Status calibration = env_.store.remove(name_);
  return calibration.ok() ? feedback : calibration;
}

void Subject::drop_entry(std::size_t i) {
  if (entries_[i].sub->req.markers) markers_subscribers_.fetch_sub(1);
  entries_[i] = std::move(entries_.back());
  entries_.pop_back();
}

// ------------------------------------------------------------------ invariants

core::Status Subject::logged(const core::Status& st, std::string_view prefix) const {
  if (st.ok()) return st;
  spdlog::error("subject {}: {}", name_, st.message());
  return st.with_prefix(prefix);
}

void Subject::mirror_state() { state_.store(static_cast<std::uint8_t>(pipeline_.state())); }

core::Status Subject::save() {
  if (!pipeline_.calibration()) return env_.store.remove(name_);
  const core::InputConvention in = input();
  return env_.store.save(name_,
                         protocol::encode_calibration_state(name_, *pipeline_.calibration(), &in));
}

void Subject::announce() {
  Message m = calibration_message();
  if (*m == announced_) return;
  announced_ = *m;
  for (auto& e : entries_) {
    if (e.sub->active() && e.sub->req.calibrations) e.sub->send(m);
  }
}

// ------------------------------------------------------------------ queries

Message Subject::calibration_message() const {
  auto m = std::make_shared<std::string>();
  if (const auto& c = pipeline_.calibration()) {
    protocol::encode_calibration(name_, *c, pipeline_.progression(), *m);
  } else {
    protocol::encode_no_calibration(name_, pipeline_.config(), pipeline_.progression(), *m);
  }
  return m;
}

protocol::SubjectReport Subject::report(std::string& calibration) const {
  protocol::SubjectReport r;
  r.name = name_;
  r.state = pipeline_.state();
  r.config = pipeline_.config();
  r.progression = pipeline_.progression();
  r.input = input();
  calibration = locked() ? *calibration_message() : std::string();
  r.calibration = calibration;
  r.counters = counters();
  r.counters.occlusions = pipeline_.counters().occlusions;
  return r;
}

}  // namespace pigstream::server
