#include "pigstream/core/targets.hpp"

#include <cmath>

namespace pigstream::core {

namespace {
constexpr std::string_view kThoraxSuffix = ".thorax";

std::optional<std::uint8_t> component_from(char c) {
  if (c == 'x') return 0;
  if (c == 'y') return 1;
  if (c == 'z') return 2;
  return std::nullopt;
}

}  // namespace

bool valid_name(std::string_view s) {
  if (s.empty() || s.size() > 64) return false;
  for (char c : s) {
    const bool ok = (c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') ||
                    c == '_' || c == '.' || c == '-';
    if (!ok) return false;
  }
  return true;
}

std::optional<TargetOutput> target_output_from_name(std::string_view s) {
  if (s.size() < 3 || s[s.size() - 2] != '.') return std::nullopt;
  const auto component = component_from(s.back());
  if (!component) return std::nullopt;
  std::string_view base = s.substr(0, s.size() - 2);
  if (base.ends_with(kThoraxSuffix)) {
    base.remove_suffix(kThoraxSuffix.size());
    const auto j = joint_from_name(base);
    if (!j) return std::nullopt;
    return TargetOutput{TargetOutput::Kind::JointInThorax, static_cast<std::uint8_t>(*j),
                        *component};
  }
  const auto a = angle_from_name(base);
  if (!a) return std::nullopt;
  return TargetOutput{TargetOutput::Kind::Angle, static_cast<std::uint8_t>(*a), *component};
}

std::string target_output_name(const TargetOutput& o) {
  std::string out(o.kind == TargetOutput::Kind::Angle ? name(static_cast<Angle>(o.index))
                                                      : name(static_cast<Joint>(o.index)));
  if (o.kind == TargetOutput::Kind::JointInThorax) out.append(kThoraxSuffix);
  out.push_back('.');
  out.push_back(static_cast<char>('x' + o.component));
  return out;
}

std::optional<double> target_value(const Kinematics& k, const TargetOutput& o) {
  if (o.kind == TargetOutput::Kind::Angle) {
    const auto a = static_cast<Angle>(o.index);
    if (!k.has(a)) return std::nullopt;
    return k.at(a)[o.component];
  }
  const auto j = static_cast<Joint>(o.index);
  if (!k.has(j) || !k.has(Segment::Thorax)) return std::nullopt;
  const SegmentPose& thorax = k.at(Segment::Thorax);
  const Vec3 p_thorax_joint = thorax.R_lab_segment.transpose() * (k.at(j) - thorax.origin);
  return p_thorax_joint[o.component];
}

std::string target_error(const Target& t) {
  if (!valid_name(t.name)) {
    return "target name '" + t.name.substr(0, 80) + "' is not [A-Za-z0-9_.-]{1,64}";
  }
  if (!std::isfinite(t.low) || !std::isfinite(t.high)) {
    return "target '" + t.name + "': low and high must be finite numbers";
  }
  if (t.low > t.high) return "target '" + t.name + "': low is above high";
  if (t.hold_s && (!std::isfinite(*t.hold_s) || *t.hold_s < 0)) {
    return "target '" + t.name + "': hold_s must be a finite number >= 0";
  }
  return {};
}

std::string targets_error(const std::vector<Target>& targets) {
  if (targets.size() > kMaxTargets) {
    return "at most " + std::to_string(kMaxTargets) + " targets per subject";
  }
  for (std::size_t i = 0; i < targets.size(); ++i) {
    if (auto e = target_error(targets[i]); !e.empty()) return e;
    for (std::size_t j = 0; j < i; ++j) {
      if (targets[j].name == targets[i].name) {
        return "target name '" + targets[i].name + "' is used twice";
      }
    }
  }
  return {};
}

double band_distance(double value, double low, double high) {
  if (value > high) return value - high;
  if (value < low) return value - low;
  return 0;
}

void TargetEvaluator::set(std::vector<Target> targets) {
  std::vector<Track> track(targets.size());
  for (std::size_t i = 0; i < targets.size(); ++i) {
    for (std::size_t j = 0; j < targets_.size(); ++j) {
      if (targets_[j] == targets[i]) track[i] = track_[j];
    }
  }
  targets_ = std::move(targets);
  track_ = std::move(track);
}

void TargetEvaluator::evaluate(const Kinematics& k, double t_s, std::vector<TargetVerdict>& out) {
  if (last_t_ && t_s < *last_t_) {
    for (auto& s : track_) s.in_band_since.reset();
  }
  last_t_ = t_s;
  out.resize(targets_.size());
  for (std::size_t i = 0; i < targets_.size(); ++i) {
    const Target& t = targets_[i];
    Track& s = track_[i];
    TargetVerdict& v = out[i];
    v = TargetVerdict{};
    const std::optional<double> value = target_value(k, t.output);
    if (!value || !std::isfinite(*value)) {
      s.in_band_since.reset();
      v.left = s.left;
      continue;
    }
    v.valid = true;
    v.value = *value;
    v.distance = band_distance(*value, t.low, t.high);
    v.in_band = v.distance == 0;
    if (!v.in_band && s.last_in_band.value_or(false) && s.left < UINT32_MAX) ++s.left;
    s.last_in_band = v.in_band;
    v.left = s.left;
    if (!v.in_band) {
      s.in_band_since.reset();
      continue;
    }
    if (!s.in_band_since) s.in_band_since = t_s;
    v.held_s = t_s - *s.in_band_since;
    v.hold_met = t.hold_s && v.held_s >= *t.hold_s;
  }
}

}  // namespace pigstream::core
