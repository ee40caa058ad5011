// decode_markers: the server's hot path. A hand-written single pass over the datagram with
// the allocation-free JsonScanner; no DOM, no allocation once `out.subject` has capacity.
#include "json_scan.hpp"
#include "pigstream/protocol/c3d.hpp"
#include "pigstream/protocol/labels.hpp"
#include "pigstream/protocol/messages.hpp"

#include <array>
#include <bit>
#include <cmath>
#include <cstring>
#include <limits>

namespace pigstream::protocol {
namespace {

using detail::JsonNumber;
using detail::JsonScanner;

constexpr std::int64_t kMaxFrame = (std::int64_t{1} << 53) - 1;

core::Status err(ErrorKind k, std::string message) { return decode_error(k, std::move(message)); }

bool starts_number(char c) { return c == '-' || (c >= '0' && c <= '9'); }

// A label of up to four characters packed into one word (the first in the low byte), ASCII
// letters upper-cased, for a cheap table lookup by labels.hpp's rule (case ignored).
constexpr std::uint32_t pack(std::string_view s) {
  std::uint32_t v = 0;
  for (std::size_t i = 0; i < s.size(); ++i) {
    char c = s[i];
    if (c >= 'a' && c <= 'z') c = static_cast<char>(c - 'a' + 'A');
    v |= static_cast<std::uint32_t>(static_cast<unsigned char>(c)) << (8 * i);
  }
  return v;
}

// pack() of the n (2 to 4) ASCII characters at p, from one load of the four bytes at p.
std::uint32_t pack_ascii(const char* p, std::size_t n) {
  if constexpr (std::endian::native != std::endian::little) return pack(std::string_view(p, n));
  std::uint32_t w = 0;
  std::memcpy(&w, p, 4);
  w &= ~std::uint32_t{0} >> (8 * (4 - n));
  // Bit 7 of a byte b < 0x80 is set in b + 0x1F from 'a' on, in b + 0x05 from '{' on.
  const std::uint32_t lower = (w + 0x1F1F1F1F) & ~(w + 0x05050505) & 0x80808080;
  return w - (lower >> 2);  // 'a' - 'A' = 0x20
}

// Packed labels hashed into 64 slots by a multiplier with no collisions among the PiG
// names (found once, at first use): one multiplication and one comparison per label.
struct MarkerTable {
  static constexpr std::uint8_t kEmpty = 0xFF;
  std::uint32_t multiplier = 0x9E3779B1u;
  std::array<std::uint32_t, 64> packed{};
  std::array<std::uint8_t, 64> marker{};
  std::size_t slot(std::uint32_t key) const { return (key * multiplier) >> 26; }
  std::optional<core::Marker> find(std::uint32_t key) const {
    const std::size_t s = slot(key);
    if (marker[s] == kEmpty || packed[s] != key) return std::nullopt;
    return static_cast<core::Marker>(marker[s]);
  }
  MarkerTable() {
    for (;; multiplier += 2) {
      marker.fill(kEmpty);
      bool collision = false;
      for (std::size_t i = 0; i < core::kMarkerCount && !collision; ++i) {
        const std::uint32_t key = pack(core::name(static_cast<core::Marker>(i)));
        const std::size_t s = slot(key);
        collision = marker[s] != kEmpty;
        packed[s] = key;
        marker[s] = static_cast<std::uint8_t>(i);
      }
      if (!collision) return;
    }
  }
};

const MarkerTable& marker_table() {
  static const MarkerTable table;
  return table;
}

// labels.hpp's rule (no map), allocation-free: the "Subject:" prefix stripped, the name
// compared ignoring case.
std::optional<core::Marker> marker_of(std::string_view label) {
  label = strip_subject_prefix(label);
  if (label.size() < 2 || label.size() > 4) return std::nullopt;  // PiG names: C7, LFHD...
  return marker_table().find(pack(label));
}

// marker_of for a key short_key read (plain ASCII in the text, four bytes readable from its
// start): a PiG name alone, which has no ':' to strip, is found from one load.
std::optional<core::Marker> marker_of_key(std::string_view key, const MarkerTable& table) {
  if (key.size() >= 2 && key.size() <= 4) {
    if (const auto m = table.find(pack_ascii(key.data(), key.size()))) return m;
  }
  return marker_of(key);
}

// Calls member(key, escaped) for each member of the object at the scanner; member returns
// false on a syntax error. False on any syntax error. `whole()` is offered each member first,
// to read it entire with what follows it: 0 not taken (nothing consumed), 1 taken and a ','
// followed, 2 taken and the object closed.
template <class Fn, class Whole>
bool for_each_member(JsonScanner& sc, Fn&& member, Whole&& whole) {
  if (!sc.consume('{')) return false;
  if (sc.peek() == '}') return sc.consume('}');
  while (true) {
    if (const int read = whole()) {
      if (read == 2) return true;
      continue;
    }
    std::string_view key;
    bool escaped = false;
    if (!sc.short_key(key) && (!sc.string(key, escaped) || !sc.consume(':'))) return false;
    if (!member(key, escaped)) return false;
    if (sc.peek() != ',') return sc.consume('}');
    sc.consume(',');
  }
}
template <class Fn>
bool for_each_member(JsonScanner& sc, Fn&& member) {
  return for_each_member(sc, member, [] { return 0; });
}

class MarkerDecoder {
 public:
  MarkerDecoder(std::string_view bytes, MarkerMessage& out, const LabelMap* labels)
      : sc_(bytes), out_(out), labels_(labels && !labels->extra.empty() ? labels : nullptr) {}

