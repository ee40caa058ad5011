// Live recording to C3D (pigstream-record --out-c3d, docs/clients.md): one subject's marker
// and kinematics messages, paired by frame number, written as they come through
// protocol::C3dStreamWriter into a file. Memory is bounded (a window of kPairWindow frames
// waiting for their other half, plus the writer's buffer); checkpoint() (the caller runs it
// about once a second) leaves a valid C3D of every frame written so far, so a recording cut
// short reads back. Frames missing from the stream become invalid frames; a source that
// restarts its frame numbers (a new take) is appended, the C3D's numbering going on from
// where it was. One thread.
#pragma once

#include "pigstream/clients/c3d_file.hpp"
#include "pigstream/core/types.hpp"
#include "pigstream/protocol/c3d_write.hpp"
#include "pigstream/protocol/jsonl.hpp"
#include "pigstream/protocol/messages.hpp"

#include <chrono>
#include <map>
#include <memory>
#include <optional>
#include <string>

namespace pigstream::clients {

class C3dRecorder {
 public:
  static constexpr std::int64_t kPairWindow = 32;        // frames a half-frame waits
  static constexpr std::int64_t kMaxFilledGap = 100000;  // longer jumps are not filled
  using Clock = std::chrono::steady_clock;

  struct Options {
    std::string path;
    std::string subject;            // empty: the first subject seen
    std::optional<double> rate_hz;  // empty: learnt from the stream's frame numbers and times
    std::string version;            // MANUFACTURER:VERSION_LABEL
  };
  struct Counters {
    std::uint64_t frames = 0;         // C3D frames written
    std::uint64_t filled = 0;         // of them, frames the stream never sent (all invalid)
    std::uint64_t late = 0;           // messages for a frame already written (dropped)
    std::uint64_t sequences = 1;      // the source restarted its frame numbers this often + 1
    std::uint64_t other_subject = 0;  // messages of another subject (ignored)
  };

  // Creates (truncates) the file; fails when it cannot be written.
  static core::Result<std::unique_ptr<C3dRecorder>> create(Options options);

  core::Status markers(const protocol::MarkerMessage& m, Clock::time_point now = Clock::now());
  core::Status kinematics(const protocol::KinematicsMessage& k,
                          Clock::time_point now = Clock::now());
  // A calibration message of the subject: its measurements and head offset go to PROCESSING.
  void calibration(const std::string& subject, const core::Measurements& m,
                   std::optional<double> head_offset_rad, bool head_offset_applied);

  core::Status checkpoint();
  // Writes the frames still waiting for their other half (the stream has ended: a lost
  // connection), then checkpoints.
  core::Status flush();
  // Writes the frames still waiting, finishes the file and closes it. Idempotent.
  core::Status finish();

  const Counters& counters() const { return counters_; }
  std::optional<double> rate_hz() const;  // the rate written (given or learnt), if known
  const std::string& subject() const { return subject_; }

 private:
  struct Pending {
    std::optional<core::MarkerFrame> markers;
    std::optional<core::Kinematics> kinematics;
  };
  C3dRecorder(Options o, std::unique_ptr<C3dFileSink> sink)
      : options_(std::move(o)), subject_(options_.subject), sink_(std::move(sink)) {}
  bool adopt(const std::string& subject);
  // A message of `subject` for `frame`: accepted, learnt from, stored by `set`, written.
  template <class Set>
  core::Status take(const std::string& subject, std::int64_t frame, std::optional<double> time,
                    Clock::time_point now, Set&& set);
  void learn_rate(std::int64_t frame, std::optional<double> time, Clock::time_point now);
  core::Status after_insert(std::int64_t frame);
  // Whether a message for `frame` is taken (a new sequence is started when it goes back).
  core::Result<bool> accept(std::int64_t frame);
  core::Status emit(std::int64_t frame, const Pending& p);
  core::Status emit_pending();
  core::Status open_writer(std::int64_t first_frame);
  std::vector<std::pair<std::string, double>> processing() const;

  Options options_;
  std::string subject_;
  std::unique_ptr<C3dFileSink> sink_;
  std::optional<protocol::C3dStreamWriter> writer_;
  std::map<std::int64_t, Pending> pending_;
  std::optional<std::int64_t> next_frame_;  // the source frame the next C3D frame holds
  Counters counters_;
  struct Calibration {
    core::Measurements measurements;
    std::optional<double> head_offset_rad;
    bool head_offset_applied = false;
  };
  Calibration calibration_;                        // the recorded subject's
  std::map<std::string, Calibration> candidates_;  // before a subject is chosen (a few)
  // Rate learning: the first and the latest (frame, time) and (frame, arrival).
  std::optional<std::pair<std::int64_t, double>> first_time_, last_time_;
  std::optional<std::pair<std::int64_t, Clock::time_point>> first_seen_, last_seen_;
  std::optional<double> earlier_rate_hz_;  // learnt over earlier sequences
  std::vector<protocol::C3dPoint> markers_row_, row_;
  bool finished_ = false;
};

}  // namespace pigstream::clients
