// The control API's JSON bodies (nlohmann_json: objects written with sorted keys).
#include "pigstream/protocol/control_api.hpp"
#include "pigstream/protocol/messages.hpp"

#include <nlohmann/json.hpp>

namespace pigstream::protocol {
namespace {

using nlohmann::json;

// Invalid UTF-8 (a decoded subject name in an error) is replaced, never thrown on.
// Numbers in their shortest form (50, not 50.0: shortest_json).
std::string text(const json& j) {
  return shortest_json(j.dump(-1, ' ', false, json::error_handler_t::replace));
}

// The one measurements/policy codec (messages.hpp), as JSON values.
json policy_json(const core::HeadOffsetPolicy& p) {
  std::string text;
  encode_head_offset_policy(p, text);
  return json::parse(text);
}

// Each measurement as given, null when absent (the marker diameter in force is written
// beside it as marker_diameter_mm, as in the calibration message).
json measurements_json(const core::Measurements& m) {
  std::string text;
  encode_measurements(m, text);
  return json::parse(text);
}

json limits_json(const core::CalibrationLimits& l) {
  std::string text;
  encode_limits(l, text);
  return json::parse(text);
}

json input_json(const core::InputConvention& c) {
  return json{{"up_axis", c.up == core::UpAxis::Y ? "Y" : "Z"},
              {"units", c.units == core::Units::Metres ? "m" : "mm"}};
}

}  // namespace

void encode_subject(const SubjectReport& r, std::string& out) {
  const SubjectCounters& c = r.counters;
  json occlusions = json::object();
  for (std::size_t i = 0; i < core::kMarkerCount; ++i) {
    occlusions[std::string(core::name(static_cast<core::Marker>(i)))] = c.occlusions[i];
  }
  json calibration = nullptr;
  if (!r.calibration.empty()) calibration = json::parse(r.calibration);
  out += text(json{
      {"name", r.name},
      {"state", core::name(r.state)},
      {"measurements", measurements_json(r.config.measurements)},
      {"HeadOffsetPolicy", policy_json(r.config.head_offset)},
      {"ProgressionPolicy", core::name(r.config.progression)},
      {"marker_diameter_mm", r.config.measurements.marker_diameter()},
      {"CalibrationLimits", limits_json(r.config.limits)},
      {"progression", r.progression ? json(core::name(*r.progression)) : json(nullptr)},
      {"input", input_json(r.input)},
      {"calibration", calibration},
      {"counters",
       {{"frames_in", c.frames_in},
        {"frames_processed", c.frames_processed},
        {"late", c.late},
        {"lost", c.lost},
        {"sequences", c.sequences},
        {"invalid", c.invalid},
        {"frames_out", c.frames_out},
        {"occlusions", occlusions}}},
  });
}

void encode_subject_list(std::span<const SubjectSummary> subjects, std::string& out) {
  json list = json::array();
  for (const auto& s : subjects) {
    json j{{"name", s.name}, {"state", core::name(s.state)}};
    if (!s.server.empty()) j["server"] = s.server;
    list.push_back(std::move(j));
  }
  out += text(json{{"subjects", list}});
}

void encode_subject_state(std::string_view subject, core::State state, std::string& out) {
  out += text(json{{"subject", subject}, {"state", core::name(state)}});
}

void encode_deleted(std::string_view subject, std::string& out) {
  out += text(json{{"deleted", subject}});
}

void encode_health(std::size_t subjects, std::string& out) {
  out += text(json{{"status", "ok"}, {"subjects", subjects}, {"v", kProtocolVersion}});
}

void encode_api_error(std::string_view message, std::string& out) {
  out += text(json{{"error", message}});
}

core::Result<bool> decode_lock_request(std::string_view body) {
  using core::Status;
  if (body.find_first_not_of(" \t\r\n") == std::string_view::npos) return false;
  const json j = json::parse(body.begin(), body.end(), nullptr, /*allow_exceptions=*/false);
  if (j.is_discarded()) return Status::InvalidArgument("body is not valid JSON");
  if (!j.is_object()) return Status::InvalidArgument("body must be a JSON object");
  bool force = false;
  for (const auto& [key, value] : j.items()) {
    if (key != "force") return Status::InvalidArgument("unknown field '" + key + "'");
    if (!value.is_boolean()) return Status::InvalidArgument("force must be true or false");
    force = value.get<bool>();
  }
  return force;
}

std::string head_offset_policy_text(const core::HeadOffsetPolicy& p) {
  return text(policy_json(p));
}

std::string input_convention_text(const core::InputConvention& c) { return text(input_json(c)); }

}  // namespace pigstream::protocol