  core::Status run() {
    if (sc_.peek() != '{') {
      if (sc_.at_end()) return err(ErrorKind::BadJson, "empty message");
      return err(ErrorKind::BadJson,
                 "not a JSON object (bad JSON at byte " + std::to_string(sc_.pos()) + ")");
    }
    const bool ok = for_each_member(sc_, [&](std::string_view key, bool) { return field(key); });
    if (!ok) return err(ErrorKind::BadJson, sc_.error_text());
    if (!sc_.at_end()) {
      return err(ErrorKind::BadJson,
                 "unexpected text after the JSON object at byte " + std::to_string(sc_.pos()));
    }
    // A version error first: a message of another version may differ in every field.
    if (!bad_version_.ok()) return bad_version_;
    if (!field_error_.ok()) return field_error_;
    if (!have_type_) return err(ErrorKind::BadType, "missing \"type\" (expected \"markers\")");
    if (!have_subject_) return err(ErrorKind::BadSubject, "missing \"subject\"");
    if (!have_frame_) return err(ErrorKind::BadFrame, "missing \"frame\"");
    if (!have_markers_) return err(ErrorKind::BadType, "missing \"markers\" object");
    return {};
  }

 private:
  // Field errors are reported once the whole text is known to be JSON.
  void field_error(ErrorKind k, std::string_view m) {
    if (field_error_.ok()) field_error_ = err(k, std::string(m));
  }
  // Skips a value of the wrong JSON type and records the error.
  bool wrong_type(ErrorKind k, std::string_view m) {
    field_error(k, m);
    return sc_.skip_value();
  }

  bool field(std::string_view key) {
    const char c = sc_.peek();
    if (key == "markers") return markers(c);
    if (key == "frame") return frame(c);
    if (key == "subject") return subject(c);
    if (key == "type") return type(c);
    if (key == "time") return time(c);
    if (key == "v") return version(c);
    return sc_.skip_value();  // unknown fields are ignored
  }

  bool type(char c) {
    have_type_ = true;
    if (c != '"') return wrong_type(ErrorKind::BadType, "\"type\" must be a string");
    std::string_view type;
    bool escaped = false;
    if (!sc_.string(type, escaped)) return false;
    if (type != "markers") {
      field_error(ErrorKind::BadType, "unknown message type \"" + std::string(type.substr(0, 32)) +
                                          "\" (expected \"markers\")");
    }
    return true;
  }

  bool version(char c) {
    bool ok = false;
    if (starts_number(c)) {
      JsonNumber n;
      if (!sc_.number(n)) return false;
      ok = supported_version(n.value);
    } else if (!sc_.skip_value()) {
      return false;
    }
    if (!ok && bad_version_.ok()) {
      bad_version_ = unsupported_version();
    }
    return true;
  }

  bool subject(char c) {
    have_subject_ = true;
    if (c != '"') return wrong_type(ErrorKind::BadSubject, "\"subject\" must be a string");
    std::string_view subject;
    bool escaped = false;
    if (!sc_.string(subject, escaped)) return false;
    if (escaped) {
      out_.subject = detail::unescape_json(subject);
    } else {
      out_.subject.assign(subject);
    }
    if (!valid_subject_name(out_.subject)) {
      field_error(ErrorKind::BadSubject, "subject name must match [A-Za-z0-9_.-]{1,64}");
    }
    return true;
  }

  bool frame(char c) {
    have_frame_ = true;
    if (!starts_number(c)) return wrong_type(ErrorKind::BadFrame, "\"frame\" must be an integer");
    JsonNumber n;
    if (!sc_.number(n)) return false;
    std::optional<std::int64_t> f;
    if (n.int_ok) {
      f = n.as_int;
    } else if (std::isfinite(n.value) && std::trunc(n.value) == n.value &&
               std::fabs(n.value) <= static_cast<double>(kMaxFrame)) {
      f = static_cast<std::int64_t>(n.value);
    }
    if (!f || *f > kMaxFrame || *f < -kMaxFrame) {
      field_error(ErrorKind::BadFrame, "\"frame\" must be an integer within +-(2^53-1)");
    } else {
      out_.frame.frame = *f;
    }
    return true;
  }

