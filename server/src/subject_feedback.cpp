// Subject's biofeedback: targets (evaluated every frame, announced, saved), causal
// smoothing with its raw pipeline, short-gap filling (docs/biofeedback.md). Same class,
// same strand rules as subject.cpp.
#include "subject.hpp"

#include <spdlog/spdlog.h>

#include <algorithm>

namespace pigstream::server {

// ------------------------------------------------------------------ per frame

void Subject::prepare_frame(core::MarkerFrame& frame, double t_s) {
  filled_ = gaps_.fill(frame, t_s);
  if (!raw_pipeline_) return;
  raw_frame_ = frame;
  smoother_.smooth(frame, t_s);
}

void Subject::finish_frame(const core::FrameOutcome& outcome, double t_s) {
  if (raw_pipeline_) raw_pipeline_->process(raw_frame_, raw_k_);
  if (!outcome.processed) return;
  if (!evaluator_.empty()) evaluator_.evaluate(k_, t_s, verdicts_);
}

protocol::FrameNotes Subject::frame_notes(bool raw) const {
  protocol::FrameNotes n;
  if (!evaluator_.empty()) {
    n.targets = &evaluator_.targets();
    n.verdicts = &verdicts_;
  }
  if (smoother_.config().enabled) n.smoothed = !raw;
  n.filled = filled_;
  return n;
}

void Subject::sync_raw_pipeline() {
  if (!smoother_.config().enabled) {
    raw_pipeline_.reset();
    return;
  }
  if (!raw_pipeline_) raw_pipeline_.emplace(pipeline_.config());
  raw_pipeline_->configure(pipeline_.config());
  // The raw pipeline never calibrates itself (no second static kept): it adopts the lock.
  if (const auto& c = pipeline_.calibration()) {
    if (auto st = raw_pipeline_->import_calibration(*c); !st.ok()) {
      spdlog::error("subject {}: raw pipeline refused the calibration: {}", name_, st.message());
    }
  } else if (raw_pipeline_->state() != core::State::Uncalibrated) {
    raw_pipeline_->reset();
  }
}

// ------------------------------------------------------------------ commands

core::Status Subject::set_targets(std::vector<core::Target> targets) {
  if (auto e = core::targets_error(targets); !e.empty()) return core::Status::InvalidArgument(e);
  evaluator_.set(std::move(targets));
  verdicts_.clear();
  spdlog::info("subject {}: {} target(s) set", name_, evaluator_.targets().size());
  const core::Status saved = save_biofeedback();
  announce_targets();
  return logged(saved, "targets set but not saved: ");
}

core::Status Subject::add_target(core::Target target) {
  const auto& ts = evaluator_.targets();
  if (std::any_of(ts.begin(), ts.end(), [&](const auto& t) { return t.name == target.name; })) {
    return core::Status::FailedPrecondition("subject '" + name_ + "' already has a target '" +
                                            target.name + "' (PUT .../targets/" + target.name +
                                            " replaces it)");
  }
  std::vector<core::Target> next = ts;
  next.push_back(std::move(target));
  return set_targets(std::move(next));
}

core::Status Subject::put_target(core::Target target) {
  std::vector<core::Target> next = evaluator_.targets();
  auto it =
      std::find_if(next.begin(), next.end(), [&](const auto& t) { return t.name == target.name; });
  if (it != next.end()) {
    *it = std::move(target);
  } else {
    next.push_back(std::move(target));
  }
  return set_targets(std::move(next));
}

core::Status Subject::remove_target(std::string_view target) {
  std::vector<core::Target> next = evaluator_.targets();
  const auto n = std::erase_if(next, [&](const auto& t) { return t.name == target; });
  if (n == 0) {
    return core::Status::NotFound("subject '" + name_ + "' has no target '" + std::string(target) +
                                  "'");
  }
  return set_targets(std::move(next));
}

core::Status Subject::set_smoothing(const core::SmoothingConfig& config) {
  smoother_.configure(config);
  sync_raw_pipeline();
  spdlog::info("subject {}: smoothing {} (cutoff {} Hz)", name_, config.enabled ? "on" : "off",
               config.cutoff_hz);
  return logged(save_biofeedback(), "smoothing set but not saved: ");
}

core::Status Subject::set_gaps(const core::GapConfig& config) {
  gaps_.configure(config);
  spdlog::info("subject {}: gap filling {} (max {} ms)", name_, config.enabled ? "on" : "off",
               config.max_gap_s * 1e3);
  return logged(save_biofeedback(), "gap filling set but not saved: ");
}

core::Status Subject::restore_biofeedback(const protocol::BiofeedbackState& state) {
  if (auto e = core::targets_error(state.targets); !e.empty()) {
    return core::Status::InvalidArgument(e);
  }
  evaluator_.set(state.targets);
  smoother_.configure(state.smoothing);
  gaps_.configure(state.gaps);
  sync_raw_pipeline();
  announce_targets();
  return core::Status::Ok();
}

// ------------------------------------------------------------------ invariants

core::Status Subject::save_biofeedback() {
  if (!env_.biofeedback_store) return core::Status::Ok();
  protocol::BiofeedbackState st{evaluator_.targets(), smoother_.config(), gaps_.config()};
  if (st.is_default()) return env_.biofeedback_store->remove(name_);
  return env_.biofeedback_store->save(name_, protocol::encode_biofeedback_state(name_, st));
}

void Subject::announce_targets() {
  Message m = targets_message();
  for (auto& e : entries_) {
    if (e.sub->active() && e.sub->req.calibrations) e.sub->send(m);
  }
}

Message Subject::targets_message() const {
  auto m = std::make_shared<std::string>();
  protocol::encode_targets(name_, evaluator_.targets(), *m);
  return m;
}

}  // namespace pigstream::server
