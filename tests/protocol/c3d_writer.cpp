#include "c3d_writer.hpp"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>

namespace pigstream::testing {
namespace {

class Bytes {
 public:
  explicit Bytes(int proc) : proc_(proc) {}
  std::vector<std::uint8_t> data;

  void u8(std::uint8_t v) { data.push_back(v); }
  void i8(int v) { data.push_back(static_cast<std::uint8_t>(static_cast<std::int8_t>(v))); }
  void u16(std::uint16_t v) {
    if (proc_ == 86) {
      u8(static_cast<std::uint8_t>(v >> 8));
      u8(static_cast<std::uint8_t>(v & 0xFF));
    } else {
      u8(static_cast<std::uint8_t>(v & 0xFF));
      u8(static_cast<std::uint8_t>(v >> 8));
    }
  }
  void i16(int v) { u16(static_cast<std::uint16_t>(static_cast<std::int16_t>(v))); }
  void f32(float f) {
    std::uint32_t bits = std::bit_cast<std::uint32_t>(f);
    if (proc_ == 85) {
      // IEEE -> VAX F_floating: same sign and fraction, exponent + 2, words swapped.
      const std::uint32_t expo = (bits >> 23) & 0xFF;
      if (expo == 0) {
        bits = 0;
      } else {
        bits = (bits & 0x807FFFFF) | ((expo + 2) << 23);
      }
      const std::uint16_t hi = static_cast<std::uint16_t>(bits >> 16);
      const std::uint16_t lo = static_cast<std::uint16_t>(bits & 0xFFFF);
      u8(static_cast<std::uint8_t>(hi & 0xFF));
      u8(static_cast<std::uint8_t>(hi >> 8));
      u8(static_cast<std::uint8_t>(lo & 0xFF));
      u8(static_cast<std::uint8_t>(lo >> 8));
      return;
    }
    if (proc_ == 86) {
      for (int s = 24; s >= 0; s -= 8) u8(static_cast<std::uint8_t>(bits >> s));
    } else {
      for (int s = 0; s <= 24; s += 8) u8(static_cast<std::uint8_t>(bits >> s));
    }
  }
  void text(const std::string& s) { data.insert(data.end(), s.begin(), s.end()); }
  void pad_to_block() {
    while (data.size() % 512) data.push_back(0);
  }
  void put_u16_at(std::size_t pos, std::uint16_t v) {
    if (proc_ == 86) {
      data[pos] = static_cast<std::uint8_t>(v >> 8);
      data[pos + 1] = static_cast<std::uint8_t>(v & 0xFF);
    } else {
      data[pos] = static_cast<std::uint8_t>(v & 0xFF);
      data[pos + 1] = static_cast<std::uint8_t>(v >> 8);
    }
  }

 private:
  int proc_;
};

struct Params {
  explicit Params(int proc) : b(proc) {}
  Bytes b;
  std::size_t last_offset_pos = 0;

