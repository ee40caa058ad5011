// The messages off the per-frame path, decoded with nlohmann_json: subscribe, the
// persisted calibration state and the control API's measurement updates.
#include "pigstream/protocol/messages.hpp"
#include "json_text.hpp"
#include "pigstream/core/gaps.hpp"
#include "pigstream/core/pipeline.hpp"

#include <nlohmann/json.hpp>

#include <cmath>

namespace pigstream::protocol {
namespace {

using core::Status;
using nlohmann::json;

// Parses `bytes` as one JSON object; nullopt (and `error`) when it is not.
std::optional<json> parse_object(std::string_view bytes, core::Status& error) {
  if (bytes.size() > kMaxMessageBytes) {
    error = decode_error(ErrorKind::TooLarge, "message of " + std::to_string(bytes.size()) +
                                                  " bytes is over the limit of " +
                                                  std::to_string(kMaxMessageBytes));
    return std::nullopt;
  }
  json j = json::parse(bytes.begin(), bytes.end(), nullptr, /*allow_exceptions=*/false);
  if (j.is_discarded()) {
    error = decode_error(ErrorKind::BadJson, "not valid JSON");
    return std::nullopt;
  }
  if (!j.is_object()) {
    error = decode_error(ErrorKind::BadJson, "not a JSON object");
    return std::nullopt;
  }
  return j;
}

// "v" absent or 1.
core::Status check_version(const json& j) {
  auto it = j.find("v");
  if (it == j.end()) return {};
  if (it->is_number() && supported_version(it->get<double>())) return {};
  return unsupported_version(it->dump().substr(0, 32));
}

core::Status check_type(const json& j, std::string_view want) {
  auto it = j.find("type");
  if (it == j.end()) {
    return decode_error(ErrorKind::BadType,
                        "missing \"type\" (expected \"" + std::string(want) + "\")");
  }
  if (!it->is_string() || it->get_ref<const std::string&>() != want) {
    return decode_error(ErrorKind::BadType, "unknown message type " + it->dump().substr(0, 40) +
                                                " (expected \"" + std::string(want) + "\")");
  }
  return {};
}

std::optional<std::size_t> output_index(std::string_view name, int& kind) {
  if (auto x = core::joint_from_name(name)) return kind = 0, static_cast<std::size_t>(*x);
  if (auto x = core::segment_from_name(name)) return kind = 1, static_cast<std::size_t>(*x);
  if (auto x = core::angle_from_name(name)) return kind = 2, static_cast<std::size_t>(*x);
  return std::nullopt;
}

std::optional<core::HeadOffsetPolicy> head_policy_from_json(const json& v) {
  if (v.is_string()) return core::head_offset_policy_from_text(v.get_ref<const std::string&>());
  if (v.is_number()) {
    const double rad = v.get<double>();
    if (std::isfinite(rad)) return core::HeadOffsetPolicy{core::HeadOffsetPolicy::Mode::Given, rad};
  }
  return std::nullopt;
}

// A limit value: null (off) or a finite number >= 0 (integer for min_frames).
std::optional<std::string> limits_from_json(const json& v, core::CalibrationLimits& out) {
  core::CalibrationLimits l;
  if (v.is_null()) {
    out = l;
    return std::nullopt;
  }
  if (!v.is_object()) return "must be an object of limits or null";
  for (const auto& [key, value] : v.items()) {
    if (value.is_null()) continue;
    if (key == "min_frames") {
      if (!value.is_number_integer() || value.get<std::int64_t>() < 1) {
        return "\"min_frames\" must be an integer >= 1 or null (got " + value.dump().substr(0, 40) +
               ")";
      }
      l.min_frames = value.get<std::int64_t>();
      continue;
    }
    std::optional<double>* slot = key == "max_head_motion_mm"     ? &l.max_head_motion_mm
                                  : key == "max_thorax_motion_mm" ? &l.max_thorax_motion_mm
                                  : key == "max_arm_motion_mm"    ? &l.max_arm_motion_mm
                                                                  : nullptr;
    if (!slot) {
      return "unknown limit \"" + key.substr(0, 40) +
             "\" (expected min_frames, max_head_motion_mm, max_thorax_motion_mm, "
             "max_arm_motion_mm)";
    }
    if (!value.is_number() || !std::isfinite(value.get<double>()) || value.get<double>() < 0) {
      return "\"" + key + "\" must be a number of mm >= 0 or null (got " +
             value.dump().substr(0, 40) + ")";
    }
    *slot = value.get<double>();
  }
  out = l;
  return std::nullopt;
}

std::optional<std::string> quality_from_json(const json& v, core::CalibrationQuality& out) {
  if (!v.is_object()) return "must be an object";
  core::CalibrationQuality q;
  auto n = v.find("frames_used");
  if (n == v.end() || !n->is_number_integer() || n->get<std::int64_t>() < 0) {
    return "missing or bad \"frames_used\"";
  }
  q.frames_used = n->get<std::int64_t>();
  for (auto& mq : q.markers) mq.frames_missing = q.frames_used;
  auto m = v.find("markers");
  if (m == v.end() || !m->is_object()) return "missing \"markers\" object";
  for (const auto& [key, value] : m->items()) {
    auto marker = core::marker_from_name(key);
    if (!marker) return "unknown marker \"" + key.substr(0, 40) + "\"";
    auto missing = value.is_object() ? value.find("frames_missing") : value.end();
    auto rms = value.is_object() ? value.find("rms_motion_mm") : value.end();
    if (missing == value.end() || !missing->is_number_integer() || rms == value.end() ||
        !(rms->is_null() || rms->is_number())) {
      return "bad marker entry \"" + key + "\"";
    }
    auto& mq = q.markers[static_cast<std::size_t>(*marker)];
    mq.frames_missing = missing->get<std::int64_t>();
    if (rms->is_number()) mq.rms_motion_mm = rms->get<double>();
  }
  auto spread = v.find("head_offset_spread_rad");
  if (spread != v.end() && spread->is_number()) q.head_offset_spread_rad = spread->get<double>();
  auto w = v.find("warnings");
  if (w == v.end() || !w->is_array()) return "missing \"warnings\" array";
  for (const auto& item : *w) {
    auto code = item.is_object() ? item.find("code") : item.end();
    auto message = item.is_object() ? item.find("message") : item.end();
    if (code == item.end() || !code->is_string() || message == item.end() ||
        !message->is_string()) {
      return "bad warning entry";
    }
    auto c = core::calibration_warning_from_name(code->get_ref<const std::string&>());
    if (!c) return "unknown warning code " + code->dump().substr(0, 40);
    q.warnings.push_back(core::CalibrationWarning{*c, message->get<std::string>()});
  }
  out = std::move(q);
  return std::nullopt;
}

// {"head":{"LFHD":[x,y,z],..}|null,"thorax":{..}|null}: both clusters, each null or all
// four of its markers (the value check is core::check_importable's).
void append_cluster_shapes(const core::ClusterShapes& shapes, std::string& out) {
  using namespace detail;
  out.push_back('{');
  for (std::size_t c = 0; c < core::kRigidClusters; ++c) {
    if (c) out.push_back(',');
    append_string(core::kGapClusterNames[c], out);
    out.push_back(':');
    if (!shapes[c]) {
      out.append("null");
      continue;
    }
    out.push_back('{');
    for (std::size_t i = 0; i < core::kRigidClusterSize; ++i) {
      if (i) out.push_back(',');
      append_string(core::name(core::kGapClusters[c][i]), out);
      out.push_back(':');
      append_vec3((*shapes[c])[i], out);
    }
    out.push_back('}');
  }
  out.push_back('}');
}

std::optional<std::string> cluster_shapes_from_json(const json& v, core::ClusterShapes& out) {
  if (!v.is_object() || v.size() != core::kRigidClusters) {
    return "must be an object with \"head\" and \"thorax\"";
  }
  core::ClusterShapes shapes{};
  for (std::size_t c = 0; c < core::kRigidClusters; ++c) {
    const std::string cluster(core::kGapClusterNames[c]);
    auto it = v.find(cluster);
    if (it == v.end()) return "missing \"" + cluster + "\"";
    if (it->is_null()) continue;
    if (!it->is_object() || it->size() != core::kRigidClusterSize) {
      return "\"" + cluster + "\" must be null or an object of its four markers";
    }
    core::ClusterShape shape;
    for (std::size_t i = 0; i < core::kRigidClusterSize; ++i) {
      const std::string marker(core::name(core::kGapClusters[c][i]));
      auto p = it->find(marker);
      if (p == it->end() || !p->is_array() || p->size() != 3) {
        return "\"" + cluster + "\" needs \"" + marker + "\" as [x,y,z]";
      }
      for (int k = 0; k < 3; ++k) {
        if (!(*p)[k].is_number()) return "\"" + marker + "\" has a coordinate that is not a number";
        shape[i][k] = (*p)[k].get<double>();
      }
    }
    shapes[c] = shape;
  }
  out = shapes;
  return std::nullopt;
}

// A policy whose given angle the calibration loader would refuse is refused here first.
std::optional<core::HeadOffsetPolicy> loadable_head_policy(const json& v) {
  auto p = head_policy_from_json(v);
  if (p && p->mode == core::HeadOffsetPolicy::Mode::Given &&
      !core::head_offset_in_range(p->given_rad)) {
    return std::nullopt;
  }
  return p;
}

}  // namespace

core::Status unsupported_version(std::string_view got) {
  std::string m = "unsupported protocol version";
  if (!got.empty()) m.append(" ").append(got);
  return decode_error(ErrorKind::BadVersion,
                      m + " (supported: " + std::to_string(kProtocolVersion) + ")");
}

// ---------------------------------------------------------------- subscribe

core::Status decode_subscribe(std::string_view bytes, SubscribeRequest& out) {
  core::Status error;
  auto parsed = parse_object(bytes, error);
  if (!parsed) return error;
  const json& j = *parsed;
  if (auto e = check_version(j); !e.ok()) return e;
  if (auto e = check_type(j, "subscribe"); !e.ok()) return e;
  SubscribeRequest req;
  auto bad = [](std::string m) { return decode_error(ErrorKind::BadType, std::move(m)); };

  if (auto it = j.find("subjects"); it != j.end() && !it->is_null()) {
    if (!it->is_array()) return bad("\"subjects\" must be an array of subject names");
    for (const auto& s : *it) {
      if (!s.is_string()) return bad("\"subjects\" must be an array of subject names");
      const auto& name = s.get_ref<const std::string&>();
      if (!valid_subject_name(name)) {
        return decode_error(ErrorKind::BadSubject, "subject name \"" + name.substr(0, 80) +
                                                       "\" does not match [A-Za-z0-9_.-]{1,64}");
      }
      req.subjects.push_back(name);
    }
  }
  if (auto it = j.find("parts"); it != j.end() && !it->is_null()) {
    if (!it->is_array()) return bad("\"parts\" must be an array of part names");
    req.parts.joints = req.parts.segments = req.parts.angles = false;
    for (const auto& p : *it) {
      if (!p.is_string()) return bad("\"parts\" must be an array of part names");
      const auto& part = p.get_ref<const std::string&>();
      if (part == "joints") {
        req.parts.joints = true;
      } else if (part == "segments") {
        req.parts.segments = true;
      } else if (part == "angles") {
        req.parts.angles = true;
      } else if (part == "nexus_bones") {
        req.parts.nexus_bones = true;
      } else if (part == "kinematics") {
        req.parts.joints = req.parts.segments = req.parts.angles = true;
      } else if (part == "markers") {
        req.markers = true;
      } else if (part == "calibrations") {
        req.calibrations = true;
      } else {
        return bad("unknown part \"" + part.substr(0, 40) +
                   "\" (expected joints, segments, angles, nexus_bones, kinematics, markers, "
                   "calibrations)");
      }
    }
    req.kinematics =
        req.parts.joints || req.parts.segments || req.parts.angles || req.parts.nexus_bones;
  }
  if (auto it = j.find("outputs"); it != j.end() && !it->is_null()) {
    if (!it->is_array()) return bad("\"outputs\" must be an array of output names");
    for (const auto& o : *it) {
      if (!o.is_string()) return bad("\"outputs\" must be an array of output names");
      const auto& name = o.get_ref<const std::string&>();
      int kind = 0;
      auto idx = output_index(name, kind);
      if (!idx) {
        return bad("unknown output \"" + name.substr(0, 40) +
                   "\" (expected a joint, segment or angle name such as LElbowAngles)");
      }
      if (kind == 0) req.parts.joint_only.set(*idx);
      if (kind == 1) req.parts.segment_only.set(*idx);
      if (kind == 2) req.parts.angle_only.set(*idx);
      req.parts.named_only = true;
    }
  }
  if (auto it = j.find("calibrations"); it != j.end()) {
    if (!it->is_boolean()) return bad("\"calibrations\" must be true or false");
    req.calibrations = it->get<bool>();
  }
  if (auto it = j.find("max_rate_hz"); it != j.end() && !it->is_null()) {
    if (!it->is_number() || !std::isfinite(it->get<double>()) || it->get<double>() < 0) {
      return bad("\"max_rate_hz\" must be a number >= 0 (0: no limit)");
    }
    req.max_rate_hz = it->get<double>();
  }
  if (auto it = j.find("raw"); it != j.end() && !it->is_null()) {
    if (!it->is_boolean()) return bad("\"raw\" must be true or false");
    req.raw = it->get<bool>();
  }
  out = std::move(req);
  return {};
}

void encode_subscribed(const SubscribeRequest& req, std::string& out) {
  using namespace detail;
  out.append("{\"v\":1,\"type\":\"subscribed\",\"subjects\":[");
  for (std::size_t i = 0; i < req.subjects.size(); ++i) {
    if (i) out.push_back(',');
    append_string(req.subjects[i], out);
  }
  out.append("],\"parts\":[");
  bool first = true;
  auto part = [&](bool on, std::string_view name) {
    if (!on) return;
    if (!first) out.push_back(',');
    first = false;
    out.push_back('"');
    out.append(name);
    out.push_back('"');
  };
  part(req.kinematics && req.parts.joints, "joints");
  part(req.kinematics && req.parts.segments, "segments");
  part(req.kinematics && req.parts.angles, "angles");
  part(req.kinematics && req.parts.nexus_bones, "nexus_bones");
  part(req.markers, "markers");
  out.append("],\"outputs\":[");
  first = true;
  if (req.parts.named_only) {
    for (std::size_t i = 0; i < core::kJointCount; ++i) {
      part(req.parts.joint_only.test(i), core::name(static_cast<core::Joint>(i)));
    }
    for (std::size_t i = 0; i < core::kSegmentCount; ++i) {
      part(req.parts.segment_only.test(i), core::name(static_cast<core::Segment>(i)));
    }
    for (std::size_t i = 0; i < core::kAngleCount; ++i) {
      part(req.parts.angle_only.test(i), core::name(static_cast<core::Angle>(i)));
    }
  }
  out.append("],\"calibrations\":");
  out.append(req.calibrations ? "true" : "false");
  out.append(",\"max_rate_hz\":");
  append_double(req.max_rate_hz, out);
  if (req.raw) out.append(",\"raw\":true");
  out.push_back('}');
}

// ---------------------------------------------------------------- calibration state

std::string encode_calibration_state(std::string_view subject, const core::Calibration& c,
                                     const core::InputConvention* input) {
  using namespace detail;
  std::string out;
  append_head("calibration_state", subject, out);
  out.append(",\"measurements\":");
  append_measurements(c.config.measurements, out);
  out.append(",\"head_offset_policy\":");
  append_head_offset_policy(c.config.head_offset, out);
  out.append(",\"progression_policy\":\"");
  out.append(core::name(c.config.progression));
  out.append("\",\"head_offset_rad\":");
  append_optional_double(c.head_offset_rad, out);
  out.append(",\"head_offset_applied\":");
  out.append(c.head_offset_applied ? "true" : "false");
  out.append(",\"facing\":");
  append_optional_axis(c.facing, out);
  out.append(",\"frames_used\":");
  append_int(c.frames_used, out);
  out.append(",\"limits\":");
  append_limits(c.config.limits, out);
  out.append(",\"quality\":");
  append_quality(c.quality, out);
  out.append(",\"cluster_shapes\":");
  append_cluster_shapes(c.cluster_shapes, out);
  if (input) {
    out.append(",\"input\":{\"up_axis\":");
    append_string(input->up == core::UpAxis::Y ? "Y" : "Z", out);
    out.append(",\"units\":");
    append_string(input->units == core::Units::Metres ? "m" : "mm", out);
    out.push_back('}');
  }
  out.push_back('}');
  return out;
}

core::Result<core::Calibration> decode_calibration_state(
    std::string_view bytes, std::string* subject, std::optional<core::InputConvention>* input) {
  core::Status error;
  auto parsed = parse_object(bytes, error);
  if (!parsed) return Status::Corruption("calibration state: " + error.message());
  const json& j = *parsed;
  if (auto e = check_version(j); !e.ok())
    return Status::Corruption("calibration state: " + e.message());
  if (auto e = check_type(j, "calibration_state"); !e.ok()) {
    return Status::Error("calibration state: " + e.message());
  }
  auto fail = [](const std::string& what) {
    return Status::Corruption("calibration state: " + what);
  };
  core::Calibration c;
  auto s = j.find("subject");
  if (s == j.end() || !s->is_string() || !valid_subject_name(s->get_ref<const std::string&>())) {
    return fail("missing or bad \"subject\"");
  }
  auto m = j.find("measurements");
  if (m == j.end() || !m->is_object()) return fail("missing \"measurements\" object");
  for (const auto& [key, value] : m->items()) {
    auto measure = core::measure_from_name(key);
    if (!measure) return fail("unknown measurement \"" + key.substr(0, 40) + "\"");
    if (value.is_null()) continue;
    if (!value.is_number()) return fail("measurement \"" + key + "\" is not a number");
    c.config.measurements.set(*measure, value.get<double>());
  }
  auto h = j.find("head_offset_policy");
  if (h == j.end()) return fail("missing \"head_offset_policy\"");
  auto policy = head_policy_from_json(*h);
  if (!policy) return fail("bad \"head_offset_policy\"");
  c.config.head_offset = *policy;
  auto p = j.find("progression_policy");
  if (p == j.end() || !p->is_string()) return fail("missing \"progression_policy\"");
  auto prog = core::progression_policy_from_name(p->get_ref<const std::string&>());
  if (!prog) return fail("bad \"progression_policy\"");
  c.config.progression = *prog;
  auto r = j.find("head_offset_rad");
  if (r == j.end() || !(r->is_number() || r->is_null()))
    return fail("missing or bad \"head_offset_rad\"");
  if (r->is_number()) c.head_offset_rad = r->get<double>();  // null: could not be computed
  auto a = j.find("head_offset_applied");
  if (a == j.end() || !a->is_boolean()) return fail("missing or bad \"head_offset_applied\"");
  c.head_offset_applied = a->get<bool>();
  auto f = j.find("facing");
  if (f == j.end()) return fail("missing \"facing\"");
  if (!f->is_null()) {
    if (!f->is_string()) return fail("bad \"facing\"");
    c.facing = core::axis_from_name(f->get_ref<const std::string&>());
    if (!c.facing) return fail("bad \"facing\" (expected +X, -X, +Y, -Y or null)");
  }
  auto n = j.find("frames_used");
  if (n == j.end() || !n->is_number_integer()) return fail("missing or bad \"frames_used\"");
  c.frames_used = n->get<std::int64_t>();
  // Absent in state files written before the limits and the quality existed.
  if (auto l = j.find("limits"); l != j.end()) {
    if (auto e = limits_from_json(*l, c.config.limits)) return fail("bad \"limits\": " + *e);
  }
  if (auto q = j.find("quality"); q != j.end()) {
    if (auto e = quality_from_json(*q, c.quality)) return fail("bad \"quality\": " + *e);
  } else {
    c.quality.frames_used = c.frames_used;
  }
  // Absent in state files written before the gap filler's shapes were kept (the filler
  // then uses the last complete frame until the next lock).
  if (auto cs = j.find("cluster_shapes"); cs != j.end()) {
    if (auto e = cluster_shapes_from_json(*cs, c.cluster_shapes)) {
      return fail("bad \"cluster_shapes\": " + *e);
    }
  }
  std::optional<core::InputConvention> conv;
  if (auto in = j.find("input"); in != j.end()) {
    if (!in->is_object()) return fail("bad \"input\"");
    core::InputConvention ic;
    const auto up = in->find("up_axis");
    const auto units = in->find("units");
    if (up == in->end() || units == in->end() || !up->is_string() || !units->is_string()) {
      return fail("bad \"input\" (expected up_axis and units)");
    }
    const std::string& u = up->get_ref<const std::string&>();
    const std::string& n_units = units->get_ref<const std::string&>();
    if ((u != "Z" && u != "Y") || (n_units != "mm" && n_units != "m")) {
      return fail("bad \"input\" (up_axis Z or Y, units mm or m)");
    }
    ic.up = u == "Y" ? core::UpAxis::Y : core::UpAxis::Z;
    ic.units = n_units == "m" ? core::Units::Metres : core::Units::Millimetres;
    conv = ic;
  }
  // Whatever the pipeline would refuse at restart is refused here, with its reason.
  if (Status st = core::check_importable(c); !st.ok()) return fail(st.message());
  if (input) *input = conv;
  if (subject) *subject = s->get<std::string>();
  return c;
}

// ---------------------------------------------------------------- control API

void SubjectUpdate::apply(core::SubjectConfig& cfg) const {
  for (std::size_t i = 0; i < core::kMeasureCount; ++i) {
    if (!measurements[i]) continue;
    if (*measurements[i]) {
      cfg.measurements.set(static_cast<core::Measure>(i), **measurements[i]);
    } else {
      cfg.measurements.clear(static_cast<core::Measure>(i));
    }
  }
  if (limits) cfg.limits = *limits;
  if (head_offset) cfg.head_offset = *head_offset;
  if (progression) cfg.progression = *progression;
}

void SubjectUpdate::apply(core::InputConvention& conv) const {
  if (up_axis) conv.up = *up_axis;
  if (units) conv.units = *units;
}

void encode_subject_update(const SubjectUpdate& u, std::string& out) {
  using namespace detail;
  out.push_back('{');
  bool first = true;
  auto key = [&](std::string_view k) {
    if (!first) out.push_back(',');
    first = false;
    append_string(k, out);
    out.push_back(':');
  };
  for (std::size_t i = 0; i < core::kMeasureCount; ++i) {
    if (!u.measurements[i]) continue;
    key(core::name(static_cast<core::Measure>(i)));
    if (*u.measurements[i]) {
      append_double(**u.measurements[i], out);
    } else {
      out.append("null");  // cleared
    }
  }
  if (u.limits) {
    key("CalibrationLimits");
    encode_limits(*u.limits, out);
  }
  if (u.head_offset) {
    key("HeadOffsetPolicy");
    append_head_offset_policy(*u.head_offset, out);
  }
  if (u.progression) {
    key("ProgressionPolicy");
    append_string(core::name(*u.progression), out);
  }
  if (u.up_axis) {
    key("up_axis");
    append_string(*u.up_axis == core::UpAxis::Y ? "Y" : "Z", out);
  }
  if (u.units) {
    key("units");
    append_string(*u.units == core::Units::Metres ? "m" : "mm", out);
  }
  out.push_back('}');
}

void encode_measurements(const core::Measurements& m, std::string& out) {
  detail::append_measurements(m, out);
}

void encode_head_offset_policy(const core::HeadOffsetPolicy& p, std::string& out) {
  detail::append_head_offset_policy(p, out);
}

core::Result<SubjectUpdate> decode_subject_update(std::string_view body) {
  core::Status error;
  auto parsed = parse_object(body, error);
  if (!parsed) return Status::InvalidArgument(error.message());
  const json& j = *parsed;
  if (auto e = check_version(j); !e.ok()) return Status::InvalidArgument(e.message());
  SubjectUpdate u;
  for (const auto& [key, value] : j.items()) {
    if (key == "v") continue;
    if (auto m = core::measure_from_name(key)) {
      if (value.is_null()) {  // clears it: absent
        u.measurements[static_cast<std::size_t>(*m)] = std::optional<double>();
        continue;
      }
      if (!value.is_number()) {
        return Status::InvalidArgument("\"" + key + "\" must be a number of millimetres (or null)");
      }
      const double mm = value.get<double>();
      if (!std::isfinite(mm) || mm < 0) {
        return Status::InvalidArgument("\"" + key + "\" must be finite and >= 0 (got " +
                                       value.dump() + ")");
      }
      u.measurements[static_cast<std::size_t>(*m)] = mm;
    } else if (key == "HeadOffsetPolicy") {
      auto p = loadable_head_policy(value);
      if (!p) {
        return Status::InvalidArgument(
            "\"HeadOffsetPolicy\" must be \"off\", \"auto\" or a number of radians in [-pi, pi] "
            "(got " +
            value.dump().substr(0, 40) + ")");
      }
      u.head_offset = *p;
    } else if (key == "ProgressionPolicy") {
      std::optional<core::ProgressionPolicy> p;
      if (value.is_string())
        p = core::progression_policy_from_name(value.get_ref<const std::string&>());
      if (!p) {
        return Status::InvalidArgument(
            "\"ProgressionPolicy\" must be one of auto, facing, travel, +X, -X, +Y, -Y (got " +
            value.dump().substr(0, 40) + ")");
      }
      u.progression = *p;
    } else if (key == "CalibrationLimits") {
      core::CalibrationLimits l;
      if (auto e = limits_from_json(value, l))
        return Status::InvalidArgument("\"CalibrationLimits\" " + *e);
      u.limits = l;
    } else if (key == "up_axis") {
      const std::string v = value.is_string() ? value.get<std::string>() : "";
      if (v == "Z" || v == "z") {
        u.up_axis = core::UpAxis::Z;
      } else if (v == "Y" || v == "y") {
        u.up_axis = core::UpAxis::Y;
      } else {
        return Status::InvalidArgument("\"up_axis\" must be \"Z\" or \"Y\" (got " +
                                       value.dump().substr(0, 40) + ")");
      }
    } else if (key == "units") {
      const std::string v = value.is_string() ? value.get<std::string>() : "";
      if (v == "mm") {
        u.units = core::Units::Millimetres;
      } else if (v == "m") {
        u.units = core::Units::Metres;
      } else {
        return Status::InvalidArgument("\"units\" must be \"mm\" or \"m\" (got " +
                                       value.dump().substr(0, 40) + ")");
      }
    } else {
      return Status::InvalidArgument(
          "unknown key \"" + key.substr(0, 60) +
          "\" (expected measurement names such as LShoulderOffset or "
          "LeftShoulderOffset, HeadOffsetPolicy, ProgressionPolicy, CalibrationLimits, up_axis, "
          "units)");
    }
  }
  return u;
}

}  // namespace pigstream::protocol
