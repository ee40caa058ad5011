#include "json_scan.hpp"

#include <array>
#include <bit>
#include <charconv>
#include <cstring>
#include <limits>
#include <optional>

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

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

bool JsonScanner::short_key(std::string_view& key) {
  if (s_.size() - i_ < 10 || s_[i_] != '"') return false;
  std::uint64_t w = 0;  // the eight bytes after the quote, the first in the low byte
  std::memcpy(&w, s_.data() + i_ + 1, 8);
  if constexpr (std::endian::native != std::endian::little) return false;
  constexpr std::uint64_t kOnes = 0x0101010101010101, kHigh = 0x8080808080808080;
  const std::uint64_t x = w ^ (kOnes * '"');
  const std::uint64_t quotes = (x - kOnes) & ~x & kHigh;  // the lowest one is exact
  if (quotes == 0) return false;
  const int n = __builtin_ctzll(quotes) / 8;  // the key's length
  if (n == 0 || s_[i_ + 2 + static_cast<std::size_t>(n)] != ':') return false;
  const std::uint64_t mine = kHigh & (~std::uint64_t{0} >> (64 - 8 * n));
  const std::uint64_t below_space = ~((w | kHigh) - kOnes * 0x20);
  const std::uint64_t y = w ^ (kOnes * '\\');
  const std::uint64_t backslash = ~((((y & ~kHigh) + ~kHigh) | y));
  if (((w | below_space | backslash) & mine) != 0) return false;  // non-ASCII, control, escape
  key = s_.substr(i_ + 1, static_cast<std::size_t>(n));
  i_ += static_cast<std::size_t>(n) + 3;
  return true;
}

