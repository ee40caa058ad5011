// Loading takes to replay: C3D, JSON Lines marker recordings, the synthetic subject.
#include "pigstream/clients/take.hpp"

#include "pigstream/clients/cli.hpp"
#include "pigstream/protocol/messages.hpp"

#include <spdlog/spdlog.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <numbers>
#include <sstream>

namespace pigstream::clients {
namespace {

std::string trim(std::string_view s) {
  const auto b = s.find_first_not_of(" \t\r\n");
  if (b == std::string_view::npos) return {};
  const auto e = s.find_last_not_of(" \t\r\n");
  return std::string(s.substr(b, e - b + 1));
}

core::Result<Take> load_c3d(const std::filesystem::path& path, const std::string& bytes,
                            const protocol::LabelMap& map) {
  auto file = protocol::parse_c3d(
      std::span(reinterpret_cast<const std::uint8_t*>(bytes.data()), bytes.size()));
  if (!file) return core::Status::Error(path.string() + ": " + file.status().message());
  Take take;
  take.source = path.string();
  if (!file->subjects.empty()) take.subject = file->subjects.front();
  take.rate_hz = file->rate_hz;
  take.frames = protocol::marker_frames(*file, map);
  take.measurements = protocol::measurements_from_processing(*file, &take.head_offset_rad);
  if (take.frames.empty()) return core::Status::Error(path.string() + ": no frames");
  for (std::size_t i = 0; i < take.frames.size(); ++i) {
    if (!take.frames[i].time)
      take.frames[i].time = static_cast<double>(take.frames[i].frame) / file->rate_hz;
  }
  return take;
}

// Marker lines decode exactly as the server decodes them (protocol::decode_markers: NaN,
// Infinity and 1e999 coordinates are occlusions); other message types are skipped.
core::Result<Take> load_jsonl(const std::filesystem::path& path, const std::string& bytes,
                              const protocol::LabelMap& map, double default_rate_hz) {
  Take take;
  take.source = path.string();
  std::istringstream in(bytes);
  std::string line;
  std::size_t line_no = 0;
  bool all_timed = true;
  protocol::MarkerMessage msg;
  while (std::getline(in, line)) {
    ++line_no;
    if (trim(line).empty()) continue;
    if (auto e = protocol::decode_markers(line, msg, &map); !e.ok()) {
      const nlohmann::json j = nlohmann::json::parse(line, nullptr, false);
      if (j.is_object()) {
        const auto type = j.find("type");
        if (type == j.end() || !type->is_string() || type->get<std::string>() != "markers")
          continue;
      }
      return core::Status::Error(
          path.string() + ":" + std::to_string(line_no) + ": " +
          (j.is_discarded() || j.is_object() ? e.message() : "not a JSON object"));
    }
    if (!msg.frame.time) all_timed = false;
    if (take.subject.empty()) take.subject = msg.subject;
    take.frames.push_back(msg.frame);
  }
  if (take.frames.empty())
    return core::Status::Error(path.string() + ": no marker frames (lines of type \"markers\")");
  if (!all_timed) {
    // Times from frame numbers at the given rate (frame / rate, as a C3D's).
    take.rate_hz = default_rate_hz;
    for (auto& f : take.frames) f.time = static_cast<double>(f.frame) / default_rate_hz;
  } else if (take.frames.size() > 1) {
    const double span = *take.frames.back().time - *take.frames.front().time;
    const auto frames = take.frames.back().frame - take.frames.front().frame;
    if (span > 0 && frames > 0) take.rate_hz = static_cast<double>(frames) / span;
  }
  return take;
}

}  // namespace

core::Result<protocol::LabelMap> load_label_map(const std::filesystem::path& path) {
  auto bytes = read_file(path);
  if (!bytes) return bytes.status();
  protocol::LabelMap map;
  std::istringstream in(*bytes);
  std::string line;
  std::size_t line_no = 0;
  while (std::getline(in, line)) {
    ++line_no;
    if (const auto hash = line.find('#'); hash != std::string::npos) line.resize(hash);
    std::string t = trim(line);
    if (t.empty()) continue;
    std::replace(t.begin(), t.end(), '=', ' ');
    std::istringstream fields(t);
    std::string label, pig, extra;
    fields >> label >> pig;
    if (pig.empty() || (fields >> extra)) {
      return core::Status::Error(path.string() + ":" + std::to_string(line_no) +
                                 ": expected 'LABEL PIGNAME' or 'LABEL=PIGNAME'");
    }
    if (!core::marker_from_name(pig)) {
      return core::Status::Error(path.string() + ":" + std::to_string(line_no) + ": '" + pig +
                                 "' is not a Plug-in Gait marker name");
    }
    map.extra[label] = pig;
  }
  return map;
}

core::Result<Take> load_take(const std::filesystem::path& path, const protocol::LabelMap& map,
                             double default_rate_hz) {
  auto bytes = read_file(path);
  if (!bytes) return bytes.status();
  if (bytes->size() >= 2 && static_cast<unsigned char>((*bytes)[1]) == 0x50) {
    return load_c3d(path, *bytes, map);
  }
  return load_jsonl(path, *bytes, map, default_rate_hz);
}

core::Result<Take> parse_jsonl_take(const std::string& source, const std::string& bytes,
                                    const protocol::LabelMap& map, double default_rate_hz) {
  return load_jsonl(source, bytes, map, default_rate_hz);
}

core::Status clip_take(Take& take, std::optional<std::int64_t> from,
                       std::optional<std::int64_t> to) {
  std::erase_if(take.frames, [&](const core::MarkerFrame& f) {
    return (from && f.frame < *from) || (to && f.frame > *to);
  });
  if (take.frames.empty()) {
    return core::Status::Error(take.source + ": no frames between --from " +
                               (from ? std::to_string(*from) : "start") + " and --to " +
                               (to ? std::to_string(*to) : "end"));
  }
  return {};
}

std::string missing_markers(const Take& take, bool pelvis) {
  std::bitset<core::kMarkerCount> seen;
  for (const auto& f : take.frames) seen |= f.present;
  std::string out;
  const auto first = static_cast<std::size_t>(pelvis ? core::Marker::LASI : core::Marker::LFHD);
  const auto last = static_cast<std::size_t>(pelvis ? core::Marker::RPSI : core::Marker::RFIN);
  for (std::size_t i = first; i <= last; ++i) {
    if (seen.test(i) || static_cast<core::Marker>(i) == core::Marker::RBAK) continue;
    if (!out.empty()) out += ", ";
    out += core::name(static_cast<core::Marker>(i));
  }
  return out;
}

namespace {
Take synthetic_take(const SyntheticSubject& s, bool is_static) {
  Take take;
  take.source = is_static ? "synthetic static" : "synthetic trial";
  take.subject = "synthetic";
  take.rate_hz = s.options().rate_hz;
  take.measurements = s.options().measurements;
  const std::size_t n = is_static ? s.static_frame_count() : s.trial_frame_count();
  take.frames.reserve(n);
  for (std::size_t i = 0; i < n; ++i) {
    take.frames.push_back(s.markers(is_static ? s.static_pose(i) : s.trial_pose(i)));
  }
  return take;
}
}  // namespace

Take synthetic_static_take(const SyntheticSubject& s) { return synthetic_take(s, true); }
Take synthetic_trial_take(const SyntheticSubject& s) { return synthetic_take(s, false); }

core::Measurements first_given(std::span<const MeasurementSource> sources) {
  core::Measurements out;
  for (std::size_t i = 0; i < core::kMeasureCount; ++i) {
    const auto m = static_cast<core::Measure>(i);
    for (const auto& source : sources) {
      if (const auto v = source.measurements.get(m)) {
        out.set(m, *v);
        spdlog::debug("{} = {} from {}", core::name(m), *v, source.name);
        break;
      }
    }
  }
  return out;
}

core::Status apply_measure_arg(std::string_view arg, core::Measurements& m) {
  const auto eq = arg.find('=');
  if (eq == std::string_view::npos || eq == 0) {
    return core::Status::Error("--measure '" + std::string(arg) + "': expected NAME=VALUE");
  }
  const std::string name = trim(arg.substr(0, eq));
  const std::string text = trim(arg.substr(eq + 1));
  double value = 0;
  std::size_t used = 0;
  try {
    value = std::stod(text, &used);
  } catch (const std::exception&) {
    used = 0;
  }
  if (used == 0 || used != text.size() || !std::isfinite(value) || value < 0 || value > 1000) {
    return core::Status::Error("--measure " + name + ": '" + text +
                               "' is not a number of mm from 0 to 1000");
  }
  std::vector<core::Measure> targets;
  if (auto one = core::measure_from_name(name)) {
    targets.push_back(*one);
  } else if (auto left = core::measure_from_name("L" + name)) {
    targets.push_back(*left);
    targets.push_back(*core::measure_from_name("R" + name));
  } else {
    return core::Status::Error(
        "--measure: unknown measurement '" + name +
        "' (LShoulderOffset, RElbowWidth, ShoulderOffset, MarkerDiameter, ...)");
  }
  for (const auto t : targets) m.set(t, value);
  return {};
}

core::Status check_head_offset_arg(std::string_view arg) {
  const auto policy = core::head_offset_policy_from_text(arg);
  if (!policy || (policy->mode == core::HeadOffsetPolicy::Mode::Given &&
                  std::fabs(policy->given_rad) > std::numbers::pi)) {
    return core::Status::Error(
        "--head-offset: expected off, auto or radians from -pi to pi, got '" + std::string(arg) +
        "'");
  }
  return {};
}

}  // namespace pigstream::clients
