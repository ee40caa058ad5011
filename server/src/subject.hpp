// One subject: its pipeline, its state and the subscriptions attached to it. Owned by the
// Hub's registry (shared_ptr; in-flight handlers keep it alive).
//
// Threads: the commands and queries below run on the subject's strand only (Hub and the
// control routes post them there). Each command keeps the subject's invariants itself:
//  - state() (readable from any thread) mirrors the pipeline's state after every command;
//  - the StateStore holds the current locked calibration (saved after every change of
//    it, removed on reset);
//  - every attached subscriber has been sent the current calibration message (sent on
//    attach and whenever its bytes change, never twice the same in a row).
// Counters are atomics, readable from any thread: one set for /metrics and the API.
#pragma once

#include "asio.hpp"
#include "metrics.hpp"
#include "session.hpp"
#include "state_store.hpp"
#include "subscription.hpp"

#include "pigstream/core/filter.hpp"
#include "pigstream/core/gaps.hpp"
#include "pigstream/core/model.hpp"
#include "pigstream/core/pipeline.hpp"
#include "pigstream/core/status.hpp"
#include "pigstream/core/targets.hpp"
#include "pigstream/protocol/control_api.hpp"
#include "pigstream/protocol/messages.hpp"
#include "pigstream/protocol/targets.hpp"

#include <array>
#include <atomic>
#include <bitset>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

namespace pigstream::server {

// What every subject shares; outlives them.
struct SubjectEnv {
  core::InputConvention default_input;         // --up-axis, --units
  core::CalibrationLimits calibration_limits;  // a new subject's lock limits (--lock-*)
  StateStore& store;
  Metrics& metrics;
  StateStore* biofeedback_store = nullptr;  // targets, smoothing, gaps (nullptr: not kept)
  std::int64_t max_frame_jump = core::Pipeline::kDefaultMaxFrameJump;  // --max-frame-jump
};

class Subject {
 public:
  Subject(std::string name, Strand strand, const SubjectEnv& env);
  Subject(const Subject&) = delete;
  Subject& operator=(const Subject&) = delete;

  const std::string& name() const { return name_; }
  const Strand& strand() const { return strand_; }

  // ---- commands (strand only)
  // One decoded marker frame: runs the pipeline and fans the kinematics (and the raw
  // bytes, when given, to markers subscribers) out to the attached subscriptions.
  void ingest(core::MarkerFrame& frame, Clock::time_point received, const Message& raw);
  // Measurements, policies and input convention; a locked calibration takes the new
  // policies and is saved again. IOError when it could not be saved (the change stays).
  core::Status configure(const protocol::SubjectUpdate& update);
  core::Status start_calibration();
  // FailedPrecondition when not calibrating or when the pipeline refuses (the reason);
  // IOError when locked but not saved.
  core::Status lock(bool force);
  core::Status reset();
  // Start-up: adopts a saved calibration and the input convention saved with it
  // (InvalidArgument when its values are refused).
  core::Status restore(const core::Calibration& calibration,
                       const std::optional<core::InputConvention>& input);
  // Starts fanning out to `sub` and sends it the calibration message (if it wants them).
  void attach(const std::shared_ptr<Subscription>& sub);
  // Stops fanning out to `sub` (replaced or ended).
  void detach(const Subscription* sub);
  // The subject was deleted (Hub::remove): every subscription detached, the saved
  // calibration removed; later frames are ignored.
  core::Status remove();

  // ---- biofeedback commands (strand only; subject_feedback.cpp). Each keeps the subject's
  // biofeedback settings saved (biofeedback_store) and, when the targets change, sends the
  // targets message to every attached subscriber that takes calibrations.
  // InvalidArgument: refused by core::targets_error; IOError: set but not saved.
  core::Status set_targets(std::vector<core::Target> targets);
  core::Status add_target(core::Target target);         // FailedPrecondition when the name is used
  core::Status put_target(core::Target target);         // adds, or replaces the one of that name
  core::Status remove_target(std::string_view target);  // NotFound when there is none
  core::Status set_smoothing(const core::SmoothingConfig& config);
  core::Status set_gaps(const core::GapConfig& config);
  // Start-up: adopts saved settings (InvalidArgument when refused).
  core::Status restore_biofeedback(const protocol::BiofeedbackState& state);
  const std::vector<core::Target>& targets() const { return evaluator_.targets(); }
  const core::SmoothingConfig& smoothing() const { return smoother_.config(); }
  const core::GapConfig& gaps() const { return gaps_.config(); }
  Message targets_message() const;

  // ---- queries (strand only)
  Message calibration_message() const;
  bool locked() const { return pipeline_.calibration().has_value(); }
  // For GET /api/subjects/{name}; `calibration` holds the message the report points at.
  protocol::SubjectReport report(std::string& calibration) const;