namespace {

__extension__ using u128 = unsigned __int128;

constexpr std::uint64_t pow10_u64(int k) { return k == 0 ? 1 : 10 * pow10_u64(k - 1); }
constexpr std::uint64_t kPow10[20] = {pow10_u64(0),  pow10_u64(1),  pow10_u64(2),  pow10_u64(3),
                                      pow10_u64(4),  pow10_u64(5),  pow10_u64(6),  pow10_u64(7),
                                      pow10_u64(8),  pow10_u64(9),  pow10_u64(10), pow10_u64(11),
                                      pow10_u64(12), pow10_u64(13), pow10_u64(14), pow10_u64(15),
                                      pow10_u64(16), pow10_u64(17), pow10_u64(18), pow10_u64(19)};
constexpr double kPow10Double[23] = {1e0,  1e1,  1e2,  1e3,  1e4,  1e5,  1e6,  1e7,
                                     1e8,  1e9,  1e10, 1e11, 1e12, 1e13, 1e14, 1e15,
                                     1e16, 1e17, 1e18, 1e19, 1e20, 1e21, 1e22};

// 10^k shifted left until its top bit is set, and its reciprocal floor((2^128 - 1) / d) - 2^64
// (Moller and Granlund, "Improved division by invariant integers", IEEE Trans. Computers
// 60(2), 2011): a 128-by-64-bit division by d is then two multiplications, no divide
// instruction and no call to libgcc's __udivti3.
struct Reciprocal {
  std::uint64_t d = 0;
  std::uint64_t v = 0;
  std::uint64_t exponent = 0;  // 1021 + shift, for nearest_quotient_bits
};
constexpr Reciprocal reciprocal_of(std::uint64_t pow10) {
  int shift = 0;
  while (((pow10 << shift) >> 63) == 0) ++shift;
  Reciprocal r;
  r.d = pow10 << shift;
  r.v = static_cast<std::uint64_t>(~u128{0} / r.d);  // the 2^64 bit is dropped
  r.exponent = static_cast<std::uint64_t>(1021 + shift);
  return r;
}
constexpr Reciprocal kReciprocal[20] = {
    reciprocal_of(kPow10[0]),  reciprocal_of(kPow10[1]),  reciprocal_of(kPow10[2]),
    reciprocal_of(kPow10[3]),  reciprocal_of(kPow10[4]),  reciprocal_of(kPow10[5]),
    reciprocal_of(kPow10[6]),  reciprocal_of(kPow10[7]),  reciprocal_of(kPow10[8]),
    reciprocal_of(kPow10[9]),  reciprocal_of(kPow10[10]), reciprocal_of(kPow10[11]),
    reciprocal_of(kPow10[12]), reciprocal_of(kPow10[13]), reciprocal_of(kPow10[14]),
    reciprocal_of(kPow10[15]), reciprocal_of(kPow10[16]), reciprocal_of(kPow10[17]),
    reciprocal_of(kPow10[18]), reciprocal_of(kPow10[19])};

// The bits of the double nearest m / 10^k (ties to even) for 0 <= k <= 19, with the sign
// bit of `negative`; exact integer arithmetic, and no branch on the value but a rare one. With
// m shifted to `top` (top bit set) and d = 10^k * 2^shift, the numerator top * 2^(64 - ge),
// ge = top >= d, has a quotient Q by d in [2^63, 2^64): m / 10^k scaled by
// 2^(z + 64 - ge - shift). Of Q's 64 bits 53 are kept, rounded to nearest: (Q + 2^10) >> 11,
// except when Q's low 11 bits are 0x400 exactly (a tie if the remainder is 0, else up).
// Moller and Granlund's algorithm 4 (its condition u1 < d holds by the choice of ge) first
// has a candidate c with Q in {c - 1, c, c + 1}, and (c + 2^10) >> 11 is (Q + 2^10) >> 11
// unless c's low 11 bits are 0x3FF, 0x400 or 0x401: only then are Q and its remainder
// computed exactly. m = 0 gives +-0.
[[gnu::always_inline]] inline std::uint64_t nearest_quotient_bits(std::uint64_t m, int k,
                                                                  bool negative) {
  const Reciprocal& r = kReciprocal[k];
  const int z = __builtin_clzll(m | 1);
  const std::uint64_t top = m << z;
  const std::uint64_t ge = top >= r.d;
  const std::uint64_t u1 = top >> ge, u0 = (top & ge) << 63;
  const u128 p = static_cast<u128>(r.v) * u1;
  const std::uint64_t p_low = static_cast<std::uint64_t>(p) + u0;
  // c modulo 2^64; c itself is at most 2^64 (Q < 2^64), and from 2^64 - 2^10 on, c + 2^10
  // reaches 2^64: then, and only then, s = c + 2^10 modulo 2^64 is at most 2^10 and the
  // mantissa is 2^53.
  std::uint64_t q = static_cast<std::uint64_t>(p >> 64) + u1 + (p_low < u0) + 1;
  const std::uint64_t s = q + 0x400;
  std::uint64_t mant = (s >> 11) | (static_cast<std::uint64_t>(s <= 0x400) << 53);
  if (((q - 0x3FF) & 0x7FF) < 3) [[unlikely]] {
    std::uint64_t rem = u0 - q * r.d;
    if (rem > p_low) {
      --q;
      rem += r.d;
    }
    if (rem >= r.d) {
      ++q;
      rem -= r.d;
    }
    const bool up = ((q >> 10) & 1) && ((q & 0xBFF) != 0 || rem != 0);
    mant = (q >> 11) + up;
  }
  // The value is mant * 2^(11 - z - 64 + ge + shift), mant in [2^52, 2^53]: its bit 52 adds
  // one to the biased exponent, and bit 53 (a rounding carry) another, which is right (the
  // mantissa field is then 0).
  const std::uint64_t bits = ((r.exponent - static_cast<std::uint64_t>(z) + ge) << 52) + mant;
  return (bits & -static_cast<std::uint64_t>(m != 0)) |
         (static_cast<std::uint64_t>(negative) << 63);
}

double from_bits(std::uint64_t bits) {
  double v = 0;
  std::memcpy(&v, &bits, sizeof v);
  return v;
}

// The double nearest m * 10^-k when it can be had without a general algorithm (nullopt
// otherwise); m < 10^19 holds every significant digit of the literal.
[[gnu::always_inline]] inline std::optional<double> exact_decimal(std::uint64_t m, long k) {
  if (m == 0) return 0.0;
  if (k == 0) return static_cast<double>(m);  // one correctly rounded conversion
  if (k < 0) {
    std::uint64_t product = 0;
    if (k < -19 || __builtin_mul_overflow(m, kPow10[-k], &product)) return std::nullopt;
    return static_cast<double>(product);
  }
  if (m <= (std::uint64_t{1} << 53)) {
    // Both exact doubles: one correctly rounded division (Clinger's fast path).
    if (k <= 22) return static_cast<double>(m) / kPow10Double[k];
    return std::nullopt;
  }
  if (k <= 19) return from_bits(nearest_quotient_bits(m, static_cast<int>(k), false));
  return std::nullopt;
}

// The value of eight decimal digits, one a byte, the first in the low byte (fast_float's
// technique; leading zero bytes are leading zeros).
inline std::uint64_t eight_digits(std::uint64_t w) {
  w = (w * 10) + (w >> 8);  // pairs
  return (((w & 0x000000FF000000FF) * 0x000F424000000064) +
          (((w >> 16) & 0x000000FF000000FF) * 0x0000271000000001)) >>
         32;
}

// Appends the decimal digits at p to m (modulo 2^64), eight at a time while there are
// eight (fast_float's technique); returns the end of the digits.
inline const char* read_digits(const char* p, const char* end, std::uint64_t& m_io) {
  std::uint64_t m = m_io;  // in a register: stores through m_io could alias the text
  if constexpr (std::endian::native == std::endian::little) {
    while (end - p >= 8) {
      std::uint64_t w = 0;
      std::memcpy(&w, p, 8);
      constexpr std::uint64_t kHigh = 0xF0F0F0F0F0F0F0F0;
      if (((w & kHigh) | (((w + 0x0606060606060606) & kHigh) >> 4)) != 0x3333333333333333) break;
      m = m * 100000000 + eight_digits(w - 0x3030303030303030);
      p += 8;
    }
    if (end - p >= 4) {  // then four
      std::uint32_t w = 0;
      std::memcpy(&w, p, 4);
      constexpr std::uint32_t kHigh = 0xF0F0F0F0;
      if (((w & kHigh) | (((w + 0x06060606) & kHigh) >> 4)) == 0x33333333) {
        w -= 0x30303030;
        w = (w * 10) + (w >> 8);  // pairs in bytes 0 and 2
        m = m * 10000 + (w & 0xFF) * 100 + ((w >> 16) & 0xFF);
        p += 4;
      }
    }
  }
  while (p < end) {
    const auto d = static_cast<unsigned>(static_cast<unsigned char>(*p)) - '0';
    if (d > 9) break;
    m = m * 10 + d;
    ++p;
  }
  m_io = m;
  return p;
}

// The part of a number literal before any exponent: -?(0|[1-9][0-9]*)(\.[0-9]+)?
struct Mantissa {
  std::uint64_t m = 0;  // the digits (exact while there are at most 19 significant ones)
  long significant = 0;
  long fraction_digits = 0;
  bool negative = false;
  bool integer = true;  // no fraction
  const char* int_end = nullptr;
};

// Reads the mantissa at p into `out` and returns its end; on a syntax error returns where
// it was found and sets `ok` to false.
[[gnu::always_inline]] inline const char* read_mantissa(const char* p, const char* end,
                                                        Mantissa& out, bool& ok) {
  ok = false;
  out.negative = p < end && *p == '-';
  if (out.negative) ++p;
  if (p >= end) return p;
  if (*p == '0') {
    ++p;
  } else if (is_digit(*p)) {
    const char* const digits = p;
    p = read_digits(p, end, out.m);
    out.significant = p - digits;
  } else {
    return p;
  }
  out.int_end = p;
  if (p < end && *p == '.') {
    out.integer = false;
    ++p;
    if (p >= end || !is_digit(*p)) return p;
    const char* const fraction = p;
    const char* digits = p;
    if (out.significant == 0) {
      while (digits < end && *digits == '0') ++digits;  // leading zeros of 0.000123
    }
    p = read_digits(digits, end, out.m);
    out.significant += p - digits;
    out.fraction_digits = p - fraction;
  }
  ok = true;
  return p;
}

// A number without exponent that exact_decimal converts, directly followed by `stop`:
// its value in v and the end after `stop`; nullptr otherwise.
const char* plain_number(const char* p, const char* end, char stop, double& v) {
  Mantissa mt;
  bool ok = false;
  p = read_mantissa(p, end, mt, ok);
  if (!ok || p >= end || *p != stop || mt.significant > 19) return nullptr;
  const auto x = exact_decimal(mt.m, mt.fraction_digits);
  if (!x) return nullptr;
  v = mt.negative ? -*x : *x;
  return p + 1;
}

// The eight bytes at p, the first in the low byte.
inline std::uint64_t load8(const char* p) {
  std::uint64_t w = 0;
  std::memcpy(&w, p, 8);
  return w;
}

// Keeps the last n of eight bytes (0 <= n <= 8) as digit values.
constexpr std::uint64_t last_digits_mask(int n) {
  return n == 0 ? 0 : (0x0F0F0F0F0F0F0F0F & (~std::uint64_t{0} << (8 * (8 - n))));
}
constexpr std::uint64_t kLastDigits[9] = {
    last_digits_mask(0), last_digits_mask(1), last_digits_mask(2),
    last_digits_mask(3), last_digits_mask(4), last_digits_mask(5),
    last_digits_mask(6), last_digits_mask(7), last_digits_mask(8)};

#if defined(__SSE2__) && defined(__x86_64__)
constexpr bool kWindowVectors = true;
// For the 64 bytes at p: bit i of `digits` set when p[i] is a decimal digit, of `stops` when
// it is ',' or ']'.
struct WindowMasks {
  std::uint64_t digits = 0, stops = 0;
};
inline WindowMasks window_masks(const char* p) {
  WindowMasks w;
  for (int i = 0; i < 4; ++i) {
    const __m128i c = _mm_loadu_si128(reinterpret_cast<const __m128i*>(p + 16 * i));
    const __m128i d = _mm_sub_epi8(c, _mm_set1_epi8('0'));
    const __m128i digit = _mm_cmpeq_epi8(_mm_min_epu8(d, _mm_set1_epi8(9)), d);
    const __m128i stop =
        _mm_or_si128(_mm_cmpeq_epi8(c, _mm_set1_epi8(',')), _mm_cmpeq_epi8(c, _mm_set1_epi8(']')));
    w.digits |= static_cast<std::uint64_t>(static_cast<std::uint32_t>(_mm_movemask_epi8(digit)))
                << (16 * i);
    w.stops |= static_cast<std::uint64_t>(static_cast<std::uint32_t>(_mm_movemask_epi8(stop)))
               << (16 * i);
  }
  return w;
}
// Keeps the last n of sixteen bytes (0 <= n <= 16) as digit values.
struct Tail16 {
  alignas(16) unsigned char b[16] = {};
};
constexpr Tail16 tail16(int n) {
  Tail16 t;
  for (int i = 16 - n; i < 16; ++i) t.b[i] = 0x0F;
  return t;
}
constexpr Tail16 kTail16[17] = {tail16(0),  tail16(1),  tail16(2),  tail16(3),  tail16(4),
                                tail16(5),  tail16(6),  tail16(7),  tail16(8),  tail16(9),
                                tail16(10), tail16(11), tail16(12), tail16(13), tail16(14),
                                tail16(15), tail16(16)};

// Bit g of kShapes[w] set when w digits before any point and g bytes from the point on (0: no
// point; else the point and g - 1 digits) are the form window_number_bits reads.
constexpr std::uint64_t shapes(int whole) {
  std::uint64_t bits = 0;
  for (int g = 0; g < 64; ++g) {
    const bool ok = whole >= 1 && whole <= 8 && (g == 0 || (g >= 2 && g <= 17 && whole + g <= 20));
    bits |= static_cast<std::uint64_t>(ok) << g;
  }
  return bits;
}
constexpr auto kShapes = [] {
  std::array<std::uint64_t, 64> t{};
  for (int w = 0; w < 64; ++w) t[static_cast<std::size_t>(w)] = shapes(w);
  return t;
}();

// One number of window_vec3 from p[b] to the stop at p[e]: the form
// -?(0|[1-9][0-9]{0,7})(\.[0-9]{1,16})? of at most 19 digits. Sets `bad` when it is not that
// (the value is then meaningless, but every table index stays in range).
[[gnu::always_inline]] inline std::uint64_t window_number_bits(const char* p, std::uint64_t digits,
                                                               int b, int e, bool& bad) {
  const bool negative = p[b] == '-';
  const int at = b + negative;  // <= e, as p[e] is a stop
  const std::uint64_t non_digit = ~digits >> at;
  const int whole = __builtin_ctzll(non_digit);  // digits before any point, < 64
  const bool point = p[at + whole] == '.';
  const int after = (__builtin_ctzll(((non_digit >> whole) >> 1) | (std::uint64_t{1} << 63)) + 1) &
                    -static_cast<int>(point);  // the point and the digits after it
  bad |= !((kShapes[static_cast<std::size_t>(whole)] >> after) & 1) | (at + whole + after != e) |
         ((whole > 1) & (p[at] == '0'));
  const int fraction = after - point < 16 ? after - point : 16;
  const int integer_digits = whole < 8 ? whole : 8;
  // Digit values: the integer's in the last `whole` of eight bytes, the fraction's in the last
  // `fraction` of sixteen; pairs, fours, then eights by multiply-adds of 16-bit lanes.
  const __m128i zero = _mm_setzero_si128();
  const __m128i ten = _mm_set1_epi32(0x0001000A), hundred = _mm_set1_epi32(0x00010064),
                ten_thousand = _mm_set1_epi32(0x00012710);  // (10, 1) (100, 1) (10000, 1)
  const __m128i f =
      _mm_and_si128(_mm_loadu_si128(reinterpret_cast<const __m128i*>(p + e - 16)),
                    _mm_load_si128(reinterpret_cast<const __m128i*>(kTail16[fraction].b)));
  const auto i =
      static_cast<long long>(load8(p + at + integer_digits - 8) & kLastDigits[integer_digits]);
  const __m128i i2 = _mm_madd_epi16(_mm_unpacklo_epi8(_mm_cvtsi64_si128(i), zero), ten);
  const __m128i f4 =
      _mm_madd_epi16(_mm_packs_epi32(_mm_madd_epi16(_mm_unpacklo_epi8(f, zero), ten),
                                     _mm_madd_epi16(_mm_unpackhi_epi8(f, zero), ten)),
                     hundred);
  const __m128i i4 = _mm_madd_epi16(_mm_packs_epi32(i2, i2), hundred);
  const __m128i eights = _mm_madd_epi16(_mm_packs_epi32(f4, i4), ten_thousand);
  const auto fraction_eights = static_cast<std::uint64_t>(_mm_cvtsi128_si64(eights));
  const auto integer = static_cast<std::uint64_t>(
      static_cast<std::uint32_t>(_mm_cvtsi128_si32(_mm_unpackhi_epi64(eights, eights))));
  const std::uint64_t m = integer * kPow10[fraction] + (fraction_eights & 0xFFFFFFFF) * 100000000 +
                          (fraction_eights >> 32);
  return nearest_quotient_bits(m, fraction, negative);
}

// The common vector `[x,y,z]` at p (p[0] == '['), within 64 bytes, read without a loop and
// without a branch on the digits: the masks of digits and stops (',' ']') in the 64 bytes give
// where each number ends, so the three are converted side by side. Needs 16 readable bytes
// before p and 64 from p. Returns the end after ']' and sets xyz, or returns nullptr (then
// the numbers are read one by one, or rejected, by the general path).
[[gnu::always_inline]] inline const char* window_vec3(const char* p, double (&xyz)[3]) {
  const WindowMasks w = window_masks(p);
  const std::uint64_t s0 = w.stops, s1 = s0 & (s0 - 1), s2 = s1 & (s1 - 1);
  if (s2 == 0) return nullptr;  // fewer than three stops
  const int e0 = __builtin_ctzll(s0), e1 = __builtin_ctzll(s1), e2 = __builtin_ctzll(s2);
  bool bad = (p[e0] != ',') | (p[e1] != ',') | (p[e2] != ']');
  const std::uint64_t x = window_number_bits(p, w.digits, 1, e0, bad);
  const std::uint64_t y = window_number_bits(p, w.digits, e0 + 1, e1, bad);
  const std::uint64_t z = window_number_bits(p, w.digits, e1 + 1, e2, bad);
  if (bad) return nullptr;
  xyz[0] = from_bits(x);
  xyz[1] = from_bits(y);
  xyz[2] = from_bits(z);
  return p + e2 + 1;
}

#else
constexpr bool kWindowVectors = false;
inline const char* window_vec3(const char*, double (&)[3]) { return nullptr; }
#endif

}  // namespace

