// Targets codec (nlohmann_json, off the per-frame path) and the per-frame notes encoder
// (hand-written, on it).
#include "pigstream/protocol/targets.hpp"
#include "json_text.hpp"
#include "pigstream/core/gaps.hpp"
#include "pigstream/protocol/messages.hpp"

#include <cstring>

#include <nlohmann/json.hpp>

#include <cmath>

namespace pigstream::protocol {
namespace {

using core::Status;
using nlohmann::json;

std::string where(const std::string& name) {
  return name.empty() ? std::string("target") : "target '" + name.substr(0, 64) + "'";
}

// One target object; `path_name` is the name given by the path, when any.
core::Result<core::Target> target_from_json(const json& j,
                                            std::optional<std::string_view> path_name) {
  if (!j.is_object()) return Status::InvalidArgument("a target must be a JSON object");
  core::Target t;
  if (auto n = j.find("name"); n != j.end()) {
    if (!n->is_string()) return Status::InvalidArgument("target \"name\" must be a string");
    t.name = n->get<std::string>();
    if (path_name && t.name != *path_name) {
      return Status::InvalidArgument("target \"name\" '" + t.name.substr(0, 64) +
                                     "' differs from the path's '" + std::string(*path_name) +
                                     "'");
    }
  } else if (path_name) {
    t.name = std::string(*path_name);
  } else {
    return Status::InvalidArgument("target without \"name\"");
  }
  const std::string at = where(t.name);
  for (const auto& [key, value] : j.items()) {
    if (key == "name") continue;
    if (key == "output") {
      if (!value.is_string()) return Status::InvalidArgument(at + ": \"output\" must be a string");
      const auto out = core::target_output_from_name(value.get_ref<const std::string&>());
      if (!out) {
        return Status::InvalidArgument(
            at + ": unknown output \"" + value.get<std::string>().substr(0, 64) +
            "\" (expected an angle component such as LElbowAngles.x or a joint centre in "
            "the thorax frame such as LWJC.thorax.z)");
      }
      t.output = *out;
    } else if (key == "low" || key == "high") {
      if (!value.is_number()) {
        return Status::InvalidArgument(at + ": \"" + key + "\" must be a finite number");
      }
      (key == "low" ? t.low : t.high) = value.get<double>();
    } else if (key == "hold_s") {
      if (value.is_null()) continue;
      if (!value.is_number()) {
        return Status::InvalidArgument(at + ": \"hold_s\" must be a number >= 0 or null");
      }
      t.hold_s = value.get<double>();
    } else {
      return Status::InvalidArgument(at + ": unknown key \"" + key.substr(0, 40) +
                                     "\" (expected name, output, low, high, hold_s)");
    }
  }
  for (const char* key : {"output", "low", "high"}) {
    if (!j.contains(key)) return Status::InvalidArgument(at + ": missing \"" + key + "\"");
  }
  if (auto e = core::target_error(t); !e.empty()) return Status::InvalidArgument(e);
  return t;
}

std::optional<json> parse(std::string_view bytes, std::string& error) {
  if (bytes.size() > kMaxMessageBytes) {
    error = "body over " + std::to_string(kMaxMessageBytes) + " bytes";
    return std::nullopt;
  }
  json j = json::parse(bytes.begin(), bytes.end(), nullptr, /*allow_exceptions=*/false);
  if (j.is_discarded()) {
    error = "not valid JSON";
    return std::nullopt;
  }
  return j;
}

core::Result<std::vector<core::Target>> targets_from_json(const json& list) {
  if (!list.is_array()) return Status::InvalidArgument("\"targets\" must be an array");
  std::vector<core::Target> out;
  for (const auto& item : list) {
    auto t = target_from_json(item, std::nullopt);
    if (!t.ok()) return t.status();
    out.push_back(std::move(t.value()));
  }
  if (auto e = core::targets_error(out); !e.empty()) return Status::InvalidArgument(e);
  return out;
}

}  // namespace

void encode_targets(std::string_view subject, const std::vector<core::Target>& targets,
                    std::string& out) {
  using namespace detail;
  append_head("targets", subject, out);
  out.append(",\"targets\":[");
  for (std::size_t i = 0; i < targets.size(); ++i) {
    const core::Target& t = targets[i];
    if (i) out.push_back(',');
    out.append("{\"name\":");
    append_string(t.name, out);
    out.append(",\"output\":");
    append_string(core::target_output_name(t.output), out);
    out.append(",\"low\":");
    append_double(t.low, out);
    out.append(",\"high\":");
    append_double(t.high, out);
    out.append(",\"hold_s\":");
    append_optional_double(t.hold_s, out);
    out.push_back('}');
  }
  out.append("]}");
}

core::Result<std::vector<core::Target>> decode_targets_state(std::string_view bytes,
                                                             std::string* subject) {
  std::string error;
  auto j = parse(bytes, error);
  if (!j) return Status::Corruption("targets state: " + error);
  if (!j->is_object() || j->value("type", std::string()) != "targets") {
    return Status::Corruption("targets state: not a targets message");
  }
  auto s = j->find("subject");
  if (s == j->end() || !s->is_string() || !valid_subject_name(s->get_ref<const std::string&>())) {
    return Status::Corruption("targets state: missing or bad \"subject\"");
  }
  auto list = j->find("targets");
  if (list == j->end()) return Status::Corruption("targets state: missing \"targets\"");
  auto targets = targets_from_json(*list);
  if (!targets.ok()) return Status::Corruption("targets state: " + targets.status().message());
  if (subject) *subject = s->get<std::string>();
  return targets;
}

core::Result<std::vector<core::Target>> decode_targets_body(std::string_view body) {
  std::string error;
  auto j = parse(body, error);
  if (!j) return Status::InvalidArgument(error);
  if (j->is_array()) return targets_from_json(*j);
  if (!j->is_object()) return Status::InvalidArgument("expected {\"targets\":[...]}");
  for (const auto& [key, value] : j->items()) {
    if (key != "targets" && key != "v") {
      return Status::InvalidArgument("unknown key \"" + key.substr(0, 40) +
                                     "\" (expected {\"targets\":[...]})");
    }
    if (key == "v" && !(value.is_number() && supported_version(value.get<double>()))) {
      return unsupported_version(value.dump().substr(0, 32));
    }
  }
  auto list = j->find("targets");
  if (list == j->end()) return Status::InvalidArgument("missing \"targets\"");
  return targets_from_json(*list);
}

core::Result<core::Target> decode_target_body(std::string_view body,
                                              std::optional<std::string_view> name) {
  std::string error;
  auto j = parse(body, error);
  if (!j) return Status::InvalidArgument(error);
  return target_from_json(*j, name);
}

void append_frame_notes(const FrameNotes& notes, std::string& out) {
  using namespace detail;
  if (notes.targets && notes.verdicts) {
    out.append(",\"feedback\":{");
    const auto& ts = *notes.targets;
    const auto& vs = *notes.verdicts;
    for (std::size_t i = 0; i < ts.size() && i < vs.size(); ++i) {
      if (i) out.push_back(',');
      append_string(ts[i].name, out);
      const core::TargetVerdict& v = vs[i];
      if (!v.valid) {
        out.append(":{\"in_band\":null,\"distance\":null,\"held_s\":null,\"value\":null");
      } else {
        char buf[4 * 32 + 64];
        char* p = buf;
        auto text = [&p](std::string_view s) {
          std::memcpy(p, s.data(), s.size());
          p += s.size();
        };
        text(v.in_band ? ":{\"in_band\":true,\"distance\":" : ":{\"in_band\":false,\"distance\":");
        p = write_fixed<kFixedDecimals>(v.distance, p);
        text(",\"held_s\":");
        p = write_fixed<kFixedDecimals>(v.held_s, p);
        text(",\"value\":");
        p = write_fixed<kFixedDecimals>(v.value, p);
        out.append(buf, p);
      }
      if (ts[i].hold_s) out.append(v.hold_met ? ",\"hold_met\":true" : ",\"hold_met\":false");
      out.push_back('}');
    }
    out.push_back('}');
  }
  if (notes.smoothed) out.append(*notes.smoothed ? ",\"smoothed\":true" : ",\"smoothed\":false");
  if (notes.filled.any()) {
    out.append(",\"filled\":{\"markers\":[");
    bool first = true;
    for (std::size_t m = 0; m < core::kMarkerCount; ++m) {
      if (!notes.filled.test(m)) continue;
      if (!first) out.push_back(',');
      first = false;
      append_string(core::name(static_cast<core::Marker>(m)), out);
    }
    out.append("],\"outputs\":[");
    first = true;
    core::for_each_output_using(notes.filled, [&](std::string_view output) {
      if (!first) out.push_back(',');
      first = false;
      append_string(output, out);
    });
    out.append("]}");
  }
}

}  // namespace pigstream::protocol