  // ---- any thread
  core::State state() const { return static_cast<core::State>(state_.load()); }
  bool removed() const { return removed_.load(std::memory_order_relaxed); }
  // Ingest side: counts before the frame is posted to the strand.
  void count_received(Transport t, Clock::time_point received);
  // Idle for `idle` (no frame received), never configured, calibrated or calibrating,
  // nothing pending: --subject-expiry-s may remove it.
  bool expirable(Clock::time_point now, Clock::duration idle) const;
  void count_invalid() { invalid_.fetch_add(1, std::memory_order_relaxed); }
  void count_posted() { pending_.fetch_add(1, std::memory_order_relaxed); }
  // A markers subscriber is about to be attached: keep raw bytes from now on.
  void expect_markers_subscriber() { markers_subscribers_.fetch_add(1); }
  bool wants_raw_markers() const {
    return markers_subscribers_.load(std::memory_order_relaxed) > 0;
  }
  std::uint64_t frames_in(Transport t) const {
    return frames_in_[static_cast<std::size_t>(t)].load(std::memory_order_relaxed);
  }
  std::int64_t pending() const { return pending_.load(std::memory_order_relaxed); }
  // Occlusions are only filled on the strand (report()).
  protocol::SubjectCounters counters() const;

 private:
  struct Entry {
    std::shared_ptr<Subscription> sub;
    Clock::time_point next_due{};
  };
  const core::InputConvention& input() const { return input_ ? *input_ : env_.default_input; }
  void drop_entry(std::size_t i);
  void mirror_state();
  // Sends the calibration message to every attached subscriber if its bytes changed.
  void announce();
  // Saves the lock (or removes the saved one when there is none).
  core::Status save();
  void fan_out(Clock::time_point received);
  // `slot`'s string, emptied, when this subject is its only owner, else a fresh one put
  // there: a frame whose lines were all written directly allocates nothing.
  std::string& encoded_buffer(std::shared_ptr<std::string>& slot);
  // Biofeedback per frame (subject_feedback.cpp): gap filling (its reference shapes are
  // the calibration's: set at lock, restore and reset), smoothing (keeping the raw frame
  // for the raw pipeline), and after the pipeline the raw pipeline and the targets' verdicts.
  void prepare_frame(core::MarkerFrame& frame, double t_s);
  void finish_frame(const core::FrameOutcome& outcome, double t_s);
  protocol::FrameNotes frame_notes(bool raw) const;
  // The raw pipeline exists iff smoothing is on, with the main one's config and lock.
  void sync_raw_pipeline();
  core::Status save_biofeedback();
  void announce_targets();
  // Logs a failed save and answers it with `prefix` (what did happen).
  core::Status logged(const core::Status& st, std::string_view prefix) const;

  const std::string name_;
  const Strand strand_;
  const SubjectEnv& env_;

  // strand only
  core::Pipeline pipeline_;
  std::optional<core::InputConvention> input_;  // per-subject override of the default
  std::vector<Entry> entries_;
  core::Kinematics k_;
  struct Variant {
    const protocol::PartsFilter* filter;
    bool raw;
    Message message;
  };
  std::vector<Variant> variants_;  // per frame
  std::size_t last_encoded_size_ = 2048;
  // The default-parts encodings ([1]: raw) of the last frame, reused by the next once no
  // session holds them any more (encoded_buffer).
  std::shared_ptr<std::string> encoded_[2];
  std::string announced_;  // the calibration message last sent to subscribers
  // biofeedback (subject_feedback.cpp)
  core::TargetEvaluator evaluator_;
  std::vector<core::TargetVerdict> verdicts_;
  core::MarkerSmoother smoother_;
  core::GapFiller gaps_;
  std::bitset<core::kMarkerCount> filled_;
  std::optional<core::Pipeline> raw_pipeline_;  // smoothing on: the unsmoothed frames
  core::MarkerFrame raw_frame_;
  core::Kinematics raw_k_;

  // any thread
  std::array<std::atomic<std::uint64_t>, kTransportCount> frames_in_{};
  std::atomic<std::uint64_t> frames_processed_{0}, frames_out_{0}, late_{0}, lost_{0}, invalid_{0},
      sequences_{0};
  std::atomic<std::int64_t> pending_{0};  // frames posted to the strand, not yet run
  std::atomic<std::uint8_t> state_{0};    // core::State
  std::atomic<int> markers_subscribers_{0};
  std::atomic<bool> removed_{false};
  std::atomic<bool> configured_{false};     // set by configure, start_calibration, restore
  std::atomic<Clock::rep> last_active_{0};  // last frame received (or creation)
};

}  // namespace pigstream::server