  // Starts a record; returns the position of its offset word.
  std::size_t begin(const std::string& name, int gid) {
    b.i8(static_cast<int>(name.size()));
    b.i8(gid);
    b.text(name);
    const std::size_t at = b.data.size();
    b.u16(0);
    return at;
  }
  void end(std::size_t offset_pos) {
    b.u8(0);  // empty description
    const std::size_t next = b.data.size();
    b.put_u16_at(offset_pos, static_cast<std::uint16_t>(next - offset_pos));
    last_offset_pos = offset_pos;
  }
  void group(const std::string& name, int gid) {
    const std::size_t at = begin(name, -gid);
    end(at);
  }
  void floats(int gid, const std::string& name, const std::vector<float>& v, bool scalar = false) {
    const std::size_t at = begin(name, gid);
    b.i8(4);
    if (scalar) {
      b.u8(0);
    } else {
      b.u8(1);
      b.u8(static_cast<std::uint8_t>(v.size()));
    }
    for (float f : v) b.f32(f);
    end(at);
  }
  void ints(int gid, const std::string& name, const std::vector<int>& v) {
    const std::size_t at = begin(name, gid);
    b.i8(2);
    b.u8(1);
    b.u8(static_cast<std::uint8_t>(v.size()));
    for (int x : v) b.i16(x);
    end(at);
  }
  void strings(int gid, const std::string& name, const std::vector<std::string>& v) {
    std::size_t w = 1;
    for (const auto& s : v) w = std::max(w, s.size());
    const std::size_t at = begin(name, gid);
    b.i8(-1);
    b.u8(2);
    b.u8(static_cast<std::uint8_t>(w));
    b.u8(static_cast<std::uint8_t>(v.size()));
    for (const auto& s : v) {
      b.text(s);
      for (std::size_t i = s.size(); i < w; ++i) b.u8(' ');
    }
    end(at);
  }
};

}  // namespace

std::vector<std::uint8_t> write_c3d(const C3dSpec& spec) {
  const std::size_t npoints = spec.labels.size();
  const int nframes = static_cast<int>(spec.frames.size());
  const float scale = spec.int16 ? std::fabs(spec.scale) : -std::fabs(spec.scale);

  Params p(spec.proc);
  p.b.u8(1);
  p.b.u8(0x50);
  p.b.u8(0);  // block count, patched below
  p.b.u8(static_cast<std::uint8_t>(spec.proc));
  p.group("POINT", 1);
  p.ints(1, "USED", {static_cast<int>(npoints)});
  p.floats(1, "SCALE", {scale}, true);
  p.floats(1, "RATE", {spec.rate}, true);
  if (spec.long_frames) p.floats(1, "LONG_FRAMES", {static_cast<float>(nframes)}, true);
  for (std::size_t i = 0, k = 1; i < npoints || k == 1; i += spec.labels_per_param, ++k) {
    std::vector<std::string> part(
        spec.labels.begin() + static_cast<std::ptrdiff_t>(std::min(i, npoints)),
        spec.labels.begin() +
            static_cast<std::ptrdiff_t>(std::min(i + spec.labels_per_param, npoints)));
    p.strings(1, k == 1 ? "LABELS" : "LABELS" + std::to_string(k), part);
    if (i + spec.labels_per_param >= npoints) break;
  }
  int gid = 2;
  if (!spec.processing.empty()) {
    p.group("PROCESSING", gid);
    for (const auto& [name, v] : spec.processing) p.floats(gid, name, {v}, true);
    ++gid;
  }
  if (!spec.subject_names.empty()) {
    p.group("SUBJECTS", gid);
    p.strings(gid, "NAMES", spec.subject_names);
    ++gid;
  }
  if (spec.actual_fields) {
    p.group("TRIAL", gid);
    const int a = spec.actual_fields->first, e = spec.actual_fields->second;
    p.ints(gid, "ACTUAL_START_FIELD", {a & 0xFFFF, a >> 16});
    p.ints(gid, "ACTUAL_END_FIELD", {e & 0xFFFF, e >> 16});
    ++gid;
  }
  p.b.put_u16_at(p.last_offset_pos, 0);  // last record
  p.b.pad_to_block();
  const std::size_t pblocks = p.b.data.size() / 512;
  p.b.data[2] = static_cast<std::uint8_t>(pblocks);

  Bytes out(spec.proc);
  out.u8(2);
  out.u8(0x50);
  out.u16(static_cast<std::uint16_t>(npoints));
  out.u16(static_cast<std::uint16_t>(spec.analog_words));
  out.u16(static_cast<std::uint16_t>(spec.first_frame));
  out.u16(spec.long_frames ? std::uint16_t{65535}
                           : static_cast<std::uint16_t>(spec.first_frame + nframes - 1));
  out.u16(10);  // max interpolation gap
  out.f32(scale);
  out.u16(static_cast<std::uint16_t>(2 + pblocks));  // data start block
  out.u16(0);                                        // analog samples per frame
  out.f32(spec.rate);
  out.pad_to_block();
  out.data.insert(out.data.end(), p.b.data.begin(), p.b.data.end());
  for (const auto& frame : spec.frames) {
    for (std::size_t i = 0; i < npoints; ++i) {
      const auto& q = frame[i];
      if (spec.int16) {
        for (int k = 0; k < 3; ++k) out.i16(static_cast<int>(std::lround(q[k] / spec.scale)));
        out.i16(static_cast<int>(q[3]));
      } else {
        for (int k = 0; k < 4; ++k) out.f32(q[k]);
      }
    }
    for (int a = 0; a < spec.analog_words; ++a) {
      if (spec.int16) {
        out.i16(a);
      } else {
        out.f32(static_cast<float>(a));
      }
    }
  }
  out.pad_to_block();
  return out.data;
}

}  // namespace pigstream::testing
