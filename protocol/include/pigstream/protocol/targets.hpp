// The biofeedback targets on the wire (docs/messages.md, "targets"; docs/protocol.md,
// the targets routes) and the per-frame annotations of a kinematics message (`feedback`,
// `smoothed`, `filled`). Pure functions over bytes; thread-safe (no shared state).
#pragma once

#include "pigstream/core/filter.hpp"
#include "pigstream/core/gaps.hpp"
#include "pigstream/core/status.hpp"
#include "pigstream/core/targets.hpp"
#include "pigstream/core/types.hpp"

#include <bitset>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace pigstream::protocol {

// {"v":1,"type":"targets","subject":"S01","targets":[{"name":..,"output":..,"low":..,
// "high":..,"hold_s":..|null},...]}: the API's answer, the announcement to subscribers
// and the --state-dir file NAME.targets.json.
void encode_targets(std::string_view subject, const std::vector<core::Target>& targets,
                    std::string& out);

// A subject's biofeedback settings as the --state-dir keeps them (NAME.biofeedback.json):
// {"v":1,"type":"biofeedback_state","subject":..,"targets":[..],"smoothing":{"enabled":..,
// "cutoff_hz":..},"gaps":{"enabled":..,"max_gap_ms":..}}. Decoding answers Corruption on
// anything else; "smoothing" and "gaps" may be absent (defaults).
struct BiofeedbackState {
  std::vector<core::Target> targets;
  core::SmoothingConfig smoothing;
  core::GapConfig gaps;
  bool is_default() const {
    return targets.empty() && smoothing == core::SmoothingConfig{} && gaps == core::GapConfig{};
  }
};
std::string encode_biofeedback_state(std::string_view subject, const BiofeedbackState& s);
core::Result<BiofeedbackState> decode_biofeedback_state(std::string_view bytes,
                                                        std::string* subject = nullptr);

// PUT /api/subjects/{name}/smoothing: {"enabled":bool,"cutoff_hz":number in (0, 1000]},
// partial (absent keys keep `current`). PUT .../gaps: {"enabled":bool,"max_gap_ms":number
// in (0, 1000]}. Unknown keys, wrong types, values out of range: InvalidArgument.
core::Result<core::SmoothingConfig> decode_smoothing_body(std::string_view body,
                                                          const core::SmoothingConfig& current);
core::Result<core::GapConfig> decode_gaps_body(std::string_view body,
                                               const core::GapConfig& current);
// {"subject":..,"enabled":..,"cutoff_hz":..,"filter":"critically_damped_2","group_delay_ms":..}
void encode_smoothing(std::string_view subject, const core::SmoothingConfig& c, std::string& out);
// {"subject":..,"enabled":..,"max_gap_ms":..,"clusters":{"head":[..],"thorax":[..]}}
void encode_gaps(std::string_view subject, const core::GapConfig& c, std::string& out);

// PUT /api/subjects/{name}/targets: {"targets":[target,...]} (or a bare array). Each target:
// {"name","output","low","high"} and optional "hold_s" (null or absent: none). Unknown keys,
// unknown outputs, non-finite numbers, low > high, repeated names are InvalidArgument
// naming the target and the field.
core::Result<std::vector<core::Target>> decode_targets_body(std::string_view body);
// POST .../targets and PUT .../targets/{target}: one target object. With `name` given (the
// path's), the body's "name" may be absent and must equal it when present.
core::Result<core::Target> decode_target_body(std::string_view body,
                                              std::optional<std::string_view> name = {});

// What a kinematics frame carries beside the model's outputs. Absent pieces are not
// written, so a frame of a subject without targets, smoothing or gap filling is unchanged.
struct FrameNotes {
  // Both set, same size: "feedback":{"<name>":{"in_band":..,"distance":..,"held_s":..,
  // "value":..[,"hold_met":..]},...} (null values where the output is null).
  const std::vector<core::Target>* targets = nullptr;
  const std::vector<core::TargetVerdict>* verdicts = nullptr;
  // Smoothing is configured on the subject: "smoothed":true|false (false: a raw frame).
  std::optional<bool> smoothed;
  // Markers reconstructed by gap filling this frame: "filled":{"markers":[..],"outputs":[..]}.
  std::bitset<core::kMarkerCount> filled;
  bool any() const { return targets || smoothed || filled.any(); }
};
// Appends the notes as members (",\"feedback\":{...}..."), inside the open frame object.
void append_frame_notes(const FrameNotes& notes, std::string& out);

}  // namespace pigstream::protocol
