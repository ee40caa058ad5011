// C3D writer. The file it writes reads back with protocol/src/c3d.cpp and with any C3D
// reader: a header block, the parameter section, then float frames (x, y, z, residual per
// point; residual 0 valid, -1 invalid).
#include "pigstream/protocol/c3d_write.hpp"

#include <algorithm>
#include <bit>
#include <cmath>
#include <set>

namespace pigstream::protocol {
namespace {

using core::Status;

constexpr std::size_t kBlock = 512;
constexpr std::size_t kMaxListEntries = 255;  // one dimension byte
constexpr float kPointScale = -0.01f;         // negative: float storage (Nexus's value)

// Numbers in one processor format, appended to `data`.
class Bytes {
 public:
  explicit Bytes(C3dProcessor proc) : proc_(proc) {}
  std::vector<std::uint8_t> data;

  void u8(std::uint8_t v) { data.push_back(v); }
  void i8(int v) { data.push_back(static_cast<std::uint8_t>(static_cast<std::int8_t>(v))); }
  void u16(std::uint16_t v) {
    if (proc_ == C3dProcessor::Mips) {
      u8(static_cast<std::uint8_t>(v >> 8));
      u8(static_cast<std::uint8_t>(v & 0xFF));
    } else {
      u8(static_cast<std::uint8_t>(v & 0xFF));
      u8(static_cast<std::uint8_t>(v >> 8));
    }
  }
  void f32(float f) { append_f32(proc_, f, data); }
  void text(std::string_view s) { data.insert(data.end(), s.begin(), s.end()); }
  void put_u16_at(std::size_t pos, std::uint16_t v) {
    Bytes tmp(proc_);
    tmp.u16(v);
    data[pos] = tmp.data[0];
    data[pos + 1] = tmp.data[1];
  }
  void pad_to_block() { data.resize((data.size() + kBlock - 1) / kBlock * kBlock, 0); }

  static void append_f32(C3dProcessor proc, float f, std::vector<std::uint8_t>& out) {
    std::uint32_t bits = std::bit_cast<std::uint32_t>(f);
    if (proc == C3dProcessor::Dec) {
      // IEEE single -> VAX F_floating: exponent + 2 (bias 128, hidden bit after the point),
      // 16-bit words swapped. Zero and denormals become zero; the largest exponents saturate.
      const std::uint32_t expo = (bits >> 23) & 0xFF;
      if (expo == 0) {
        bits = 0;
      } else if (expo >= 254) {
        bits = (bits & 0x80000000u) | 0x7FFFFFFFu;
      } else {
        bits = (bits & 0x807FFFFFu) | ((expo + 2) << 23);
      }
      const std::uint32_t hi = bits >> 16, lo = bits & 0xFFFF;
      out.push_back(static_cast<std::uint8_t>(hi & 0xFF));
      out.push_back(static_cast<std::uint8_t>(hi >> 8));
      out.push_back(static_cast<std::uint8_t>(lo & 0xFF));
      out.push_back(static_cast<std::uint8_t>(lo >> 8));
    } else if (proc == C3dProcessor::Mips) {
      for (int s = 24; s >= 0; s -= 8) out.push_back(static_cast<std::uint8_t>(bits >> s));
    } else {
      for (int s = 0; s <= 24; s += 8) out.push_back(static_cast<std::uint8_t>(bits >> s));
    }
  }

 private:
  C3dProcessor proc_;
};

// The parameter section: group and parameter records, each pointing to the next.
class Parameters {
 public:
  explicit Parameters(C3dProcessor proc) : b_(proc) {
    b_.u8(1);
    b_.u8(0x50);
    b_.u8(0);  // block count, set by finish()
    b_.u8(static_cast<std::uint8_t>(proc));
  }

