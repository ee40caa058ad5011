// C3D reader (docs/formats.md): frame numbers, labels and point validity as Nexus writes
// them and as the acceptance checker reads them; corrupt input is rejected, not tolerated.
#include "pigstream/protocol/c3d.hpp"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>
#include <set>
#include <string_view>

namespace pigstream::protocol {
namespace {

using core::Status;

constexpr std::size_t kBlock = 512;

enum class Proc : std::uint8_t { Intel = 84, Dec = 85, Mips = 86 };

// Number decoding for one processor type, bounds-checked by the callers.
struct Codec {
  Proc proc = Proc::Intel;

  std::uint16_t u16(const std::uint8_t* p) const {
    if (proc == Proc::Mips) return static_cast<std::uint16_t>((p[0] << 8) | p[1]);
    return static_cast<std::uint16_t>(p[0] | (p[1] << 8));
  }
  std::int16_t i16(const std::uint8_t* p) const { return static_cast<std::int16_t>(u16(p)); }

  // A float32 widened to double (DEC: VAX F_floating, decoded exactly).
  double f32(const std::uint8_t* p) const {
    if (proc == Proc::Dec) {
      const std::uint32_t w0 = static_cast<std::uint32_t>(p[0] | (p[1] << 8));
      const std::uint32_t w1 = static_cast<std::uint32_t>(p[2] | (p[3] << 8));
      const std::uint32_t bits = (w0 << 16) | w1;
      const int expo = static_cast<int>((bits >> 23) & 0xFF);
      if (expo == 0) return 0.0;
      const double mant = static_cast<double>((bits & 0x7FFFFF) | 0x800000);
      const double v = std::ldexp(mant, expo - 129 - 23);
      return (bits >> 31) ? -v : v;
    }
    std::uint32_t bits = 0;
    if (proc == Proc::Mips) {
      bits = (std::uint32_t{p[0]} << 24) | (std::uint32_t{p[1]} << 16) |
             (std::uint32_t{p[2]} << 8) | std::uint32_t{p[3]};
    } else {
      bits = std::uint32_t{p[0]} | (std::uint32_t{p[1]} << 8) | (std::uint32_t{p[2]} << 16) |
             (std::uint32_t{p[3]} << 24);
    }
    return static_cast<double>(std::bit_cast<float>(bits));
  }
};

std::string trim(std::string_view s) {
  const auto is_space = [](char c) {
    return c == ' ' || c == '\0' || c == '\t' || c == '\r' || c == '\n';
  };
  std::size_t a = 0, b = s.size();
  while (a < b && is_space(s[a])) ++a;
  while (b > a && is_space(s[b - 1])) --b;
  return std::string(s.substr(a, b - a));
}

std::string upper(std::string_view s) {
  std::string out(s);
  for (char& c : out) {
    if (c >= 'a' && c <= 'z') c = static_cast<char>(c - 'a' + 'A');
  }
  return out;
}

// 'Test:LSHO' -> 'LSHO' (after the last colon; labels.hpp's rule 1).
std::string strip_label(std::string_view label) {
  std::string s = trim(label);
  const auto colon = s.rfind(':');
  if (colon != std::string::npos) s = trim(std::string_view(s).substr(colon + 1));
  return s;
}

std::string at_byte(std::size_t pos) { return " at byte " + std::to_string(pos); }

// Parses the parameter section `sec` (starting at the 4-byte section header).
Status parse_parameters(std::span<const std::uint8_t> sec, std::size_t sec_offset,
                        const Codec& codec, C3dFile& file) {
  std::map<int, std::string> group_names;
  struct Pending {
    int gid;
    std::string name;
    C3dParameter param;
  };
  std::vector<Pending> pending;
  const std::size_t n = sec.size();
  std::size_t pos = 4;
  while (pos + 2 <= n) {
    const int nchars_signed = static_cast<std::int8_t>(sec[pos]);
    const int gid = static_cast<std::int8_t>(sec[pos + 1]);
    if (nchars_signed == 0) break;
    const std::size_t nchars = static_cast<std::size_t>(std::abs(nchars_signed));
    const std::size_t p = pos + 2 + nchars;  // the offset word
    if (p + 2 > n) {
      return Status::Error("parameter record" + at_byte(sec_offset + pos) +
                           " runs past the parameter section");
    }
    const std::string name =
        upper(trim(std::string_view(reinterpret_cast<const char*>(&sec[pos + 2]), nchars)));
    const std::size_t offset = codec.u16(&sec[p]);
    std::size_t q = p + 2;
    if (gid < 0) {
      if (q + 1 > n) {
        return Status::Error("group record '" + name + "'" + at_byte(sec_offset + pos) +
                             " runs past the parameter section");
      }
      group_names[-gid] = name;
    } else if (gid > 0) {
      if (q + 2 > n) {
        return Status::Error("parameter '" + name + "'" + at_byte(sec_offset + pos) +
                             " runs past the parameter section");
      }
      C3dParameter prm;
      prm.type = static_cast<std::int8_t>(sec[q]);
      if (prm.type != -1 && prm.type != 1 && prm.type != 2 && prm.type != 4) {
        return Status::Error("parameter '" + name + "'" + at_byte(sec_offset + pos) +
                             " has bad type " + std::to_string(prm.type) +
                             " (expected -1, 1, 2 or 4)");
      }
      const std::size_t ndim = sec[q + 1];
      if (ndim > 7 || q + 2 + ndim > n) {
        return Status::Error("parameter '" + name + "'" + at_byte(sec_offset + pos) +
                             " has a bad dimension list (" + std::to_string(ndim) + " dims)");
      }
      prm.dims.assign(sec.begin() + static_cast<std::ptrdiff_t>(q + 2),
                      sec.begin() + static_cast<std::ptrdiff_t>(q + 2 + ndim));
      std::uint64_t count = 1;
      for (auto d : prm.dims) count *= d;  // <= 255^7 fits in 64 bits
      const std::uint64_t width = static_cast<std::uint64_t>(std::abs(prm.type));
      const std::uint64_t size = count * width;
      const std::size_t q2 = q + 2 + ndim;
      if (size > n - q2) {
        return Status::Error("parameter '" + name + "'" + at_byte(sec_offset + pos) + " holds " +
                             std::to_string(size) + " bytes, past the parameter section");
      }
      const std::uint8_t* data = &sec[q2];
      if (prm.type == -1) {
        const std::string_view text(reinterpret_cast<const char*>(data), size);
        if (ndim <= 1) {
          prm.strings.push_back(trim(text));
        } else if (prm.dims[0] > 0) {
          const std::size_t w = prm.dims[0];
          for (std::size_t i = 0; i + w <= text.size(); i += w) {
            prm.strings.push_back(trim(text.substr(i, w)));
          }
        }
      } else {
        prm.numbers.reserve(count);
        for (std::uint64_t i = 0; i < count; ++i) {
          const std::uint8_t* v = data + i * width;
          if (prm.type == 1) prm.numbers.push_back(static_cast<double>(v[0]));
          if (prm.type == 2) prm.numbers.push_back(static_cast<double>(codec.i16(v)));
          if (prm.type == 4) prm.numbers.push_back(codec.f32(v));
        }
      }
      pending.push_back({gid, name, std::move(prm)});
    }
    if (offset == 0) break;
    pos = p + offset;
    if (pos > n) {
      return Status::Error("parameter record '" + name + "'" + at_byte(sec_offset + p) +
                           " points past the parameter section");
    }
  }
  for (const auto& [gid, gname] : group_names) file.parameters[gname];
  for (auto& item : pending) {
    auto it = group_names.find(item.gid);
    const std::string gname =
        it != group_names.end() ? it->second : "GROUP" + std::to_string(item.gid);
    file.parameters[gname][item.name] = std::move(item.param);
  }
  return Status::Ok();
}

std::optional<double> scalar(const C3dFile& f, std::string_view group, std::string_view name) {
  const C3dParameter* p = f.parameter(group, name);
  if (!p || p->numbers.empty()) return std::nullopt;
  return p->numbers.front();
}

}  // namespace

std::optional<std::size_t> C3dFile::point_index(std::string_view name) const {
  for (std::size_t i = 0; i < names.size(); ++i) {
    if (names[i] == name) return i;
  }
  const std::string want = upper(name);
  for (std::size_t i = 0; i < names.size(); ++i) {
    if (upper(names[i]) == want) return i;
  }
  return std::nullopt;
}

const C3dParameter* C3dFile::parameter(std::string_view group, std::string_view name) const {
  auto g = parameters.find(upper(group));
  if (g == parameters.end()) return nullptr;
  auto p = g->second.find(upper(name));
  return p == g->second.end() ? nullptr : &p->second;
}

core::Result<C3dFile> parse_c3d_head(std::span<const std::uint8_t> bytes, std::uint64_t file_size) {
  if (bytes.size() > file_size) bytes = bytes.first(static_cast<std::size_t>(file_size));
  if (file_size > kMaxC3dBytes) {
    return Status::Error("C3D file too large (" + std::to_string(file_size) + " bytes, limit " +
                         std::to_string(kMaxC3dBytes) + ")");
  }
  const std::size_t size = static_cast<std::size_t>(file_size);
  // Every byte read below lies within the first kC3dHeadBytes (header block at most 255
  // blocks before a parameter section of at most 255 blocks), or within the file.
  if (bytes.size() < std::min<std::size_t>(size, kC3dHeadBytes)) {
    return Status::Error("C3D head: " + std::to_string(bytes.size()) + " bytes given, " +
                         std::to_string(std::min<std::size_t>(size, kC3dHeadBytes)) + " needed");
  }
  if (size < 2 * kBlock) {
    return Status::Error("file too short for a C3D file (" + std::to_string(size) + " bytes)");
  }
  const std::size_t pblock = bytes[0];
  if (pblock < 2) return Status::Error("bad parameter block number " + std::to_string(pblock));
  const std::size_t pstart = (pblock - 1) * kBlock;
  if (pstart + 4 > size) return Status::Error("parameter section beyond end of file");
  if (bytes[1] != 0x50 && bytes[pstart + 1] != 0x50) {
    return Status::Error("not a C3D file (no 0x50 key)");
  }
  const std::size_t nblocks = std::max<std::size_t>(bytes[pstart + 2], 1);
  const int proc = bytes[pstart + 3];
  if (proc != 84 && proc != 85 && proc != 86) {
    return Status::Error("unsupported processor type " + std::to_string(proc) +
                         " (expected 84 Intel, 85 DEC or 86 MIPS)");
  }
  if (pstart + nblocks * kBlock > size) {
    return Status::Error("parameter section (" + std::to_string(nblocks) +
                         " blocks) runs past the end of the file");
  }
  Codec codec{static_cast<Proc>(proc)};
  C3dFile file;
  if (Status st = parse_parameters(bytes.subspan(pstart, nblocks * kBlock), pstart, codec, file);
      !st.ok()) {
    return st;
  }

  const std::uint8_t* hdr = bytes.data();
  const std::size_t npoints = codec.u16(hdr + 2);
  const std::size_t analog_words = codec.u16(hdr + 4);
  const std::int64_t h_first = codec.u16(hdr + 6);
  const std::int64_t h_last = codec.u16(hdr + 8);
  const double h_scale = codec.f32(hdr + 12);
  std::size_t dstart = codec.u16(hdr + 16);
  const double h_rate = codec.f32(hdr + 20);

  const double scale = scalar(file, "POINT", "SCALE").value_or(h_scale);
  file.rate_hz = scalar(file, "POINT", "RATE").value_or(h_rate);
  if (!std::isfinite(scale) || !std::isfinite(file.rate_hz) || file.rate_hz < 0) {
    return Status::Error("bad POINT:SCALE or POINT:RATE");
  }
  if (dstart == 0) {
    const double ds = scalar(file, "POINT", "DATA_START").value_or(0);
    dstart = (ds >= 0 && ds <= 65535) ? static_cast<std::size_t>(ds) : 0;
  }
  if (dstart < 2) return Status::Error("bad data start block " + std::to_string(dstart));

  std::int64_t first = h_first, last = h_last;
  const C3dParameter* ts = file.parameter("TRIAL", "ACTUAL_START_FIELD");
  const C3dParameter* te = file.parameter("TRIAL", "ACTUAL_END_FIELD");
  if (ts && te && ts->numbers.size() >= 2 && te->numbers.size() >= 2) {
    const auto word = [](double v) {
      return std::fabs(v) < 1e9 ? static_cast<std::int64_t>(v) & 0xFFFF : 0;
    };
    const std::int64_t t_first = word(ts->numbers[0]) + word(ts->numbers[1]) * 65536;
    const std::int64_t t_last = word(te->numbers[0]) + word(te->numbers[1]) * 65536;
    if (t_first > 0 && t_last >= t_first) {
      first = t_first;
      last = t_last;
    }
  } else if (h_last == 65535) {
    // More frames than the header's 16 bits hold: POINT:LONG_FRAMES (or a larger POINT:FRAMES)
    // gives the count, as Qualisys and C3Dserver write it.
    auto count = scalar(file, "POINT", "LONG_FRAMES");
    if (!count) count = scalar(file, "POINT", "FRAMES");
    if (count && *count > static_cast<double>(h_last - h_first + 1) && *count < 1e10) {
      last = h_first + static_cast<std::int64_t>(*count) - 1;
    }
  }
  file.first_frame = first;
  const std::uint64_t nframes = last >= first ? static_cast<std::uint64_t>(last - first + 1) : 0;

  const bool is_float = scale < 0;
  const std::size_t wbytes = is_float ? 4 : 2;
  const std::size_t frame_words = 4 * npoints + analog_words;
  const std::size_t frame_bytes = frame_words * wbytes;
  const std::size_t dpos = (dstart - 1) * kBlock;
  file.data_offset = dpos;
  file.frame_bytes = frame_bytes;
  file.point_scale = scale;
  file.processor = static_cast<std::uint8_t>(proc);
  if (frame_bytes > 0) {
    const std::uint64_t avail = dpos <= size ? (size - dpos) / frame_bytes : 0;
    if (avail < nframes) {
      return Status::Error("truncated C3D file: it holds " + std::to_string(avail) +
                           " frames, the header says " + std::to_string(nframes));
    }
    file.frame_count = static_cast<std::size_t>(nframes);
  }

  // Labels: LABELS, LABELS2, ... (stop at the first missing continuation).
  std::vector<std::string> labels;
  for (int i = 1; i < 100 && labels.size() < npoints; ++i) {
    const std::string key = i == 1 ? "LABELS" : "LABELS" + std::to_string(i);
    const C3dParameter* p = file.parameter("POINT", key);
    if (!p) {
      if (i == 1) continue;
      break;
    }
    labels.insert(labels.end(), p->strings.begin(), p->strings.end());
  }
  labels.resize(std::min(labels.size(), npoints));
  while (labels.size() < npoints) labels.push_back("_point" + std::to_string(labels.size()));
  std::set<std::string> prefixes;
  for (const auto& l : labels) {
    file.labels.push_back(trim(l));
    file.names.push_back(strip_label(l));
    const auto colon = file.labels.back().rfind(':');
    if (colon != std::string::npos) prefixes.insert(file.labels.back().substr(0, colon));
  }
  file.subjects.assign(prefixes.begin(), prefixes.end());
  if (file.subjects.empty()) {
    if (const C3dParameter* s = file.parameter("SUBJECTS", "NAMES")) {
      for (const auto& n : s->strings) {
        if (!n.empty()) file.subjects.push_back(n);
      }
    }
  }

  return file;
}

void decode_c3d_frames(const C3dFile& head, std::span<const std::uint8_t> rows,
                       std::vector<double>& xyz, std::vector<std::uint8_t>& valid) {
  const Codec codec{static_cast<Proc>(head.processor)};
  const double scale = head.point_scale;
  const bool is_float = scale < 0;
  const std::size_t wbytes = is_float ? 4 : 2;
  const std::size_t npoints = head.point_count();
  const std::size_t frame_bytes = head.frame_bytes;
  const std::size_t nf = frame_bytes > 0 ? rows.size() / frame_bytes : 0;
  xyz.resize(nf * npoints * 3);
  valid.resize(nf * npoints);
  const std::uint8_t* data = rows.data();
  for (std::size_t f = 0; f < nf; ++f) {
    const std::uint8_t* row = data + f * frame_bytes;
    for (std::size_t i = 0; i < npoints; ++i) {
      const std::uint8_t* w = row + i * 4 * wbytes;
      double v[3];
      double resid = 0;
      if (is_float) {
        for (int k = 0; k < 3; ++k) v[k] = codec.f32(w + 4 * k);
        resid = codec.f32(w + 12);
      } else {
        for (int k = 0; k < 3; ++k) v[k] = static_cast<double>(codec.i16(w + 2 * k)) * scale;
        resid = codec.i16(w + 6);
      }
      const bool finite = std::isfinite(v[0]) && std::isfinite(v[1]) && std::isfinite(v[2]);
      const bool zero = v[0] == 0.0 && v[1] == 0.0 && v[2] == 0.0;
      const bool ok = !(resid < 0) && !zero && finite;
      const std::size_t idx = f * npoints + i;
      valid[idx] = ok ? 1 : 0;
      for (int k = 0; k < 3; ++k) xyz[idx * 3 + k] = ok ? v[k] : std::nan("");
    }
  }
}

core::Result<C3dFile> parse_c3d(std::span<const std::uint8_t> bytes) {
  auto file = parse_c3d_head(bytes, bytes.size());
  if (!file) return file;
  if (file->frame_bytes > 0 && file->frame_count > 0) {
    decode_c3d_frames(*file,
                      bytes.subspan(file->data_offset, file->frame_count * file->frame_bytes),
                      file->xyz, file->valid);
  }
  return file;
}

std::vector<core::MarkerFrame> marker_frames(const C3dFile& file, const LabelMap& map) {
  // marker -> first point that carries it (labels.hpp).
  std::array<std::optional<std::size_t>, core::kMarkerCount> point_of{};
  // Whether point i belongs to map.subject (or to no subject).
  const auto wanted = [&](std::size_t i) {
    if (map.subject.empty()) return true;
    const std::string& label = file.labels[i];
    const auto colon = label.rfind(':');
    return colon == std::string::npos || label.compare(0, colon, map.subject) == 0;
  };
  // Two passes: a mapped or exact name first, then the case-folded rest.
  for (int pass = 0; pass < 2; ++pass) {
    for (std::size_t i = 0; i < file.point_count(); ++i) {
      if (!wanted(i)) continue;
      std::optional<core::Marker> m;
      if (pass == 0) {
        m = mapped_marker(file.labels[i], map);
        if (!m) m = core::marker_from_name(file.names[i]);
      } else {
        m = marker_for_label(file.names[i]);
      }
      if (m && !point_of[static_cast<std::size_t>(*m)]) point_of[static_cast<std::size_t>(*m)] = i;
    }
  }

  std::vector<core::MarkerFrame> frames(file.frame_count);
  const std::size_t np = file.point_count();
  for (std::size_t f = 0; f < file.frame_count; ++f) {
    core::MarkerFrame& mf = frames[f];
    mf.frame = file.first_frame + static_cast<std::int64_t>(f);
    if (file.rate_hz > 0) mf.time = static_cast<double>(mf.frame) / file.rate_hz;
    for (std::size_t k = 0; k < core::kMarkerCount; ++k) {
      if (!point_of[k]) continue;
      const std::size_t idx = f * np + *point_of[k];
      if (!file.valid[idx]) continue;
      mf.set(static_cast<core::Marker>(k),
             core::Vec3(file.xyz[idx * 3], file.xyz[idx * 3 + 1], file.xyz[idx * 3 + 2]));
    }
  }
  return frames;
}

core::Measurements measurements_from_processing(const C3dFile& file,
                                                std::optional<double>* head_offset_rad) {
  static constexpr std::string_view kVskNames[core::kMeasureCount] = {
      "LeftShoulderOffset", "RightShoulderOffset", "LeftElbowWidth",
      "RightElbowWidth",    "LeftWristWidth",      "RightWristWidth",
      "LeftHandThickness",  "RightHandThickness",  "MarkerDiameter"};
  core::Measurements m;
  for (std::size_t i = 0; i < core::kMeasureCount; ++i) {
    const auto measure = static_cast<core::Measure>(i);
    auto v = scalar(file, "PROCESSING", core::name(measure));
    if (!v) v = scalar(file, "PROCESSING", kVskNames[i]);
    if (v && std::isfinite(*v)) m.set(measure, *v);
  }
  if (head_offset_rad) {
    auto h = scalar(file, "PROCESSING", "HeadOffset");
    *head_offset_rad = (h && std::isfinite(*h)) ? h : std::nullopt;
  }
  return m;
}

}  // namespace pigstream::protocol