  bool time(char c) {
    if (c == 'n') return sc_.literal("null");
    if (!starts_number(c)) {
      return wrong_type(ErrorKind::BadType, "\"time\" must be a number (seconds) or null");
    }
    JsonNumber n;
    if (!sc_.number(n)) return false;
    if (std::isfinite(n.value)) out_.frame.time = n.value;  // not finite: no time
    return true;
  }

  bool markers(char c) {
    have_markers_ = true;
    if (c != '{') {
      return wrong_type(ErrorKind::BadType,
                        "\"markers\" must be an object of label: [x,y,z] or null");
    }
    const auto member = [&](std::string_view label, bool escaped) {
      const auto resolve = [this](std::string_view l) {
        return labels_ ? marker_for_label(l, *labels_) : marker_of(l);
      };
      const auto m = escaped ? resolve(detail::unescape_json(label)) : resolve(label);
      if (!m) {
        ++out_.unknown_labels;
        return sc_.skip_value();
      }
      return marker(*m, label);
    };
    if (labels_) return for_each_member(sc_, member);
    // The common member, `"LFHD":[x,y,z],` or `"LFHD":null,`, in one scanner call.
    const MarkerTable& table = marker_table();
    return for_each_member(sc_, member, [&] {
      std::string_view label;
      double xyz[3];
      bool null = false;
      const int read = sc_.vec3_member(label, xyz, null);
      if (read == 0) return 0;
      if (const auto m = marker_of_key(label, table)) {
        if (null) {
          out_.frame.clear(*m);
        } else {
          out_.frame.set(*m, core::Vec3(xyz[0], xyz[1], xyz[2]));
        }
      } else {
        ++out_.unknown_labels;
      }
      return read;
    });
  }

  // One coordinate: a number, or the non-standard NaN/Infinity/-Infinity some bridges write.
  bool coordinate(double& v) {
    const char c = sc_.peek();
    if (c == 'N' || c == 'I' || (c == '-' && sc_.lookahead("-I"))) {
      v = std::numeric_limits<double>::infinity();
      return sc_.nonfinite_literal();
    }
    JsonNumber n;
    if (!sc_.number(n)) return false;
    v = n.value;
    return true;
  }

  static std::string shape_message(std::string_view label) {
    return "marker \"" + std::string(label.substr(0, 40)) +
           "\" must be [x,y,z] (three numbers) or null";
  }

  bool marker(core::Marker m, std::string_view label) {
    const char c = sc_.peek();
    out_.frame.clear(m);
    if (c == 'n') return sc_.literal("null");
    if (c != '[') {
      field_error(ErrorKind::BadType, shape_message(label));
      return sc_.skip_value();
    }
    double xyz[3] = {0, 0, 0};
    if (sc_.plain_vec3(xyz)) {  // the common form, in one tight pass (always finite)
      out_.frame.set(m, core::Vec3(xyz[0], xyz[1], xyz[2]));
      return true;
    }
    sc_.consume('[');
    bool shape_ok = true;
    for (int k = 0; k < 3 && shape_ok; ++k) {
      if (k) {
        if (sc_.peek() == ']') {
          shape_ok = false;
          break;
        }
        if (!sc_.consume(',')) return false;
      }
      const char d = sc_.peek();
      if (starts_number(d) || d == 'N' || d == 'I') {
        if (!coordinate(xyz[k])) return false;
      } else {
        shape_ok = false;
      }
    }
    if (!shape_ok || sc_.peek() != ']') {
      // Not three numbers: skip the rest of the array, report a type error.
      while (sc_.peek() != ']') {
        if (sc_.peek() == ',') sc_.consume(',');
        if (!sc_.skip_value()) return false;  // at the end: truncated
      }
      field_error(ErrorKind::BadType, shape_message(label));
      shape_ok = false;
    }
    sc_.consume(']');
    if (shape_ok && std::isfinite(xyz[0]) && std::isfinite(xyz[1]) && std::isfinite(xyz[2])) {
      out_.frame.set(m, core::Vec3(xyz[0], xyz[1], xyz[2]));
    }  // else occluded
    return true;
  }

  JsonScanner sc_;
  MarkerMessage& out_;
  const LabelMap* labels_;  // null: PiG names only
  bool have_type_ = false, have_subject_ = false, have_frame_ = false, have_markers_ = false;
  core::Status field_error_, bad_version_;
};

}  // namespace

core::Status decode_markers(std::string_view bytes, MarkerMessage& out, const LabelMap* labels) {
  if (bytes.size() > kMaxMessageBytes) {
    return err(ErrorKind::TooLarge, "message of " + std::to_string(bytes.size()) +
                                        " bytes is over the limit of " +
                                        std::to_string(kMaxMessageBytes));
  }
  out.frame.present.reset();
  out.frame.time.reset();
  out.frame.frame = 0;
  out.unknown_labels = 0;
  return MarkerDecoder(bytes, out, labels).run();
}

}  // namespace pigstream::protocol
