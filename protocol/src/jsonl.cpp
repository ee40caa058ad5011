// JSON Lines recordings and the kinematics decoder (nlohmann_json: not a per-frame path of
// the server).
#include "pigstream/protocol/jsonl.hpp"

#include <nlohmann/json.hpp>

#include <cmath>

namespace pigstream::protocol {
namespace {

using nlohmann::json;

core::Status bad(ErrorKind k, std::string m) { return decode_error(k, std::move(m)); }

bool vec3_from(const json& v, core::Vec3& out) {
  if (!v.is_array() || v.size() != 3) return false;
  for (int k = 0; k < 3; ++k) {
    if (!v[static_cast<std::size_t>(k)].is_number()) return false;
    out[k] = v[static_cast<std::size_t>(k)].get<double>();
  }
  return true;
}

std::optional<core::State> state_from_name(std::string_view s) {
  for (auto st : {core::State::Uncalibrated, core::State::Calibrating, core::State::Tracking}) {
    if (core::name(st) == s) return st;
  }
  return std::nullopt;
}

// Reads part `key` of a kinematics message: each member a named output or null.
template <std::size_t N, class FromName, class Read>
core::Status read_part(const json& j, const char* key, std::bitset<N>& valid, FromName&& from_name,
                       Read&& read) {
  auto it = j.find(key);
  if (it == j.end() || it->is_null()) return {};
  if (!it->is_object())
    return bad(ErrorKind::BadType, std::string("\"") + key + "\" must be an object");
  for (const auto& [name, value] : it->items()) {
    auto idx = from_name(name);
    if (!idx)
      return bad(ErrorKind::BadType,
                 "unknown " + std::string(key) + " name \"" + name.substr(0, 40) + "\"");
    const auto i = static_cast<std::size_t>(*idx);
    if (value.is_null()) continue;
    if (!read(i, value)) {
      return bad(ErrorKind::BadType, "bad value for " + std::string(key) + " \"" + name + "\"");
    }
    valid.set(i);
  }
  return {};
}

core::Status kinematics_from_json(const json& j, KinematicsMessage& out) {
  auto v = j.find("v");
  if (v != j.end() && !(v->is_number() && supported_version(v->get<double>()))) {
    return unsupported_version();
  }
  auto t = j.find("type");
  if (t == j.end() || !t->is_string() || t->get_ref<const std::string&>() != "kinematics") {
    return bad(ErrorKind::BadType, "not a kinematics message");
  }
  auto s = j.find("subject");
  if (s == j.end() || !s->is_string() || !valid_subject_name(s->get_ref<const std::string&>())) {
    return bad(ErrorKind::BadSubject, "missing or bad \"subject\"");
  }
  auto f = j.find("frame");
  if (f == j.end() || !f->is_number_integer()) {
    return bad(ErrorKind::BadFrame, "missing or bad \"frame\"");
  }
  KinematicsMessage m;
  m.subject = s->get<std::string>();
  core::Kinematics& k = m.kinematics;
  k.frame = f->get<std::int64_t>();
  if (auto it = j.find("time"); it != j.end() && !it->is_null()) {
    if (!it->is_number()) return bad(ErrorKind::BadType, "\"time\" must be a number or null");
    k.time = it->get<double>();
  }
  if (auto it = j.find("state"); it != j.end()) {
    auto st = it->is_string() ? state_from_name(it->get_ref<const std::string&>()) : std::nullopt;
    if (!st) return bad(ErrorKind::BadType, "bad \"state\"");
    k.state = *st;
  }
  if (auto it = j.find("progression"); it != j.end() && !it->is_null()) {
    k.progression =
        it->is_string() ? core::axis_from_name(it->get_ref<const std::string&>()) : std::nullopt;
    if (!k.progression) return bad(ErrorKind::BadType, "bad \"progression\"");
  }
  if (auto it = j.find("latency_us"); it != j.end()) {
    if (!it->is_number_integer()) return bad(ErrorKind::BadType, "bad \"latency_us\"");
    m.latency_us = it->get<std::int64_t>();
  }
  if (auto e =
          read_part(j, "joints", k.joint_valid, core::joint_from_name,
                    [&](std::size_t i, const json& val) { return vec3_from(val, k.joints[i]); });
      !e.ok()) {
    return e;
  }
  if (auto e = read_part(
          j, "angles", k.angle_valid, core::angle_from_name,
          [&](std::size_t i, const json& val) { return vec3_from(val, k.angles_deg[i]); });
      !e.ok()) {
    return e;
  }
  if (auto e =
          read_part(j, "segments", k.segment_valid, core::segment_from_name,
                    [&](std::size_t i, const json& val) {
                      if (!val.is_object()) return false;
                      auto o = val.find("origin");
                      auto a = val.find("axes");
                      if (o == val.end() || a == val.end() || !a->is_array() || a->size() != 3) {
                        return false;
                      }
                      core::SegmentPose& pose = k.segments[i];
                      if (!vec3_from(*o, pose.origin)) return false;
                      for (int c = 0; c < 3; ++c) {
                        core::Vec3 axis;
                        if (!vec3_from((*a)[static_cast<std::size_t>(c)], axis)) return false;
                        pose.R_lab_segment.col(c) = axis;  // rows are the columns of R
                      }
                      return true;
                    });
      !e.ok()) {
    return e;
  }
  out = std::move(m);
  return {};
}

}  // namespace

core::Status decode_kinematics(std::string_view bytes, KinematicsMessage& out) {
  if (bytes.size() > kMaxMessageBytes * 4) {
    return bad(ErrorKind::TooLarge,
               "kinematics message over " + std::to_string(kMaxMessageBytes * 4) + " bytes");
  }
  json j = json::parse(bytes.begin(), bytes.end(), nullptr, false);
  if (j.is_discarded() || !j.is_object()) return bad(ErrorKind::BadJson, "not a JSON object");
  return kinematics_from_json(j, out);
}

core::Result<JsonlRecording> read_jsonl(std::string_view text, const JsonlOptions& options,
                                        std::size_t* truncated_tail) {
  JsonlRecording rec;
  if (truncated_tail) *truncated_tail = 0;
  std::size_t line_no = 0;
  std::size_t pos = 0;
  while (pos < text.size()) {
    ++line_no;
    const std::size_t nl = text.find('\n', pos);
    const bool last = nl == std::string_view::npos;
    std::string_view line = text.substr(pos, last ? std::string_view::npos : nl - pos);
    pos = last ? text.size() : nl + 1;
    if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
    if (line.find_first_not_of(" \t") == std::string_view::npos) {
      ++rec.blank_lines;
      continue;
    }
    auto fail = [&](const std::string& why) {
      return core::Status::Error("line " + std::to_string(line_no) + ": " + why);
    };
    json j = json::parse(line.begin(), line.end(), nullptr, false);
    if (j.is_discarded() || !j.is_object()) {
      if (last && truncated_tail) {
        *truncated_tail = 1;
        break;
      }
      return fail(j.is_discarded() ? "not valid JSON" : "not a JSON object");
    }
    auto t = j.find("type");
    const std::string type = (t != j.end() && t->is_string()) ? t->get<std::string>() : "";
    if (type == "markers" && options.markers) {
      MarkerMessage m;
      if (auto e = decode_markers(line, m); !e.ok()) return fail(e.message());
      rec.markers.push_back(std::move(m));
    } else if (type == "kinematics" && options.kinematics) {
      KinematicsMessage k;
      if (auto e = kinematics_from_json(j, k); !e.ok()) return fail(e.message());
      rec.kinematics.push_back(std::move(k));
    } else if (type == "calibration") {
      rec.calibrations.emplace_back(line);
    } else {
      ++rec.other_lines;
    }
  }
  return rec;
}

}  // namespace pigstream::protocol