  void group(std::string_view name, int gid) { end(begin(name, -gid)); }
  void floats(int gid, std::string_view name, const std::vector<float>& v, bool scalar = false) {
    const std::size_t at = begin(name, gid);
    b_.i8(4);
    dims(scalar ? std::vector<std::size_t>{} : std::vector<std::size_t>{v.size()});
    for (float f : v) b_.f32(f);
    end(at);
  }
  // Returns the position of the first value in the section (to patch it later).
  std::size_t words(int gid, std::string_view name, const std::vector<std::uint16_t>& v,
                    bool scalar = false) {
    const std::size_t at = begin(name, gid);
    b_.i8(2);
    dims(scalar ? std::vector<std::size_t>{} : std::vector<std::size_t>{v.size()});
    const std::size_t values = b_.data.size();
    for (std::uint16_t x : v) b_.u16(x);
    end(at);
    return values;
  }
  // A list of strings: char [width, count] (or [width, per_entry, count / per_entry]).
  void strings(int gid, std::string_view name, const std::vector<std::string>& v,
               std::size_t width = 0, std::size_t per_entry = 1) {
    for (const auto& s : v) width = std::max(width, s.size());
    width = std::max<std::size_t>(width, 1);
    const std::size_t at = begin(name, gid);
    b_.i8(-1);
    if (per_entry > 1) {
      dims({width, per_entry, v.size() / per_entry});
    } else {
      dims({width, v.size()});
    }
    for (const auto& s : v) {
      b_.text(s);
      for (std::size_t i = s.size(); i < width; ++i) b_.u8(' ');
    }
    end(at);
  }
  void text(int gid, std::string_view name, const std::string& s) {
    const std::size_t at = begin(name, gid);
    b_.i8(-1);
    dims({std::max<std::size_t>(s.size(), 1)});
    b_.text(s.empty() ? std::string(" ") : s);
    end(at);
  }

  // The section padded to whole blocks (at least `min_blocks`), its block count set; empty
  // when it is too large.
  std::vector<std::uint8_t> finish(std::size_t min_blocks) {
    if (last_offset_pos_) b_.put_u16_at(last_offset_pos_, 0);  // the last record
    b_.pad_to_block();
    if (b_.data.size() < min_blocks * kBlock) b_.data.resize(min_blocks * kBlock, 0);
    const std::size_t blocks = b_.data.size() / kBlock;
    if (blocks > kMaxC3dParameterBlocks || too_big_) return {};
    b_.data[2] = static_cast<std::uint8_t>(blocks);
    return std::move(b_.data);
  }

 private:
  std::size_t begin(std::string_view name, int gid) {
    b_.i8(static_cast<int>(name.size()));
    b_.i8(gid);
    b_.text(name);
    const std::size_t at = b_.data.size();
    b_.u16(0);
    return at;
  }
  void dims(const std::vector<std::size_t>& d) {
    b_.u8(static_cast<std::uint8_t>(d.size()));
    for (std::size_t x : d) b_.u8(static_cast<std::uint8_t>(x));
  }
  void end(std::size_t offset_pos) {
    b_.u8(0);  // no description
    const std::size_t next = b_.data.size() - offset_pos;
    if (next > 0xFFFF) too_big_ = true;
    b_.put_u16_at(offset_pos, static_cast<std::uint16_t>(std::min<std::size_t>(next, 0xFFFF)));
    last_offset_pos_ = offset_pos;
  }

