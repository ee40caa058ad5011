// Biofeedback targets: a band [low, high] on one scalar output of a kinematics frame, and
// the evaluator that says per frame whether each output is in its band, how far outside
// it is, and for how long it has been held (docs/biofeedback.md).
//
// Ownership: a TargetEvaluator owns its targets and their hold state. Thread safety: none;
// one owner (the server runs it on the subject's strand). evaluate() does not allocate
// once `out` has held as many verdicts as there are targets.
#pragma once

#include "pigstream/core/status.hpp"
#include "pigstream/core/types.hpp"

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace pigstream::core {

// One scalar output: an angle component (`LElbowAngles.x`, degrees) or a joint centre
// coordinate in the thorax frame (`LWJC.thorax.z`, mm: R_lab_thorax^T (p_lab_joint -
// p_lab_thorax_origin)).
struct TargetOutput {
  enum class Kind : std::uint8_t { Angle, JointInThorax };
  Kind kind = Kind::Angle;
  std::uint8_t index = 0;      // core::Angle or core::Joint
  std::uint8_t component = 0;  // 0 x, 1 y, 2 z
  friend bool operator==(const TargetOutput&, const TargetOutput&) = default;
};
// "LElbowAngles.x", "LWJC.thorax.y"; nullopt for anything else.
std::optional<TargetOutput> target_output_from_name(std::string_view s);
std::string target_output_name(const TargetOutput& o);
// The value of `o` in `k`; nullopt when the output (or, for a joint, the thorax) is null.
std::optional<double> target_value(const Kinematics& k, const TargetOutput& o);

// [A-Za-z0-9_.-]{1,64}: the rule of target names, and of subject names
// (protocol::valid_subject_name).
bool valid_name(std::string_view s);

struct Target {
  std::string name;  // [A-Za-z0-9_.-]{1,64}, unique within a subject
  TargetOutput output;
  double low = 0, high = 0;      // the band, inclusive; finite, low <= high
  std::optional<double> hold_s;  // time to hold the band, s (finite, >= 0)
  friend bool operator==(const Target&, const Target&) = default;
};
inline constexpr std::size_t kMaxTargets = 32;  // per subject
// Why `t` cannot be used (empty: valid): bad name, low > high, non-finite bound or hold.
std::string target_error(const Target& t);
// Why `targets` cannot be used together (empty: valid): one is invalid, a name repeats,
// more than kMaxTargets.
std::string targets_error(const std::vector<Target>& targets);

// One target's verdict for one frame. When the output is null: valid false, in_band
// false, and the hold restarts.
struct TargetVerdict {
  bool valid = false;
  double value = 0;  // the output's value
  bool in_band = false;
  double distance = 0;    // 0 inside the band; value - high above it (> 0), value - low below (< 0)
  double held_s = 0;      // time since the output entered the band (0 outside)
  bool hold_met = false;  // hold_s given and held_s >= hold_s
  // Times the output has left the band since the target was set: frames whose value is out
  // of the band while the last frame with a value was in it (frames without a value skipped).
  // Counted on every frame, so a display that sees fewer frames still sees each leave.
  std::uint32_t left = 0;
};

// Signed distance from `value` to [low, high] (0 inside).
double band_distance(double value, double low, double high);

class TargetEvaluator {
 public:
  // Replaces the targets (validated by the caller: targets_error is empty). A target that
  // is unchanged (same name and definition) keeps its hold; others start afresh.
  void set(std::vector<Target> targets);
  const std::vector<Target>& targets() const { return targets_; }
  bool empty() const { return targets_.empty(); }
  // One verdict per target, in the targets' order. `t_s` is the frame's time in seconds
  // (any origin; a time that goes back restarts every hold).
  void evaluate(const Kinematics& k, double t_s, std::vector<TargetVerdict>& out);

 private:
  std::vector<Target> targets_;
  struct Track {
    std::optional<double> in_band_since;
    std::optional<bool> last_in_band;  // of the last frame with a value
    std::uint32_t left = 0;
  };
  std::vector<Track> track_;  // per target
  std::optional<double> last_t_;
};

}  // namespace pigstream::core
