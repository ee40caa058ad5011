#include "json_scan.hpp"

#include <charconv>
#include <limits>

namespace pigstream::protocol::detail {
namespace {

constexpr int kMaxDepth = 32;

bool is_digit(char c) { return c >= '0' && c <= '9'; }

int hex_value(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  return -1;
}

void append_utf8(std::uint32_t cp, std::string& out) {
  if (cp < 0x80) {
    out.push_back(static_cast<char>(cp));
  } else if (cp < 0x800) {
    out.push_back(static_cast<char>(0xC0 | (cp >> 6)));
    out.push_back(static_cast<char>(0x80 | (cp & 0x3F)));
  } else if (cp < 0x10000) {
    out.push_back(static_cast<char>(0xE0 | (cp >> 12)));
    out.push_back(static_cast<char>(0x80 | ((cp >> 6) & 0x3F)));
    out.push_back(static_cast<char>(0x80 | (cp & 0x3F)));
  } else {
    out.push_back(static_cast<char>(0xF0 | (cp >> 18)));
    out.push_back(static_cast<char>(0x80 | ((cp >> 12) & 0x3F)));
    out.push_back(static_cast<char>(0x80 | ((cp >> 6) & 0x3F)));
    out.push_back(static_cast<char>(0x80 | (cp & 0x3F)));
  }
}

// Length of the well-formed UTF-8 sequence at the start of `s` (RFC 3629: no overlong
// forms, no surrogates, at most U+10FFFF); 0 when it is not one.
std::size_t utf8_sequence(std::string_view s) {
  const auto b = [&](std::size_t k) { return static_cast<unsigned char>(s[k]); };
  const unsigned char c = b(0);
  std::size_t len = 0;
  unsigned char lo = 0x80, hi = 0xBF;  // range of the second byte
  if (c >= 0xC2 && c <= 0xDF) {
    len = 2;
  } else if (c >= 0xE0 && c <= 0xEF) {
    len = 3;
    if (c == 0xE0) lo = 0xA0;
    if (c == 0xED) hi = 0x9F;
  } else if (c >= 0xF0 && c <= 0xF4) {
    len = 4;
    if (c == 0xF0) lo = 0x90;
    if (c == 0xF4) hi = 0x8F;
  } else {
    return 0;
  }
  if (s.size() < len) return 0;
  if (b(1) < lo || b(1) > hi) return 0;
  for (std::size_t k = 2; k < len; ++k) {
    if (b(k) < 0x80 || b(k) > 0xBF) return 0;
  }
  return len;
}

}  // namespace

bool JsonScanner::consume(char c) {
  skip_ws();
  if (i_ < s_.size() && s_[i_] == c) {
    ++i_;
    return true;
  }
  return syntax();
}

bool JsonScanner::string(std::string_view& raw, bool& escaped) {
  if (!consume('"')) return false;
  const std::size_t start = i_;
  escaped = false;
  while (i_ < s_.size()) {
    const auto c = static_cast<unsigned char>(s_[i_]);
    if (c == '"') {
      raw = s_.substr(start, i_ - start);
      ++i_;
      return true;
    }
    if (c < 0x20) return syntax();
    if (c >= 0x80) {
      const std::size_t len = utf8_sequence(s_.substr(i_));
      if (len == 0) return syntax();
      i_ += len;
      continue;
    }
    if (c == '\\') {
      escaped = true;
      if (++i_ >= s_.size()) return syntax();
      const char e = s_[i_];
      if (e == 'u') {
        for (int k = 0; k < 4; ++k) {
          if (++i_ >= s_.size()) return syntax();
          if (hex_value(s_[i_]) < 0) return syntax();
        }
      } else if (e != '"' && e != '\\' && e != '/' && e != 'b' && e != 'f' && e != 'n' &&
                 e != 'r' && e != 't') {
        return syntax();
      }
    }
    ++i_;
  }
  return syntax();
}

bool JsonScanner::number(JsonNumber& n) {
  skip_ws();
  const std::size_t start = i_;
  if (i_ < s_.size() && s_[i_] == '-') ++i_;
  if (i_ >= s_.size()) return syntax();
  if (s_[i_] == '0') {
    ++i_;
  } else if (is_digit(s_[i_])) {
    while (i_ < s_.size() && is_digit(s_[i_])) ++i_;
  } else {
    return syntax();
  }
  const std::size_t int_end = i_;
  n.integer = true;
  if (i_ < s_.size() && s_[i_] == '.') {
    n.integer = false;
    ++i_;
    if (i_ >= s_.size() || !is_digit(s_[i_])) return syntax();
    while (i_ < s_.size() && is_digit(s_[i_])) ++i_;
  }
  long exponent = 0;
  if (i_ < s_.size() && (s_[i_] == 'e' || s_[i_] == 'E')) {
    n.integer = false;
    ++i_;
    bool neg = false;
    if (i_ < s_.size() && (s_[i_] == '+' || s_[i_] == '-')) neg = s_[i_++] == '-';
    if (i_ >= s_.size() || !is_digit(s_[i_])) return syntax();
    while (i_ < s_.size() && is_digit(s_[i_])) {
      if (exponent < 100000) exponent = exponent * 10 + (s_[i_] - '0');
      ++i_;
    }
    if (neg) exponent = -exponent;
  }
  const char* first = s_.data() + start;
  const char* last = s_.data() + i_;
  auto [p, ec] = std::from_chars(first, last, n.value);
  if (ec == std::errc::result_out_of_range) {
    // Overflow to +-inf, underflow to +-0: decided by the literal's decimal magnitude.
    long digits = 0;
    bool leading = true;
    for (const char* c = first + (*first == '-'); c < s_.data() + int_end; ++c) {
      if (leading && *c == '0') continue;
      leading = false;
      ++digits;
    }
    const bool neg = *first == '-';
    const double mag = (digits + exponent > 0) ? std::numeric_limits<double>::infinity() : 0.0;
    n.value = neg ? -mag : mag;
  } else if (ec != std::errc() || p != last) {
    return syntax();
  }
  n.int_ok = false;
  if (n.integer) {
    auto [q, iec] = std::from_chars(first, last, n.as_int);
    n.int_ok = iec == std::errc() && q == last;
  }
  return true;
}

bool JsonScanner::literal(std::string_view word) {
  skip_ws();
  if (s_.substr(i_, word.size()) == word) {
    i_ += word.size();
    return true;
  }
  // A prefix of the word at the end of input is a truncation, anything else a syntax error.
  if (s_.size() - i_ < word.size() && word.substr(0, s_.size() - i_) == s_.substr(i_)) {
    i_ = s_.size();
  }
  return syntax();
}

bool JsonScanner::nonfinite_literal() {
  skip_ws();
  for (std::string_view w : {"NaN", "Infinity", "-Infinity"}) {
    if (s_.substr(i_, w.size()) == w) {
      i_ += w.size();
      return true;
    }
  }
  return syntax();
}

bool JsonScanner::skip_value(int depth) {
  if (depth > kMaxDepth) return error(Fail::Depth);
  const char c = peek();
  switch (c) {
    case '{': {
      ++i_;
      if (peek() == '}') {
        ++i_;
        return true;
      }
      while (true) {
        std::string_view key;
        bool esc = false;
        if (!string(key, esc) || !consume(':') || !skip_value(depth + 1)) return false;
        if (peek() == ',') {
          ++i_;
          continue;
        }
        return consume('}');
      }
    }
    case '[': {
      ++i_;
      if (peek() == ']') {
        ++i_;
        return true;
      }
      while (true) {
        if (!skip_value(depth + 1)) return false;
        if (peek() == ',') {
          ++i_;
          continue;
        }
        return consume(']');
      }
    }
    case '"': {
      std::string_view raw;
      bool esc = false;
      return string(raw, esc);
    }
    case 't':
      return literal("true");
    case 'f':
      return literal("false");
    case 'n':
      return literal("null");
    default: {
      JsonNumber n;
      return number(n);
    }
  }
}

std::string JsonScanner::error_text() const {
  switch (fail_) {
    case Fail::Truncated:
      return "truncated JSON at byte " + std::to_string(i_);
    case Fail::Depth:
      return "JSON nested deeper than " + std::to_string(kMaxDepth) + " levels";
    case Fail::Syntax:
    case Fail::None:
      break;
  }
  return "bad JSON at byte " + std::to_string(i_);
}

std::string unescape_json(std::string_view raw) {
  std::string out;
  out.reserve(raw.size());
  for (std::size_t i = 0; i < raw.size(); ++i) {
    if (raw[i] != '\\' || i + 1 >= raw.size()) {
      out.push_back(raw[i]);
      continue;
    }
    const char e = raw[++i];
    switch (e) {
      case 'b':
        out.push_back('\b');
        break;
      case 'f':
        out.push_back('\f');
        break;
      case 'n':
        out.push_back('\n');
        break;
      case 'r':
        out.push_back('\r');
        break;
      case 't':
        out.push_back('\t');
        break;
      case 'u': {
        std::uint32_t cp = 0;
        for (int k = 0; k < 4 && i + 1 < raw.size(); ++k) {
          cp = cp * 16 + static_cast<std::uint32_t>(hex_value(raw[++i]));
        }
        // A surrogate pair makes one code point; a lone surrogate becomes U+FFFD.
        if (cp >= 0xD800 && cp < 0xDC00 && i + 6 < raw.size() && raw[i + 1] == '\\' &&
            raw[i + 2] == 'u') {
          std::uint32_t lo = 0;
          for (int k = 0; k < 4; ++k)
            lo = lo * 16 + static_cast<std::uint32_t>(hex_value(raw[i + 3 + k]));
          if (lo >= 0xDC00 && lo < 0xE000) {
            cp = 0x10000 + ((cp - 0xD800) << 10) + (lo - 0xDC00);
            i += 6;
          }
        }
        if (cp >= 0xD800 && cp < 0xE000) cp = 0xFFFD;
        append_utf8(cp, out);
        break;
      }
      default:
        out.push_back(e);
        break;  // " \ /
    }
  }
  return out;
}

}  // namespace pigstream::protocol::detail