bool JsonScanner::plain_vec3(double (&xyz)[3]) {
  const char* const text = s_.data();
  const char* const end = text + s_.size();
  const char* p = text + i_;
  if (p >= end || *p != '[') return false;
  if (kWindowVectors && p - text >= 16) {
    const char* window = p;
    char copy[16 + 64];
    if (end - p < 64) [[unlikely]] {      // near the end of the text: a copy padded with zeros
      std::memset(copy, 0, sizeof copy);  // (neither digit nor stop)
      std::memcpy(copy, p - 16, static_cast<std::size_t>(end - p) + 16);
      window = copy + 16;
    }
    if (const char* next = window_vec3(window, xyz)) {
      i_ = static_cast<std::size_t>(p - text + (next - window));
      return true;
    }
  }
  return plain_vec3_by_number(xyz);
}

bool JsonScanner::plain_vec3_by_number(double (&xyz)[3]) {
  const char* const text = s_.data();
  const char* const end = text + s_.size();
  const char* p = text + i_ + 1;
  for (int k = 0; k < 3; ++k) {
    p = plain_number(p, end, k < 2 ? ',' : ']', xyz[k]);
    if (!p) return false;
  }
  i_ = static_cast<std::size_t>(p - text);
  return true;
}

int JsonScanner::vec3_member(std::string_view& key, double (&xyz)[3], bool& null) {
  const std::size_t start = i_;
  if (!short_key(key)) return 0;
  null = i_ < s_.size() && s_[i_] == 'n' && s_.compare(i_, 4, "null") == 0;
  if (null) i_ += 4;
  if ((null || plain_vec3(xyz)) && i_ < s_.size()) {
    const char c = s_[i_];
    if (c == ',' || c == '}') {
      ++i_;
      return c == ',' ? 1 : 2;
    }
  }
  i_ = start;
  return 0;
}

