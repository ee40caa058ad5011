// The JSON bodies of the server's HTTP control API (docs/protocol.md): what GET, PUT and
// POST under /api, and /health, answer. Pure encoders over plain values (the server fills
// them on the subject's strand); the request bodies are decoded by messages.hpp
// (decode_subject_update). Thread-safe (no shared state).
#pragma once

#include "pigstream/core/model.hpp"
#include "pigstream/core/status.hpp"
#include "pigstream/core/types.hpp"

#include <array>
#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <string_view>

namespace pigstream::protocol {

// One set of per-subject counters: the same values feed /metrics and GET /api/subjects/{name}.
struct SubjectCounters {
  std::uint64_t frames_in = 0;         // marker frames accepted (every transport)
  std::uint64_t frames_processed = 0;  // frames that produced kinematics
  std::uint64_t late = 0, lost = 0, sequences = 0, invalid = 0;
  std::uint64_t frames_out = 0;                                // kinematics frames fanned out
  std::array<std::uint64_t, core::kMarkerCount> occlusions{};  // per marker, processed frames
};

// GET /api/subjects/{name}.
struct SubjectReport {
  std::string_view name;
  core::State state = core::State::Uncalibrated;
  core::SubjectConfig config;
  std::optional<core::Axis> progression;
  core::InputConvention input;
  std::string_view calibration;  // the calibration message; empty: not locked (null)
  SubjectCounters counters;
};
void encode_subject(const SubjectReport& r, std::string& out);

struct SubjectSummary {
  std::string name;
  core::State state = core::State::Uncalibrated;
  std::string server;  // NATS site: the server holding its lease (empty: not written)
};
// GET /api/subjects: {"subjects":[{"name":..,"state":..[,"server":..]},...]}
void encode_subject_list(std::span<const SubjectSummary> subjects, std::string& out);
// POST .../reset and .../calibration/start: {"state":..,"subject":..}
void encode_subject_state(std::string_view subject, core::State state, std::string& out);
// DELETE /api/subjects/{name}: {"deleted":..}
void encode_deleted(std::string_view subject, std::string& out);
// GET /health: {"status":"ok","subjects":N,"v":1}
void encode_health(std::size_t subjects, std::string& out);
// Every failed call: {"error":"<message>"} (escaped).
void encode_api_error(std::string_view message, std::string& out);

// Body of POST .../calibration/lock: empty or {"force": true|false}; the force flag.
// InvalidArgument: not JSON, not an object, an unknown field, force not a boolean.
core::Result<bool> decode_lock_request(std::string_view body);

// For logs and bodies: "off" | "auto" | radians, and {"up_axis":"Z","units":"mm"}.
std::string head_offset_policy_text(const core::HeadOffsetPolicy& p);
std::string input_convention_text(const core::InputConvention& c);

}  // namespace pigstream::protocol
