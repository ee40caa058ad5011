// A take to replay: marker frames in source order with their source times, loaded from a
// C3D file (through protocol/), a JSON Lines recording of marker frames, or the synthetic
// subject. Label mapping: "Subject:" prefixes are stripped, then a --map file renames
// other labellings (label -> PiG name). Loaders are pure functions returning values.
#pragma once

#include "pigstream/clients/synthetic.hpp"
#include "pigstream/core/status.hpp"
#include "pigstream/core/types.hpp"
#include "pigstream/protocol/c3d.hpp"

#include <filesystem>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

namespace pigstream::clients {

struct Take {
  std::string source;                     // path, or "synthetic"
  std::string subject;                    // the subject named in the file (empty if none)
  double rate_hz = 0;                     // 0 when unknown (JSON Lines without times)
  std::vector<core::MarkerFrame> frames;  // time set on every frame (seconds)
  core::Measurements measurements;        // from the C3D's PROCESSING group (0 is a value)
  std::optional<double> head_offset_rad;  // PROCESSING HeadOffset, if any
};

// Reads a --map file: one "LABEL PIGNAME" or "LABEL=PIGNAME" per line, '#' comments.
// Errors name the line. PiG names are checked (core::marker_from_name).
core::Result<protocol::LabelMap> load_label_map(const std::filesystem::path& path);

// C3D (by content: the magic byte 0x50 at offset 1) or JSON Lines (lines of type
// "markers"; other types are skipped). `default_rate_hz` gives JSON Lines without a
// "time" field their times (frame / rate). Unreadable or empty input is an error.
core::Result<Take> load_take(const std::filesystem::path& path, const protocol::LabelMap& map,
                             double default_rate_hz = 100.0);

// JSON Lines already in memory (e.g. read from NATS); `source` names it in the take and
// in errors.
core::Result<Take> parse_jsonl_take(const std::string& source, const std::string& bytes,
                                    const protocol::LabelMap& map, double default_rate_hz = 100.0);

// Keeps frames with from <= frame <= to (either bound optional). Error if none remain.
core::Status clip_take(Take& take, std::optional<std::int64_t> from,
                       std::optional<std::int64_t> to);

// The upper-body Plug-in Gait markers (LFHD..RFIN; RBAK is unused) present in no frame of
// the take, joined as "LFHD, RFHD"; with `pelvis`, the optional pelvis markers (LASI..RPSI)
// instead. Empty when every one appears somewhere.
std::string missing_markers(const Take& take, bool pelvis = false);

// The synthetic subject's static and trial takes.
Take synthetic_static_take(const SyntheticSubject& s);
Take synthetic_trial_take(const SyntheticSubject& s);

// One source of subject measurements, for first_given().
struct MeasurementSource {
  std::string name;  // "--measure", "--vsk", "the static's PROCESSING", ...
  core::Measurements measurements;
};
// The measurement precedence of every program (docs/clients.md): each measurement from
// the first source that gives it, in the order given; a 0 is a value, so it wins like any
// other. Logs at debug level where each one came from.
core::Measurements first_given(std::span<const MeasurementSource> sources);

// Command-line measurements: "LShoulderOffset=50", "LeftShoulderOffset=50" (VSK
// spelling) or "ShoulderOffset=50" (both sides). Sets them in `m` (0 is a value).
core::Status apply_measure_arg(std::string_view arg, core::Measurements& m);

// --head-offset: off, auto, or radians within [-pi, pi]; the error is one line.
core::Status check_head_offset_arg(std::string_view arg);

}  // namespace pigstream::clients
