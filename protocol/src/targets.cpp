// Targets codec (nlohmann_json, off the per-frame path) and the per-frame notes encoder
// (hand-written, on it).
#include "pigstream/protocol/targets.hpp"
#include "json_text.hpp"
#include "pigstream/core/filter.hpp"
#include "pigstream/core/gaps.hpp"
#include "pigstream/protocol/messages.hpp"

#include <charconv>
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
                                     "' differs from the path's '" + std::string(*path_name) + "'");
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
  try {
    return json::parse(bytes.begin(), bytes.end());
  } catch (const json::exception& e) {
    // "[json.exception.parse_error.101] parse error at ...: number overflow parsing '1e999'"
    std::string why = e.what();
    if (const auto at = why.find("] "); at != std::string::npos) why.erase(0, at + 2);
    error = "not valid JSON: " + why.substr(0, 160);
    return std::nullopt;
  }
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

namespace {

// "targets":[...] : the list both the targets message and the state file carry.
void append_targets(const std::vector<core::Target>& targets, std::string& out) {
  using namespace detail;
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
  out.push_back(']');
}

}  // namespace

void encode_targets(std::string_view subject, const std::vector<core::Target>& targets,
                    std::string& out) {
  detail::append_head("targets", subject, out);
  append_targets(targets, out);
  out.push_back('}');
}

std::string encode_biofeedback_state(std::string_view subject, const BiofeedbackState& st) {
  using namespace detail;
  std::string out;
  append_head("biofeedback_state", subject, out);
  append_targets(st.targets, out);
  out.append(",\"smoothing\":{\"enabled\":");
  out.append(st.smoothing.enabled ? "true" : "false");
  out.append(",\"cutoff_hz\":");
  append_double(st.smoothing.cutoff_hz, out);
  out.append("},\"gaps\":{\"enabled\":");
  out.append(st.gaps.enabled ? "true" : "false");
  out.append(",\"max_gap_ms\":");
  append_double(st.gaps.max_gap_s * 1e3, out);
  out.append("}}");
  return out;
}

core::Result<BiofeedbackState> decode_biofeedback_state(std::string_view bytes,
                                                        std::string* subject) {
  std::string error;
  auto j = parse(bytes, error);
  auto fail = [](const std::string& what) {
    return Status::Corruption("biofeedback state: " + what);
  };
  if (!j) return fail(error);
  if (!j->is_object() || j->value("type", std::string()) != "biofeedback_state") {
    return fail("not a biofeedback_state message");
  }
  if (auto v = j->find("v");
      v != j->end() && !(v->is_number() && supported_version(v->get<double>()))) {
    return fail(unsupported_version(v->dump().substr(0, 32)).message());
  }
  auto s = j->find("subject");
  if (s == j->end() || !s->is_string() || !valid_subject_name(s->get_ref<const std::string&>())) {
    return fail("missing or bad \"subject\"");
  }
  BiofeedbackState st;
  auto list = j->find("targets");
  if (list == j->end()) return fail("missing \"targets\"");
  auto targets = targets_from_json(*list);
  if (!targets.ok()) return fail(targets.status().message());
  st.targets = std::move(targets.value());
  if (auto sm = j->find("smoothing"); sm != j->end()) {
    auto c = decode_smoothing_body(sm->dump(), st.smoothing);
    if (!c.ok()) return fail("smoothing: " + c.status().message());
    st.smoothing = *c;
  }
  if (auto g = j->find("gaps"); g != j->end()) {
    auto c = decode_gaps_body(g->dump(), st.gaps);
    if (!c.ok()) return fail("gaps: " + c.status().message());
    st.gaps = *c;
  }
  if (subject) *subject = s->get<std::string>();
  return st;
}

namespace {
// {"enabled":bool,"<number_key>":number in (0, 1000]} over `enabled` and `number`.
core::Status decode_switch_body(std::string_view body, std::string_view number_key, bool& enabled,
                                double& number) {
  std::string error;
  auto j = parse(body, error);
  if (!j) return Status::InvalidArgument(error);
  if (!j->is_object()) return Status::InvalidArgument("expected a JSON object");
  for (const auto& [key, value] : j->items()) {
    if (key == "v") {
      if (!(value.is_number() && supported_version(value.get<double>()))) {
        return unsupported_version(value.dump().substr(0, 32));
      }
    } else if (key == "enabled") {
      if (!value.is_boolean()) return Status::InvalidArgument("\"enabled\" must be true or false");
      enabled = value.get<bool>();
    } else if (key == number_key) {
      const double v = value.is_number() ? value.get<double>() : std::nan("");
      if (!(std::isfinite(v) && v > 0 && v <= 1000)) {
        return Status::InvalidArgument("\"" + key + "\" must be a number in (0, 1000]");
      }
      number = v;
    } else {
      return Status::InvalidArgument("unknown key \"" + key.substr(0, 40) +
                                     "\" (expected enabled, " + std::string(number_key) + ")");
    }
  }
  return Status::Ok();
}
}  // namespace

core::Result<core::SmoothingConfig> decode_smoothing_body(std::string_view body,
                                                          const core::SmoothingConfig& current) {
  core::SmoothingConfig c = current;
  if (auto st = decode_switch_body(body, "cutoff_hz", c.enabled, c.cutoff_hz); !st.ok()) return st;
  return c;
}

core::Result<core::GapConfig> decode_gaps_body(std::string_view body,
                                               const core::GapConfig& current) {
  core::GapConfig c = current;
  double ms = c.max_gap_s * 1e3;
  if (auto st = decode_switch_body(body, "max_gap_ms", c.enabled, ms); !st.ok()) return st;
  c.max_gap_s = ms / 1e3;
  return c;
}

void encode_smoothing(std::string_view subject, const core::SmoothingConfig& c, std::string& out) {
  using namespace detail;
  out.append("{\"subject\":");
  append_string(subject, out);
  out.append(",\"enabled\":");
  out.append(c.enabled ? "true" : "false");
  out.append(",\"cutoff_hz\":");
  append_double(c.cutoff_hz, out);
  out.append(",\"filter\":\"critically_damped_2\",\"group_delay_ms\":");
  // The continuous delay; at a frame rate r the frames lag it less 1/r (docs/biofeedback.md).
  append_double(std::round(core::critically_damped_delay_s(c.cutoff_hz, 1e300) * 1e5) / 1e2, out);
  out.push_back('}');
}

void encode_gaps(std::string_view subject, const core::GapConfig& c, std::string& out) {
  using namespace detail;
  out.append("{\"subject\":");
  append_string(subject, out);
  out.append(",\"enabled\":");
  out.append(c.enabled ? "true" : "false");
  out.append(",\"max_gap_ms\":");
  append_double(c.max_gap_s * 1e3, out);
  out.append(",\"clusters\":{");
  for (std::size_t i = 0; i < core::GapFiller::kClusters; ++i) {
    if (i) out.push_back(',');
    append_string(core::kGapClusterNames[i], out);
    out.append(":[");
    for (std::size_t m = 0; m < core::GapFiller::kClusterSize; ++m) {
      if (m) out.push_back(',');
      append_string(core::name(core::kGapClusters[i][m]), out);
    }
    out.push_back(']');
  }
  out.append("}}");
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
      out.append(",\"left\":");
      char num[16];
      out.append(num, std::to_chars(num, num + sizeof num, v.left).ptr);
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
