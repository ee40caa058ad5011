#include "pigstream/protocol/c3d_results.hpp"

#include "pigstream/core/nexus.hpp"

#include <set>

namespace pigstream::protocol {
namespace {

constexpr const char* kStandardGroups[] = {"ANGLES",  "FORCES",    "MOMENTS",        "POWERS",
                                           "SCALARS", "REACTIONS", "MODELED_MARKERS"};

std::string prefixed(const std::string& subject, std::string_view label) {
  std::string s = subject;
  if (!s.empty()) s.push_back(':');
  s.append(label);
  return s;
}

C3dPoint point_of(const core::Vec3& v, bool valid) {
  return {static_cast<float>(v.x()), static_cast<float>(v.y()), static_cast<float>(v.z()), valid};
}

// Upper-body segments with a bone (all but the pelvis).
constexpr bool has_bone(core::Segment s) { return s != core::Segment::Pelvis; }

}  // namespace

std::vector<std::string> results_output_labels() {
  std::vector<std::string> out;
  for (std::size_t i = 0; i < core::kJointCount; ++i) {
    out.emplace_back(core::name(static_cast<core::Joint>(i)));
  }
  for (std::size_t i = 0; i < core::kSegmentCount; ++i) {
    const auto s = static_cast<core::Segment>(i);
    if (!has_bone(s)) continue;
    for (char c : core::nexus::kBonePointSuffixes) {
      std::string l(core::nexus::bone_code(s));
      l.push_back(c);
      out.push_back(std::move(l));
    }
  }
  for (std::size_t i = 0; i < core::kAngleCount; ++i) {
    out.emplace_back(core::name(static_cast<core::Angle>(i)));
  }
  return out;
}

C3dLayout results_layout(const ResultsC3dSpec& spec) {
  C3dLayout l;
  l.processor = spec.processor;
  l.rate_hz = spec.rate_hz;
  l.first_frame = spec.first_frame;
  l.version = spec.version;
  const std::string prefix = spec.prefix_labels ? spec.subject : std::string();
  for (const auto& m : spec.marker_labels) l.labels.push_back(prefixed(prefix, m));
  C3dPointGroup joints{"MODELED_MARKERS", "MODELED_MARKER", "mm", {}};
  C3dPointGroup angles{"ANGLES", "ANGLE", "deg", {}};
  for (const auto& o : results_output_labels()) {
    l.labels.push_back(prefixed(prefix, o));
    if (core::joint_from_name(o)) joints.labels.push_back(l.labels.back());
    if (core::angle_from_name(o)) angles.labels.push_back(l.labels.back());
  }
  l.groups = {std::move(angles), std::move(joints)};
  for (std::size_t i = 0; i < core::kMeasureCount; ++i) {
    const auto m = static_cast<core::Measure>(i);
    if (spec.measurements.has(m)) {
      l.processing.emplace_back(std::string(core::name(m)), *spec.measurements.get(m));
    }
  }
  if (spec.head_offset_rad) {
    l.processing.emplace_back("HeadOffset", *spec.head_offset_rad);
    l.processing.emplace_back("HeadOffsetApplied", spec.head_offset_applied ? 1.0 : 0.0);
  }
  if (!spec.subject.empty()) l.subjects = {spec.subject};
  return l;
}

void results_points(std::span<const C3dPoint> markers, const core::Kinematics* k,
                    std::vector<C3dPoint>& out) {
  out.assign(markers.begin(), markers.end());
  for (std::size_t i = 0; i < core::kJointCount; ++i) {
    const auto j = static_cast<core::Joint>(i);
    out.push_back(k ? point_of(k->at(j), k->has(j)) : C3dPoint{});
  }
  core::nexus::Bones bones;
  if (k) core::nexus::bones_from_kinematics(*k, bones);
  for (std::size_t i = 0; i < core::kSegmentCount; ++i) {
    const auto s = static_cast<core::Segment>(i);
    if (!has_bone(s)) continue;
    for (std::size_t p = 0; p < 4; ++p) out.push_back(point_of(bones.at(s).point(p), bones.has(s)));
  }
  for (std::size_t i = 0; i < core::kAngleCount; ++i) {
    const auto a = static_cast<core::Angle>(i);
    out.push_back(k ? point_of(k->at(a), k->has(a)) : C3dPoint{});
  }
}

std::vector<std::size_t> c3d_marker_points(const C3dFile& file) {
  std::set<std::string> grouped;
  std::vector<std::string> groups(std::begin(kStandardGroups), std::end(kStandardGroups));
  if (const C3dParameter* tg = file.parameter("POINT", "TYPE_GROUPS")) {
    for (std::size_t i = 0; i < tg->strings.size(); i += 2) groups.push_back(tg->strings[i]);
  }
  for (const auto& g : groups) {
    if (const C3dParameter* p = file.parameter("POINT", g); p && p->type == -1) {
      grouped.insert(p->strings.begin(), p->strings.end());
    }
  }
  const auto outputs = results_output_labels();
  const std::set<std::string> ours(outputs.begin(), outputs.end());
  std::set<std::string> names(file.names.begin(), file.names.end());
  const auto is_bone_point = [&](const std::string& n) {
    if (n.size() < 2) return false;
    const std::string code = n.substr(0, n.size() - 1);
    if (core::nexus::kBonePointSuffixes.find(n.back()) == std::string_view::npos) return false;
    for (char c : core::nexus::kBonePointSuffixes) {
      if (!names.count(code + c)) return false;
    }
    return true;
  };
  std::vector<std::size_t> out;
  for (std::size_t i = 0; i < file.point_count(); ++i) {
    const std::string& n = file.names[i];
    if (grouped.count(file.labels[i]) || grouped.count(n) || ours.count(n) || is_bone_point(n)) {
      continue;
    }
    out.push_back(i);
  }
  return out;
}

}  // namespace pigstream::protocol