// One pass: validates the literal (RFC 8259) and gathers its digits; literals of up to 19
// significant digits and small exponents (every coordinate a bridge or pigstream writes)
// are converted exactly here, the rest by std::from_chars.
bool JsonScanner::number(JsonNumber& n) {
  skip_ws();
  const char* const text = s_.data();
  const char* const end = text + s_.size();
  const char* const first = text + i_;
  bool ok = false;
  Mantissa mt;
  const char* p = read_mantissa(first, end, mt, ok);
  const auto fail = [&] {
    i_ = static_cast<std::size_t>(p - text);
    return syntax();
  };
  if (!ok) return fail();
  const bool negative = mt.negative;
  const long significant = mt.significant;
  const char* const int_end = mt.int_end;
  n.integer = mt.integer;
  long exponent = 0;
  if (p < end && (*p == 'e' || *p == 'E')) {
    n.integer = false;
    ++p;
    bool neg = false;
    if (p < end && (*p == '+' || *p == '-')) neg = *p++ == '-';
    if (p >= end || !is_digit(*p)) return fail();
    while (p < end && is_digit(*p)) {
      if (exponent < 100000) exponent = exponent * 10 + (*p - '0');
      ++p;
    }
    if (neg) exponent = -exponent;
  }
  i_ = static_cast<std::size_t>(p - text);
  const char* const last = p;
  std::optional<double> fast;
  if (significant <= 19) fast = exact_decimal(mt.m, mt.fraction_digits - exponent);
  if (fast) {
    n.value = negative ? -*fast : *fast;
  } else {
    auto [q, ec] = std::from_chars(first, last, n.value);
    if (ec == std::errc::result_out_of_range) {
      // Overflow to +-inf, underflow to +-0: decided by the literal's decimal magnitude.
      long digits = 0;
      bool leading = true;
      for (const char* c = first + negative; c < int_end; ++c) {
        if (leading && *c == '0') continue;
        leading = false;
        ++digits;
      }
      const double mag = (digits + exponent > 0) ? std::numeric_limits<double>::infinity() : 0.0;
      n.value = negative ? -mag : mag;
    } else if (ec != std::errc() || q != last) {
      return syntax();
    }
  }
  n.int_ok = false;
  if (n.integer) {
    if (significant <= 18) {
      n.as_int = negative ? -static_cast<std::int64_t>(mt.m) : static_cast<std::int64_t>(mt.m);
      n.int_ok = true;
    } else {
      auto [q, iec] = std::from_chars(first, last, n.as_int);
      n.int_ok = iec == std::errc() && q == last;
    }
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
