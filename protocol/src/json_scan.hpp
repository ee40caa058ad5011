// Internal: a small allocation-free JSON scanner for the hot-path decoders (marker frames).
// It validates JSON (RFC 8259) as it goes; values it is not asked for are skipped but still
// checked. Not part of the public protocol API; not thread-safe per instance.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>

namespace pigstream::protocol::detail {

struct JsonNumber {
  double value = 0;      // +-inf when the literal overflows a double
  bool integer = false;  // no fraction and no exponent in the literal
  bool int_ok = false;   // `as_int` holds the exact value (integer literal in int64 range)
  std::int64_t as_int = 0;
};

class JsonScanner {
 public:
  explicit JsonScanner(std::string_view text) : s_(text) {}

  enum class Fail : std::uint8_t { None, Syntax, Truncated, Depth };

  void skip_ws() {
    while (i_ < s_.size() && (s_[i_] == ' ' || s_[i_] == '\n' || s_[i_] == '\r' || s_[i_] == '\t'))
      ++i_;
  }
  bool at_end() {
    skip_ws();
    return i_ >= s_.size();
  }
  // Next non-space character (0 at end of input) without consuming it.
  char peek() {
    skip_ws();
    return i_ < s_.size() ? s_[i_] : '\0';
  }
  // The functions below return false on a syntax error (see fail(), pos()).
  bool consume(char c);  // next non-space character is c
  // Whether the text after any spaces starts with `w` (consumes nothing, never fails).
  bool lookahead(std::string_view w) {
    skip_ws();
    return s_.substr(i_, w.size()) == w;
  }
  // A string; `raw` is its text between the quotes, escapes not decoded.
  bool string(std::string_view& raw, bool& escaped);
  // The common object key: exactly `"k":` at the scanner, k of 1 to 7 printable ASCII
  // characters and no backslash, is consumed and k returned; anything else consumes nothing and
  // returns false (then read it with string() and consume(':')).
  bool short_key(std::string_view& key);
  bool number(JsonNumber& n);
  // The hot path of marker coordinates: exactly `[x,y,z]` at the scanner (no spaces, no
  // exponents, at most 19 significant digits each) is consumed into xyz; anything else
  // consumes nothing and returns false (then read it token by token).
  bool plain_vec3(double (&xyz)[3]);
  // The common member of a marker object: exactly `"k":[x,y,z]` (short_key, plain_vec3) or
  // `"k":null` (then `null` is set), and then ',' (returns 1) or '}' (returns 2), all
  // consumed; anything else consumes nothing and returns 0.
  int vec3_member(std::string_view& key, double (&xyz)[3], bool& null);
  bool literal(std::string_view word);  // `null`, `true`, `false`
  bool nonfinite_literal();             // the non-standard NaN, Infinity, -Infinity
  bool skip_value(int depth = 0);

  Fail fail() const { return fail_; }
  std::size_t pos() const { return i_; }
  // "truncated JSON at byte N" / "bad JSON at byte N" / "JSON nested too deeply".
  std::string error_text() const;

 private:
  bool plain_vec3_by_number(double (&xyz)[3]);  // plain_vec3 one number at a time
  bool error(Fail f) {
    if (fail_ == Fail::None) fail_ = f;
    return false;
  }
  bool syntax() { return error(i_ >= s_.size() ? Fail::Truncated : Fail::Syntax); }

  std::string_view s_;
  std::size_t i_ = 0;
  Fail fail_ = Fail::None;
};

// Decodes the escapes of a JSON string's raw text (already validated by the scanner).
std::string unescape_json(std::string_view raw);

}  // namespace pigstream::protocol::detail
