// The per-subject stateful pipeline: one marker frame in, one kinematics frame out.
// States: uncalibrated -> (start_calibration) calibrating -> (lock) tracking; reset()
// returns to uncalibrated. Frame-number sequencing (late, lost, new sequences) lives
// here too so that the server and the offline tools share one rule (docs/model.md, "Sequencing").
//
// Thread safety: none; one owner (the server runs each subject on its own strand).
// process() does not allocate: calibration storage is reserved by start_calibration().
#pragma once

#include "pigstream/core/status.hpp"
#include "pigstream/core/types.hpp"

#include <array>
#include <cmath>
#include <cstdint>
#include <memory>
#include <optional>
#include <span>

namespace pigstream::core {

struct PipelineCounters {
  std::uint64_t frames_in = 0;         // frames given to process()
  std::uint64_t frames_processed = 0;  // frames that produced kinematics
  std::uint64_t late = 0;              // dropped: frame number not above the last one
  std::uint64_t lost = 0;              // frame numbers skipped by forward jumps (saturating)
  std::uint64_t sequences = 0;         // sequences started
  std::array<std::uint64_t, kMarkerCount> occlusions{};  // per marker, processed frames
};

// What happened to one frame, beside the kinematics it produced.
struct FrameOutcome {
  bool processed = false;            // false: late, dropped (out is untouched)
  bool new_sequence = false;         // this frame started a sequence
  std::int64_t lost = 0;             // frames skipped before this one
  bool progression_changed = false;  // progression differs from the previous frame's
};

class Pipeline {
 public:
  // Calibration frames kept at most (beyond it, further static frames are ignored).
  static constexpr std::size_t kMaxCalibrationFrames = 120000;
  // Quality warning thresholds (docs/model.md); warnings never refuse a lock.
  static constexpr std::int64_t kFewFramesWarning = 10;          // few_frames below this
  static constexpr double kHeadMotionWarningMm = 10.0;           // head_motion above
  static constexpr double kThoraxMotionWarningMm = 10.0;         // thorax_motion above
  static constexpr double kArmMotionWarningMm = 20.0;            // arm_motion above
  static constexpr double kHeadOffsetSpreadWarningRad = 0.0175;  // head_offset_spread above

  explicit Pipeline(SubjectConfig config = {});
  ~Pipeline();
  Pipeline(Pipeline&&) noexcept;
  Pipeline& operator=(Pipeline&&) noexcept;

  // Measurements and policies. Takes effect from the next frame. A locked calibration
  // stays locked (its own measurements are kept until reset or the next lock).
  void configure(const SubjectConfig& config);
  const SubjectConfig& config() const;

  State state() const;
  // Begins collecting static frames (drops any previous calibration); new sequence.
  void start_calibration();
  // Locks what was collected (any number of frames >= 1, any motion) and reports its
  // quality. Refuses, with the reason, only what cannot be computed (no calibration in
  // progress, no frame, no frame with the four head markers under head offset policy
  // auto, no frame with C7 T10 CLAV STRN for the facing), and, unless `force`, a static
  // that breaks the limits of config().limits. On success the state is tracking, a new
  // sequence starts, and the head offset is the angle of the head frame built from each
  // head marker's mean position over the frames where it is present.
  Result<Calibration> lock(bool force = false);
  // Back to uncalibrated, calibration dropped, new sequence.
  void reset();
  // Adopts a calibration exported earlier (state tracking). Fails on invalid values.
  Status import_calibration(const Calibration& calibration);
  const std::optional<Calibration>& calibration() const;
  // The progression currently used for Head/Thorax angles (nullopt: none yet).
  std::optional<Axis> progression() const;
  // Offline use: the progression decided from a whole trial (progression_from_trial).
  // While set, policy auto uses it for every frame instead of the live rule; other
  // policies ignore it. Kept until changed or reset().
  void set_offline_progression(std::optional<Axis> axis);

  // Runs one frame. `out` is overwritten when the frame is processed. Angles are written
  // continuous within a sequence (continuous_angle_deg).
  FrameOutcome process(const MarkerFrame& in, Kinematics& out);

  const PipelineCounters& counters() const;

  // Sequencing (docs/model.md): a frame number more than `frames` (>= 1) below the last
  // one, or more than `frames` above it, starts a new sequence instead of being late or
  // counting lost frames. Takes effect from the next frame.
  static constexpr std::int64_t kDefaultMaxFrameJump = 1000;
  void set_max_frame_jump(std::int64_t frames);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// A head offset import_calibration() accepts (and so the control API): finite, in [-pi, pi].
inline bool head_offset_in_range(double rad) {
  return std::isfinite(rad) && rad >= -3.14159265358979323846 && rad <= 3.14159265358979323846;
}

// What import_calibration() accepts, the one rule (the state file decoder refuses the rest,
// so that a file it reads is a calibration a restart restores): a head offset in range,
// measurements finite and >= 0, frames_used >= 0, cluster shapes usable (cluster_shapes_error).
Status check_importable(const Calibration& calibration);

// C7 travel (horizontal, mm) beyond which the subject is progressing along the axis of
// travel (offline over the whole trial; live from the first valid C7 of a sequence).
inline constexpr double kProgressionTravelMm = 800.0;

// The axis of travel from C7's first to its last position when it moved more than
// kProgressionTravelMm horizontally; nullopt otherwise.
std::optional<Axis> travel_axis(const Vec3& p_lab_C7_first, const Vec3& p_lab_C7_last);

// Offline progression, as Nexus decides it from a whole trial: C7's first and last valid
// positions; if it moved more than 800 mm, the lab axis of larger displacement with its
// sign; otherwise the thorax facing direction averaged over the middle 10% of frames,
// snapped to the nearest of +X -X +Y -Y. nullopt if neither can be computed.
std::optional<Axis> progression_from_trial(std::span<const MarkerFrame> frames);

// Nexus's facing rule over `n` frames, fed one frame at a time (add(i, facing) for each
// frame i that has a thorax facing, in order): the mean facing over the middle 10% of the n
// frames (at least one), snapped to an axis; when none of those has one, over every frame
// that has one (indices >= n take no part); nullopt for n = 0. Sums in frame order. Used by
// the lock (over the static's frames) and by TrialProgression. Not thread-safe; copyable.
class MiddleFacing {
 public:
  explicit MiddleFacing(std::size_t n);
  void add(std::size_t i, const Vec3& facing);
  std::optional<Axis> result() const;

 private:
  std::size_t n_, first_ = 0, end_ = 0;  // the middle window [first_, end_)
  Vec3 middle_ = Vec3::Zero(), all_ = Vec3::Zero();
  std::size_t middle_used_ = 0;
};

// progression_from_trial fed one frame at a time, in bounded memory, for a trial whose
// frame count is known before its frames (a C3D's header): add() every frame in order,
// then result() is what progression_from_trial gives for the same frames, bit for bit
// (it is how progression_from_trial computes). Frames beyond `frame_count` take part in
// the C7 travel rule only. Not thread-safe; copyable.
class TrialProgression {
 public:
  explicit TrialProgression(std::size_t frame_count);
  void add(const MarkerFrame& frame);
  std::optional<Axis> result() const;

 private:
  std::size_t added_ = 0;
  std::optional<Vec3> c7_first_, c7_last_;
  MiddleFacing facing_;
};

}  // namespace pigstream::core