  Bytes b_;
  std::size_t last_offset_pos_ = 0;
  bool too_big_ = false;
};

// LABELS, LABELS2, ... as C3D splits long lists.
void label_lists(Parameters& p, int gid, const std::vector<std::string>& labels) {
  std::size_t k = 1;
  for (std::size_t i = 0; i < labels.size() || k == 1; i += kMaxListEntries, ++k) {
    const auto from = labels.begin() + static_cast<std::ptrdiff_t>(std::min(i, labels.size()));
    const auto to =
        labels.begin() + static_cast<std::ptrdiff_t>(std::min(i + kMaxListEntries, labels.size()));
    p.strings(gid, k == 1 ? "LABELS" : "LABELS" + std::to_string(k), {from, to});
    if (i + kMaxListEntries >= labels.size()) break;
  }
}

bool name_ok(std::string_view s) {
  if (s.empty() || s.size() > kMaxC3dLabelChars) return false;
  return std::all_of(s.begin(), s.end(), [](char c) { return c > ' ' && c < 127; });
}

std::uint16_t clamp_word(std::int64_t v) {
  return static_cast<std::uint16_t>(std::clamp<std::int64_t>(v, 0, 0xFFFF));
}

}  // namespace

Status check_c3d_layout(const C3dLayout& l) {
  if (l.processor != C3dProcessor::Intel && l.processor != C3dProcessor::Dec &&
      l.processor != C3dProcessor::Mips) {
    return Status::Error("C3D writer: unknown processor format");
  }
  if (!(l.rate_hz > 0) || !std::isfinite(l.rate_hz) || l.rate_hz > 1e6) {
    return Status::Error("C3D writer: the rate must be a positive number of Hz (at most 1e6)");
  }
  if (l.first_frame < 0 || l.first_frame > kMaxC3dFirstFrame) {
    return Status::Error("C3D writer: first frame " + std::to_string(l.first_frame) +
                         " outside 0.." + std::to_string(kMaxC3dFirstFrame));
  }
  if (l.labels.size() > kMaxC3dWritePoints) {
    return Status::Error("C3D writer: " + std::to_string(l.labels.size()) + " points (limit " +
                         std::to_string(kMaxC3dWritePoints) + ")");
  }
  std::set<std::string> seen;
  for (const auto& s : l.labels) {
    if (!name_ok(s)) {
      return Status::Error("C3D writer: bad label '" + s.substr(0, 80) + "' (1.." +
                           std::to_string(kMaxC3dLabelChars) + " printable characters)");
    }
    if (!seen.insert(s).second) return Status::Error("C3D writer: duplicate label '" + s + "'");
  }
  std::set<std::string> params;
  for (const auto& g : l.groups) {
    if (!name_ok(g.parameter) || !name_ok(g.type) || g.type.size() + 6 > kMaxC3dLabelChars ||
        g.units.size() > kMaxC3dLabelChars) {
      return Status::Error("C3D writer: bad point group '" + g.parameter.substr(0, 80) + "'");
    }
    if (!params.insert(g.parameter).second || g.parameter.rfind("LABELS", 0) == 0) {
      return Status::Error("C3D writer: point group '" + g.parameter + "' given twice or reserved");
    }
    if (g.labels.size() > kMaxListEntries) {
      return Status::Error("C3D writer: point group '" + g.parameter + "' lists more than 255");
    }
    for (const auto& s : g.labels) {
      if (!seen.count(s)) {
        return Status::Error("C3D writer: point group '" + g.parameter + "' names '" + s +
                             "', not a point label");
      }
    }
  }
  for (const auto& [name, v] : l.processing) {
    if (!name_ok(name)) return Status::Error("C3D writer: bad PROCESSING name '" + name + "'");
  }
  if (l.subjects.size() > kMaxListEntries) return Status::Error("C3D writer: too many subjects");
  for (const auto& s : l.subjects) {
    if (!name_ok(s)) return Status::Error("C3D writer: bad subject name '" + s + "'");
  }
  if (l.min_parameter_blocks > kMaxC3dParameterBlocks) {
    return Status::Error("C3D writer: more than 255 parameter blocks asked for");
  }
  if (l.software.size() > kMaxC3dLabelChars || l.version.size() > kMaxC3dLabelChars) {
    return Status::Error("C3D writer: software name or version too long");
  }
  return Status::Ok();
}

core::Result<std::vector<std::uint8_t>> encode_c3d_head(const C3dLayout& l,
                                                        std::uint64_t frame_count) {
  if (Status st = check_c3d_layout(l); !st.ok()) return st;
  if (frame_count > kMaxC3dWriteFrames ||
      static_cast<std::uint64_t>(l.first_frame) + frame_count > kMaxC3dWriteFrames + 1) {
    return Status::Error("C3D writer: too many frames (" + std::to_string(frame_count) + ")");
  }
  const auto rate = static_cast<float>(l.rate_hz);
  const std::int64_t first = l.first_frame;
  const std::int64_t last = first + static_cast<std::int64_t>(frame_count) - 1;

  enum Gid { kPoint = 1, kTrial, kSubjects, kProcessing, kManufacturer, kAnalog };
  Parameters p(l.processor);
  p.group("POINT", kPoint);
  p.words(kPoint, "USED", {static_cast<std::uint16_t>(l.labels.size())}, true);
  p.words(kPoint, "FRAMES", {clamp_word(static_cast<std::int64_t>(frame_count))}, true);
  // Set below, once the section's size is known.
  const std::size_t data_start_pos = p.words(kPoint, "DATA_START", {0}, true);
  p.floats(kPoint, "SCALE", {kPointScale}, true);
  p.floats(kPoint, "RATE", {rate}, true);
  p.floats(kPoint, "LONG_FRAMES", {static_cast<float>(frame_count)}, true);
  p.text(kPoint, "UNITS", l.units);
  label_lists(p, kPoint, l.labels);
  std::vector<std::string> type_groups;
  for (const auto& g : l.groups) {
    p.strings(kPoint, g.parameter, g.labels);
    p.text(kPoint, g.type + "_UNITS", g.units);
    type_groups.push_back(g.parameter);
    type_groups.push_back(g.type);
  }
  if (!type_groups.empty()) p.strings(kPoint, "TYPE_GROUPS", type_groups, 20, 2);
  p.group("TRIAL", kTrial);
  const auto split = [](std::int64_t v) {
    const auto u = static_cast<std::uint32_t>(std::max<std::int64_t>(v, 0));
    return std::vector<std::uint16_t>{static_cast<std::uint16_t>(u & 0xFFFF),
                                      static_cast<std::uint16_t>(u >> 16)};
  };
  p.words(kTrial, "ACTUAL_START_FIELD", split(first));
  p.words(kTrial, "ACTUAL_END_FIELD", split(last));
  p.floats(kTrial, "CAMERA_RATE", {rate}, true);
  p.group("SUBJECTS", kSubjects);
  p.words(kSubjects, "USED", {static_cast<std::uint16_t>(l.subjects.size())}, true);
  p.strings(kSubjects, "NAMES", l.subjects);
  if (!l.processing.empty()) {
    p.group("PROCESSING", kProcessing);
    for (const auto& [name, v] : l.processing) p.floats(kProcessing, name, {static_cast<float>(v)});
  }
  p.group("MANUFACTURER", kManufacturer);
  p.text(kManufacturer, "COMPANY", l.software);
  p.text(kManufacturer, "SOFTWARE", l.software);
  p.text(kManufacturer, "VERSION_LABEL", l.version);
  p.group("ANALOG", kAnalog);
  p.words(kAnalog, "USED", {0}, true);
  p.floats(kAnalog, "RATE", {rate}, true);
  std::vector<std::uint8_t> params = p.finish(l.min_parameter_blocks);
  if (params.empty()) {
    return Status::Error("C3D writer: the parameters need more than " +
                         std::to_string(kMaxC3dParameterBlocks) + " blocks");
  }
  const std::size_t data_start = 2 + params.size() / kBlock;

  Bytes h(l.processor);
  h.u8(2);  // the parameter section starts at block 2
  h.u8(0x50);
  h.u16(static_cast<std::uint16_t>(l.labels.size()));
  h.u16(0);  // analog words per frame
  h.u16(clamp_word(first));
  h.u16(frame_count == 0 ? clamp_word(first - 1) : clamp_word(last));
  h.u16(10);  // maximum interpolation gap
  h.f32(kPointScale);
  h.u16(static_cast<std::uint16_t>(data_start));
  h.u16(0);  // analog samples per frame
  h.f32(rate);
  h.pad_to_block();
  Bytes word(l.processor);
  word.u16(static_cast<std::uint16_t>(data_start));
  params[data_start_pos] = word.data[0];
  params[data_start_pos + 1] = word.data[1];
  h.data.insert(h.data.end(), params.begin(), params.end());
  return std::move(h.data);
}

void append_c3d_frame(const C3dLayout& l, std::span<const C3dPoint> points,
                      std::vector<std::uint8_t>& out) {
  out.reserve(out.size() + points.size() * 16);
  for (const C3dPoint& q : points) {
    const bool ok = q.valid && std::isfinite(q.x) && std::isfinite(q.y) && std::isfinite(q.z);
    // Readers take (0, 0, 0) for invalid whatever the residual: a valid origin is nudged.
    const bool origin = ok && q.x == 0.0f && q.y == 0.0f && q.z == 0.0f;
    Bytes::append_f32(l.processor, ok ? q.x : 0.0f, out);
    Bytes::append_f32(l.processor, ok ? q.y : 0.0f, out);
    Bytes::append_f32(l.processor, origin ? kValidOrigin : (ok ? q.z : 0.0f), out);
    Bytes::append_f32(l.processor, ok ? 0.0f : -1.0f, out);
  }
}

// ---------------------------------------------------------------- streaming

core::Result<C3dStreamWriter> C3dStreamWriter::open(C3dLayout layout, C3dSink& sink) {
  auto head = encode_c3d_head(layout, 0);
  if (!head) return head.status();
  if (Status st = sink.append(*head); !st.ok()) return st;
  C3dStreamWriter w(std::move(layout), sink);
  w.head_bytes_ = head->size();
  return w;
}

Status C3dStreamWriter::add_frame(std::span<const C3dPoint> points) {
  if (failed_ || finished_) return Status::Error("C3D writer: the file is closed");
  if (points.size() != layout_.labels.size()) {
    return Status::Error("C3D writer: a frame of " + std::to_string(points.size()) +
                         " points, the layout has " + std::to_string(layout_.labels.size()));
  }
  if (frames_ + 1 > kMaxC3dWriteFrames ||
      static_cast<std::uint64_t>(layout_.first_frame) + frames_ + 1 > kMaxC3dWriteFrames + 1) {
    return Status::Error("C3D writer: the file holds the most frames it can");
  }
  append_c3d_frame(layout_, points, buffer_);
  ++frames_;
  if (buffer_.size() >= kBufferBytes) return flush_buffer();
  return Status::Ok();
}

Status C3dStreamWriter::flush_buffer() {
  if (buffer_.empty()) return Status::Ok();
  Status st = sink_->append(buffer_);
  if (!st.ok()) {
    failed_ = true;
    return st;
  }
  data_bytes_ += buffer_.size();
  buffer_.clear();
  return Status::Ok();
}

Status C3dStreamWriter::checkpoint() {
  if (failed_) return Status::Error("C3D writer: an earlier write failed");
  if (Status st = flush_buffer(); !st.ok()) return st;
  auto head = encode_c3d_head(layout_, frames_);
  if (!head) return head.status();
  if (head->size() != head_bytes_) {
    return Status::Error("C3D writer: the parameters outgrew the room kept for them");
  }
  Status st = sink_->write_at(0, *head);
  if (!st.ok()) failed_ = true;
  return st;
}

Status C3dStreamWriter::finish() {
  if (finished_) return Status::Ok();
  if (Status st = checkpoint(); !st.ok()) return st;
  const std::size_t pad = static_cast<std::size_t>((kBlock - data_bytes_ % kBlock) % kBlock);
  if (pad) {
    const std::vector<std::uint8_t> zeros(pad, 0);
    if (Status st = sink_->append(zeros); !st.ok()) {
      failed_ = true;
      return st;
    }
  }
  finished_ = true;
  return Status::Ok();
}

Status C3dBytesSink::append(std::span<const std::uint8_t> b) {
  bytes.insert(bytes.end(), b.begin(), b.end());
  return Status::Ok();
}

Status C3dBytesSink::write_at(std::uint64_t offset, std::span<const std::uint8_t> b) {
  if (offset + b.size() > bytes.size()) return Status::Error("C3D sink: write past the end");
  std::copy(b.begin(), b.end(), bytes.begin() + static_cast<std::ptrdiff_t>(offset));
  return Status::Ok();
}

core::Result<std::vector<std::uint8_t>> write_c3d(const C3dLayout& layout,
                                                  std::span<const C3dPoint> frames) {
  const std::size_t n = layout.labels.size();
  if (n == 0 ? !frames.empty() : frames.size() % n != 0) {
    return Status::Error("C3D writer: the points are not a whole number of frames");
  }
  C3dBytesSink sink;
  auto w = C3dStreamWriter::open(layout, sink);
  if (!w) return w.status();
  if (n > 0) {
    for (std::size_t i = 0; i < frames.size(); i += n) {
      if (Status st = w->add_frame(frames.subspan(i, n)); !st.ok()) return st;
    }
  }
  if (Status st = w->finish(); !st.ok()) return st;
  return std::move(sink.bytes);
}

}  // namespace pigstream::protocol
