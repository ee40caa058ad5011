// Encoders of the outgoing messages (docs/messages.md). They append to the caller's string
// and allocate nothing else. Numbers use the shortest round-trip form (std::to_chars),
// except the vectors of a kinematics frame: fixed decimals (write_fixed below), because the
// shortest form of ~190 doubles cost ~6.5 µs a frame.
#include "json_text.hpp"
#include "pigstream/protocol/messages.hpp"
#include "pigstream/protocol/targets.hpp"

#include "pigstream/core/nexus.hpp"

#include <charconv>
#include <cmath>
#include <cstring>

namespace pigstream::protocol {

void append_double(double v, std::string& out) {
  if (!std::isfinite(v)) {
    out.append("null");
    return;
  }
  if (v == 0) v = 0.0;  // -0 is written as 0
  char buf[32];
  auto res = std::to_chars(buf, buf + sizeof buf, v);
  out.append(buf, res.ptr);
}

namespace detail {

void append_int(std::int64_t v, std::string& out) {
  char buf[24];
  auto res = std::to_chars(buf, buf + sizeof buf, v);
  out.append(buf, res.ptr);
}

void append_uint(std::uint64_t v, std::string& out) {
  char buf[24];
  auto res = std::to_chars(buf, buf + sizeof buf, v);
  out.append(buf, res.ptr);
}

void append_string(std::string_view s, std::string& out) {
  static constexpr char kHex[] = "0123456789abcdef";
  out.push_back('"');
  for (char ch : s) {
    const auto c = static_cast<unsigned char>(ch);
    switch (c) {
      case '"':
        out.append("\\\"");
        break;
      case '\\':
        out.append("\\\\");
        break;
      case '\n':
        out.append("\\n");
        break;
      case '\r':
        out.append("\\r");
        break;
      case '\t':
        out.append("\\t");
        break;
      default:
        if (c < 0x20) {
          out.append("\\u00");
          out.push_back(kHex[c >> 4]);
          out.push_back(kHex[c & 15]);
        } else {
          out.push_back(ch);
        }
    }
  }
  out.push_back('"');
}

// Formats "[x,y,z]" on the stack and appends it once (this is most of a kinematics frame).
void append_vec3(const core::Vec3& v, std::string& out) {
  char buf[3 * 32 + 4];
  char* p = buf;
  *p++ = '[';
  for (int k = 0; k < 3; ++k) {
    if (k) *p++ = ',';
    if (std::isfinite(v[k])) {
      p = std::to_chars(p, p + 32, v[k]).ptr;
    } else {
      std::memcpy(p, "null", 4);
      p += 4;
    }
  }
  *p++ = ']';
  out.append(buf, p);
}

namespace {

constexpr char kDigitPairs[] =
    "00010203040506070809101112131415161718192021222324252627282930313233343536373839"
    "40414243444546474849505152535455565758596061626364656667686970717273747576777879"
    "8081828384858687888990919293949596979899";

constexpr std::uint32_t pow10_u32(int d) { return d == 0 ? 1 : 10 * pow10_u32(d - 1); }

// Writes exactly N decimal digits of u < 10^N at p, zero-padded (no loop, no division
// instruction: the divisions by constants become multiplications).
template <int N>
void write_digits(std::uint32_t u, char* p) {
  if constexpr (N == 1) {
    *p = static_cast<char>('0' + u);
  } else if constexpr (N == 2) {
    std::memcpy(p, kDigitPairs + 2 * u, 2);
  } else if constexpr (N <= 4) {
    write_digits<N - 2>(u / 100, p);
    write_digits<2>(u % 100, p + N - 2);
  } else {
    write_digits<N - 4>(u / 10000, p);
    write_digits<4>(u % 10000, p + N - 4);
  }
}

// Writes w < 10^9 without leading zeros; returns the end.
char* write_whole(std::uint32_t w, char* p) {
  if (w < 100) {
    if (w < 10) {
      write_digits<1>(w, p);
      return p + 1;
    }
    write_digits<2>(w, p);
    return p + 2;
  }
  if (w < 10000) {
    if (w < 1000) {
      write_digits<3>(w, p);
      return p + 3;
    }
    write_digits<4>(w, p);
    return p + 4;
  }
  p = write_whole(w / 10000, p);
  write_digits<4>(w % 10000, p);
  return p + 4;
}

}  // namespace

template <int Decimals>
char* write_fixed(double v, char* p) {
  static_assert(Decimals >= 1 && Decimals <= 9);
  constexpr std::uint32_t kScale = pow10_u32(Decimals);
  const double scaled = std::fabs(v) * kScale;
  // Beyond the fixed range (exact integers below 10^15, a whole part of at most 9 digits)
  // or not finite: as append_double does.
  constexpr double kLimit = Decimals >= 6 ? 1e15 : 1e9 * kScale;
  if (!(scaled < kLimit)) {
    if (!std::isfinite(v)) {
      std::memcpy(p, "null", 4);
      return p + 4;
    }
    return std::to_chars(p, p + 32, v).ptr;
  }
  // Rounded half away from zero; exact below 2^52 (the addition of 0.5 is exact there).
  const auto u = static_cast<std::uint64_t>(static_cast<std::int64_t>(scaled + 0.5));
  if (u == 0) {  // zero, -0 and anything that rounds to 0 are written "0"
    *p = '0';
    return p + 1;
  }
  if (v < 0) *p++ = '-';
  p = write_whole(static_cast<std::uint32_t>(u / kScale), p);
  const auto fraction = static_cast<std::uint32_t>(u % kScale);
  if (fraction == 0) return p;
  *p++ = '.';
  write_digits<Decimals>(fraction, p);
  p += Decimals;
  while (p[-1] == '0') --p;  // trailing zeros dropped: 12.5, not 12.500000
  return p;
}
template char* write_fixed<kFixedDecimals>(double, char*);
template char* write_fixed<kFixedDecimalsAxis>(double, char*);

template <int Decimals>
char* write_vec3_fixed(const core::Vec3& v, char* p) {
  *p++ = '[';
  p = write_fixed<Decimals>(v[0], p);
  *p++ = ',';
  p = write_fixed<Decimals>(v[1], p);
  *p++ = ',';
  p = write_fixed<Decimals>(v[2], p);
  *p++ = ']';
  return p;
}
template char* write_vec3_fixed<kFixedDecimals>(const core::Vec3&, char*);
template char* write_vec3_fixed<kFixedDecimalsAxis>(const core::Vec3&, char*);

template <int Decimals>
void append_vec3_fixed(const core::Vec3& v, std::string& out) {
  char buf[kVec3FixedMaxChars];
  out.append(buf, write_vec3_fixed<Decimals>(v, buf));
}
template void append_vec3_fixed<kFixedDecimals>(const core::Vec3&, std::string&);
template void append_vec3_fixed<kFixedDecimalsAxis>(const core::Vec3&, std::string&);

void append_head(std::string_view type, std::string_view subject, std::string& out) {
  out.append("{\"v\":1,\"type\":\"");
  out.append(type);
  out.append("\",\"subject\":");
  append_string(subject, out);
}

void append_optional_axis(std::optional<core::Axis> a, std::string& out) {
  if (a) {
    out.push_back('"');
    out.append(core::name(*a));
    out.push_back('"');
  } else {
    out.append("null");
  }
}

void append_head_offset_policy(const core::HeadOffsetPolicy& p, std::string& out) {
  switch (p.mode) {
    case core::HeadOffsetPolicy::Mode::Off:
      out.append("\"off\"");
      break;
    case core::HeadOffsetPolicy::Mode::Auto:
      out.append("\"auto\"");
      break;
    case core::HeadOffsetPolicy::Mode::Given:
      append_double(p.given_rad, out);
      break;
  }
}

void append_measurements(const core::Measurements& m, std::string& out) {
  out.push_back('{');
  for (std::size_t i = 0; i < core::kMeasureCount; ++i) {
    if (i) out.push_back(',');
    out.push_back('"');
    out.append(core::name(static_cast<core::Measure>(i)));
    out.append("\":");
    if (m.mm[i]) {
      append_double(*m.mm[i], out);
    } else {
      out.append("null");
    }
  }
  out.push_back('}');
}

void append_optional_double(const std::optional<double>& v, std::string& out) {
  if (v) {
    append_double(*v, out);
  } else {
    out.append("null");
  }
}

void append_limits(const core::CalibrationLimits& l, std::string& out) {
  out.append("{\"min_frames\":");
  if (l.min_frames) {
    append_int(*l.min_frames, out);
  } else {
    out.append("null");
  }
  out.append(",\"max_head_motion_mm\":");
  append_optional_double(l.max_head_motion_mm, out);
  out.append(",\"max_thorax_motion_mm\":");
  append_optional_double(l.max_thorax_motion_mm, out);
  out.append(",\"max_arm_motion_mm\":");
  append_optional_double(l.max_arm_motion_mm, out);
  out.push_back('}');
}

void append_quality(const core::CalibrationQuality& q, std::string& out) {
  out.append("{\"frames_used\":");
  append_int(q.frames_used, out);
  out.append(",\"markers\":{");
  bool first = true;
  for (std::size_t i = 0; i < core::kMarkerCount; ++i) {
    const auto m = static_cast<core::Marker>(i);
    const auto& mq = q.markers[i];
    // The optional markers (RBAK, pelvis) only when the static had them.
    const bool optional_marker =
        m == core::Marker::RBAK || i >= static_cast<std::size_t>(core::Marker::LASI);
    if (optional_marker && !mq.rms_motion_mm) continue;
    if (!first) out.push_back(',');
    first = false;
    out.push_back('"');
    out.append(core::name(m));
    out.append("\":{\"frames_missing\":");
    append_int(mq.frames_missing, out);
    out.append(",\"rms_motion_mm\":");
    append_optional_double(mq.rms_motion_mm, out);
    out.push_back('}');
  }
  out.append("},\"head_offset_spread_rad\":");
  append_optional_double(q.head_offset_spread_rad, out);
  out.append(",\"warnings\":[");
  for (std::size_t i = 0; i < q.warnings.size(); ++i) {
    if (i) out.push_back(',');
    out.append("{\"code\":\"");
    out.append(core::name(q.warnings[i].code));
    out.append("\",\"message\":");
    append_string(q.warnings[i].message, out);
    out.push_back('}');
  }
  out.append("]}");
}

}  // namespace detail

using namespace detail;

namespace {

// Whether a part of a kinematics frame is written at all.
template <std::size_t N>
bool part_wanted(bool enabled, bool named_only, const std::bitset<N>& only) {
  return enabled && (!named_only || only.any());
}

char* write_text(std::string_view text, char* p) {
  std::memcpy(p, text.data(), text.size());
  return p + text.size();
}

// `,"key":{"NAME":value,...}`. Each entry is formatted on the stack and appended once;
// `value(i, p)` writes entry i's value (at most kMaxValueChars) at p and returns the end.
constexpr std::size_t kMaxValueChars = 4 * kVec3FixedMaxChars + 32;  // a segment pose
template <class E, std::size_t N, class Fn>
void append_part(std::string_view key, const std::bitset<N>& valid, bool named_only,
                 const std::bitset<N>& only, std::string& out, Fn&& value) {
  out.append(",\"");
  out.append(key);
  out.append("\":{");
  bool first = true;
  for (std::size_t i = 0; i < N; ++i) {
    if (named_only && !only.test(i)) continue;
    const std::string_view name = core::name(static_cast<E>(i));
    char buf[kMaxValueChars + 64];
    char* p = buf;
    if (!first) *p++ = ',';
    first = false;
    *p++ = '"';
    p = write_text(name.substr(0, 56), p);  // every name is shorter
    p = write_text("\":", p);
    p = valid.test(i) ? value(i, p) : write_text("null", p);
    out.append(buf, p);
  }
  out.push_back('}');
}

void append_calibration_tail(const core::SubjectConfig& cfg, std::optional<core::Axis> progression,
                             std::string& out) {
  out.append(",\"progression\":");
  append_optional_axis(progression, out);
  out.append(",\"marker_diameter_mm\":");
  append_double(cfg.measurements.marker_diameter(), out);
  out.append(",\"measurements\":");
  append_measurements(cfg.measurements, out);
  out.append(",\"head_offset_policy\":");
  append_head_offset_policy(cfg.head_offset, out);
  out.append(",\"progression_policy\":\"");
  out.append(core::name(cfg.progression));
  // The conventions of every output (the server converts its inputs to them).
  out.append("\",\"units\":{\"length\":\"mm\",\"angle\":\"deg\",\"up_axis\":\"Z\"}");
}

// "nexus_bones":{"HEDO":[x,y,z],"HEDA":..,"HEDL":..,"HEDP":..,"TRXO":..,...}: the bones of
// the segments wanted (every segment but the pelvis, which has no bone).
void append_nexus_bones(const core::Kinematics& k, const PartsFilter& parts, std::string& out) {
  core::nexus::Bones bones;
  core::nexus::bones_from_kinematics(k, bones);
  out.append(",\"nexus_bones\":{");
  bool first = true;
  for (std::size_t i = 0; i < core::kSegmentCount; ++i) {
    const auto s = static_cast<core::Segment>(i);
    if (s == core::Segment::Pelvis || (parts.named_only && !parts.segment_only.test(i))) continue;
    for (std::size_t p = 0; p < core::nexus::kBonePointSuffixes.size(); ++p) {
      if (!first) out.push_back(',');
      first = false;
      out.push_back('"');
      out.append(core::nexus::bone_code(s));
      out.push_back(core::nexus::kBonePointSuffixes[p]);
      out.append("\":");
      if (bones.has(s)) {
        append_vec3_fixed<kFixedDecimals>(bones.at(s).point(p), out);
      } else {
        out.append("null");
      }
    }
  }
  out.push_back('}');
}

}  // namespace

void encode_kinematics(std::string_view subject, const core::Kinematics& k,
                       std::optional<std::int64_t> latency_us, const PartsFilter& parts,
                       std::string& out, const FrameNotes* notes) {
  append_head("kinematics", subject, out);
  out.append(",\"frame\":");
  append_int(k.frame, out);
  out.append(",\"time\":");
  append_optional_double(k.time, out);
  out.append(",\"state\":\"");
  out.append(core::name(k.state));
  out.append("\",\"progression\":");
  append_optional_axis(k.progression, out);
  if (latency_us) {
    out.append(",\"latency_us\":");
    append_int(*latency_us, out);
  }
  if (part_wanted(parts.joints, parts.named_only, parts.joint_only)) {
    append_part<core::Joint>(
        "joints", k.joint_valid, parts.named_only, parts.joint_only, out,
        [&](std::size_t i, char* p) { return write_vec3_fixed<kFixedDecimals>(k.joints[i], p); });
  }
  if (part_wanted(parts.segments, parts.named_only, parts.segment_only)) {
    append_part<core::Segment>("segments", k.segment_valid, parts.named_only, parts.segment_only,
                               out, [&](std::size_t i, char* p) {
                                 const core::SegmentPose& pose = k.segments[i];
                                 const core::Mat3& R = pose.R_lab_segment;
                                 p = write_text("{\"origin\":", p);
                                 p = write_vec3_fixed<kFixedDecimals>(pose.origin, p);
                                 p = write_text(",\"axes\":[", p);
                                 p = write_vec3_fixed<kFixedDecimalsAxis>(R.col(0), p);
                                 *p++ = ',';
                                 p = write_vec3_fixed<kFixedDecimalsAxis>(R.col(1), p);
                                 *p++ = ',';
                                 p = write_vec3_fixed<kFixedDecimalsAxis>(R.col(2), p);
                                 return write_text("]}", p);
                               });
  }
  if (part_wanted(parts.angles, parts.named_only, parts.angle_only)) {
    append_part<core::Angle>("angles", k.angle_valid, parts.named_only, parts.angle_only, out,
                             [&](std::size_t i, char* p) {
                               return write_vec3_fixed<kFixedDecimals>(k.angles_deg[i], p);
                             });
  }
  if (part_wanted(parts.nexus_bones, parts.named_only, parts.segment_only)) {
    append_nexus_bones(k, parts, out);
  }
  if (notes) append_frame_notes(*notes, out);
  out.push_back('}');
}

void encode_calibration(std::string_view subject, const core::Calibration& c,
                        std::optional<core::Axis> progression, std::string& out) {
  append_head("calibration", subject, out);
  out.append(",\"locked\":true,\"head_offset_rad\":");
  append_optional_double(c.head_offset_rad, out);
  out.append(",\"head_offset_applied\":");
  out.append(c.head_offset_applied ? "true" : "false");
  append_calibration_tail(c.config, progression, out);
  out.append(",\"facing\":");
  append_optional_axis(c.facing, out);
  out.append(",\"frames_used\":");
  append_int(c.frames_used, out);
  out.append(",\"quality\":");
  append_quality(c.quality, out);
  out.push_back('}');
}

void encode_no_calibration(std::string_view subject, const core::SubjectConfig& cfg,
                           std::optional<core::Axis> progression, std::string& out) {
  append_head("calibration", subject, out);
  // A given head offset is known (and applied) without a lock; off/auto need one.
  if (cfg.head_offset.mode == core::HeadOffsetPolicy::Mode::Given) {
    out.append(",\"locked\":false,\"head_offset_rad\":");
    append_double(cfg.head_offset.given_rad, out);
    out.append(",\"head_offset_applied\":true");
  } else {
    out.append(",\"locked\":false,\"head_offset_rad\":null,\"head_offset_applied\":false");
  }
  append_calibration_tail(cfg, progression, out);
  out.push_back('}');
}

void encode_limits(const core::CalibrationLimits& limits, std::string& out) {
  append_limits(limits, out);
}

void encode_error(std::string_view message, std::string& out) {
  out.append("{\"v\":1,\"type\":\"error\",\"error\":");
  append_string(message, out);
  out.push_back('}');
}

void encode_dropped(std::uint64_t count, std::uint64_t total, std::string& out) {
  out.append("{\"v\":1,\"type\":\"dropped\",\"count\":");
  append_uint(count, out);
  out.append(",\"total\":");
  append_uint(total, out);
  out.push_back('}');
}

void encode_markers(std::string_view subject, const core::MarkerFrame& frame, std::string& out) {
  append_head("markers", subject, out);
  out.append(",\"frame\":");
  append_int(frame.frame, out);
  if (frame.time) {
    out.append(",\"time\":");
    append_double(*frame.time, out);
  }
  out.append(",\"markers\":{");
  for (std::size_t i = 0; i < core::kMarkerCount; ++i) {
    if (i) out.push_back(',');
    out.push_back('"');
    out.append(core::name(static_cast<core::Marker>(i)));
    out.append("\":");
    if (frame.present.test(i) && frame.p_lab[i].allFinite()) {
      append_vec3(frame.p_lab[i], out);
    } else {
      out.append("null");
    }
  }
  out.append("}}");
}

}  // namespace pigstream::protocol
