// The JSON messages of docs/messages.md: decoding what comes in,
// encoding what goes out. Pure functions over bytes; size limits enforced here.
// Thread-safe (no shared state). Encoders append to a caller-owned string so that the
// hot path reuses its buffer; numbers are written in the shortest round-trip form.
#pragma once

#include "pigstream/core/model.hpp"
#include "pigstream/core/status.hpp"
#include "pigstream/core/types.hpp"

#include <array>
#include <bitset>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace pigstream::protocol {

inline constexpr int kProtocolVersion = 1;
inline constexpr std::size_t kMaxMessageBytes = 65536;  // one datagram or one line

// Parse error kinds, for pigstream_parse_errors_total{kind}.
enum class ErrorKind : std::uint8_t {
  TooLarge,    // over kMaxMessageBytes
  BadJson,     // not JSON / truncated
  BadVersion,  // "v" not supported
  BadType,     // missing or unknown "type", or a field of the wrong JSON type
  BadSubject,  // subject name not [A-Za-z0-9_.-]{1,64}
  BadFrame,    // frame number missing, not an integer, or out of range
};
std::string_view name(ErrorKind k);  // "too_large" "bad_json" ...

// Decoders answer a core::Status: ok, or InvalidArgument with a one-line message and
// the ErrorKind as its detail (for pigstream_parse_errors_total{kind}).
core::Status decode_error(ErrorKind kind, std::string message);
ErrorKind error_kind(const core::Status& s);

bool valid_subject_name(std::string_view s);

// The one protocol-version rule of every message read: "v" absent, or a number equal to
// kProtocolVersion. The error names what was found when `got` is given.
constexpr bool supported_version(double v) { return v == kProtocolVersion; }
core::Status unsupported_version(std::string_view got = {});

// ---------------------------------------------------------------- in: marker frames

struct MarkerMessage {
  std::string subject;
  core::MarkerFrame frame;
  std::size_t unknown_labels = 0;  // labels that are not PiG markers (ignored)
};

struct LabelMap;  // c3d.hpp

// Decodes {"type":"markers",...}. Labels may carry a "Subject:" prefix. A marker that is
// null, absent or not finite (NaN, Infinity, 1e999) is occluded. Reuses `out`'s storage.
// With `labels` (replays of other labellings), its `extra` names are tried first, on the
// full label and then on the stripped one (labels.hpp).
core::Status decode_markers(std::string_view bytes, MarkerMessage& out,
                            const LabelMap* labels = nullptr);

// Encodes a marker frame message (used by replay and the synthetic subject).
void encode_markers(std::string_view subject, const core::MarkerFrame& frame, std::string& out);

// ---------------------------------------------------------------- out: kinematics

// Which parts of a kinematics frame a subscriber wants.
struct PartsFilter {
  bool joints = true, segments = true, angles = true;
  // The segments as the bone points Nexus writes (core/nexus.hpp): off unless asked for.
  bool nexus_bones = false;
  // When not empty, only these named outputs (joint, segment or angle names).
  std::bitset<core::kJointCount> joint_only;
  std::bitset<core::kSegmentCount> segment_only;
  std::bitset<core::kAngleCount> angle_only;
  bool named_only = false;

  friend bool operator==(const PartsFilter&, const PartsFilter&) = default;
};

// Appends one JSON object, no newline. Its vectors are written with fixed decimals (docs/
// messages.md, "Numbers"): a value read back is within kKinematicsTolerance (mm, degrees)
// or kKinematicsAxisTolerance (unit axis components) of the double encoded, plus the
// double's own rounding (2^-52 of the value).
// `notes` (targets.hpp): the feedback, smoothing and gap-filling members, when any.
struct FrameNotes;
void encode_kinematics(std::string_view subject, const core::Kinematics& k,
                       std::optional<std::int64_t> latency_us, const PartsFilter& parts,
                       std::string& out, const FrameNotes* notes = nullptr);
inline constexpr double kKinematicsTolerance = 0.5e-6;      // 6 decimals
inline constexpr double kKinematicsAxisTolerance = 0.5e-9;  // 9 decimals

// The calibration message; `progression` is the one currently used.
void encode_calibration(std::string_view subject, const core::Calibration& c,
                        std::optional<core::Axis> progression, std::string& out);
// Calibration message for a subject without a lock (head offset null).
void encode_no_calibration(std::string_view subject, const core::SubjectConfig& cfg,
                           std::optional<core::Axis> progression, std::string& out);

// Persisted calibration (the server's --state-dir files): full round trip of the value,
// and of the subject's input convention when given (a file without one leaves `*input`
// unset: the server's default applies).
std::string encode_calibration_state(std::string_view subject, const core::Calibration& c,
                                     const core::InputConvention* input = nullptr);
core::Result<core::Calibration> decode_calibration_state(
    std::string_view bytes, std::string* subject = nullptr,
    std::optional<core::InputConvention>* input = nullptr);

// ---------------------------------------------------------------- subscribers

struct SubscribeRequest {
  std::vector<std::string> subjects;  // empty: all
  bool kinematics = true;             // any of joints/segments/angles/nexus_bones wanted
  bool markers = false;               // raw marker frames as received
  bool calibrations = true;
  PartsFilter parts;
  double max_rate_hz = 0;  // 0: no limit
  // Kinematics from the markers before smoothing (subjects with smoothing on; the same
  // frames as the others otherwise). Echoed in "subscribed" only when true.
  bool raw = false;
};
core::Status decode_subscribe(std::string_view bytes, SubscribeRequest& out);

void encode_subscribed(const SubscribeRequest& req, std::string& out);
void encode_error(std::string_view message, std::string& out);
void encode_dropped(std::uint64_t count, std::uint64_t total, std::string& out);

// ---------------------------------------------------------------- control API

// Body of PUT /api/subjects/{name}/measurements: a partial update. Keys: the measurement
// names in either spelling ("LShoulderOffset" or "LeftShoulderOffset"; mm, >= 0; 0 is a
// value, null clears it), "HeadOffsetPolicy" ("off" | "auto" | radians),
// "ProgressionPolicy" ("auto" | "facing" | "travel" | "+X" ...), "CalibrationLimits"
// ({"min_frames","max_head_motion_mm","max_thorax_motion_mm","max_arm_motion_mm"}, each
// null or absent = off; the object replaces the subject's limits; null turns all off),
// "up_axis" ("Z" | "Y"), "units" ("mm" | "m"), "v" (1). Fields absent from the body leave
// the subject's value unchanged.
struct SubjectUpdate {
  // Outer nullopt: not in the body; inner nullopt: null (clear).
  std::array<std::optional<std::optional<double>>, core::kMeasureCount> measurements;
  std::optional<core::CalibrationLimits> limits;
  std::optional<core::HeadOffsetPolicy> head_offset;
  std::optional<core::ProgressionPolicy> progression;
  std::optional<core::UpAxis> up_axis;
  std::optional<core::Units> units;

  void apply(core::SubjectConfig& cfg) const;     // measurements and policies
  void apply(core::InputConvention& conv) const;  // up_axis and units
};
// The inverse (what the clients send): present measurements, then the policies and the
// input convention that are set.
void encode_subject_update(const SubjectUpdate& u, std::string& out);
// The measurements and the head offset policy as every message writes them (calibration
// messages, the state file, the control API): {"LShoulderOffset":50,...} with each
// value as given, and "off" | "auto" | radians.
void encode_measurements(const core::Measurements& m, std::string& out);
void encode_head_offset_policy(const core::HeadOffsetPolicy& p, std::string& out);
// Errors (one line, for a 400 answer): not a JSON object, unknown key, wrong type,
// negative or non-finite measurement, unknown policy, over kMaxMessageBytes.
core::Result<SubjectUpdate> decode_subject_update(std::string_view body);

// The lock limits as the API and the state file write them: {"min_frames":..,
// "max_head_motion_mm":..,"max_thorax_motion_mm":..,"max_arm_motion_mm":..}, null = off.
void encode_limits(const core::CalibrationLimits& limits, std::string& out);

// Shortest decimal form that reads back as the same double ("50", "0.1"; -0 as "0"); null
// when not finite.
void append_double(double v, std::string& out);

// JSON text written again with every number as append_double writes it (50.0 -> 50,
// -0 -> 0), members in their order; text that is not JSON comes back unchanged. For
// answers built with a JSON library (the control API), not for the per-frame path.
std::string shortest_json(std::string_view json_text);

}  // namespace pigstream::protocol
