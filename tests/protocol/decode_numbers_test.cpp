// decode_markers' coordinates against std::from_chars, bit for bit, by the million: the
// literals senders write (float32 values widened to double, shortest form), random decimals
// of every digit count with signs, leading zeros and exponents, exact ties between two
// doubles and their neighbours; each in every position of a datagram (the vector read in one
// pass from the text, the last one near the end of the text, the general path). And
// malformed numbers: rejected as bad JSON exactly when nlohmann_json rejects the text.
#include "pigstream/protocol/labels.hpp"
#include "pigstream/protocol/messages.hpp"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <cctype>
#include <charconv>
#include <cmath>
#include <cstring>
#include <memory>
#include <random>
#include <string>
#include <vector>

namespace pigstream::protocol {
namespace {

__extension__ using u128 = unsigned __int128;

std::string shortest(double v) {
  char buf[64];
  return std::string(buf, std::to_chars(buf, buf + sizeof buf, v).ptr);
}

std::string decimal(u128 m) {
  std::string s;
  do {
    s.insert(s.begin(), static_cast<char>('0' + static_cast<int>(m % 10)));
    m /= 10;
  } while (m != 0);
  return s;
}

// m / 10^k written with k decimals (no exponent), a sign when `negative`.
std::string fixed(u128 m, int k, bool negative) {
  std::string digits = decimal(m);
  if (static_cast<int>(digits.size()) <= k) {
    digits.insert(0, static_cast<std::size_t>(k + 1) - digits.size(), '0');
  }
  if (k > 0) digits.insert(digits.size() - static_cast<std::size_t>(k), 1, '.');
  return (negative ? "-" : "") + digits;
}

// A float32 of random bits within [2^lo, 2^hi), widened to double, in the shortest form.
std::string float32_literal(std::mt19937_64& rng, int lo, int hi) {
  const int e = lo + static_cast<int>(rng() % static_cast<unsigned>(hi - lo));
  const auto mant = static_cast<std::uint32_t>(rng() & 0x7FFFFF);
  const std::uint32_t bits = (static_cast<std::uint32_t>(e + 127) << 23) | mant |
                             (static_cast<std::uint32_t>(rng() & 1) << 31);
  float f = 0;
  std::memcpy(&f, &bits, sizeof f);
  return shortest(static_cast<double>(f));
}

// Random digits: a sign, 0 to 19 digits before the point ("0" when none), 0 to 22 after it
// (runs of zeros likely), now and then an exponent.
std::string random_decimal(std::mt19937_64& rng) {
  std::string s = (rng() % 2) ? "-" : "";
  const std::size_t whole = rng() % 20, fraction = rng() % 23;
  if (whole == 0) {
    s += '0';
  } else {
    s += static_cast<char>('1' + rng() % 9);
    for (std::size_t i = 1; i < whole; ++i) s += static_cast<char>('0' + rng() % 10);
  }
  if (fraction > 0 || whole == 0) {
    s += '.';
    const std::size_t n = fraction ? fraction : 1;
    for (std::size_t i = 0; i < n; ++i) {
      s += static_cast<char>('0' + (rng() % 3 == 0 ? 0 : rng() % 10));
    }
  }
  if (rng() % 8 == 0) {
    s += (rng() % 2) ? "e" : "E";
    if (rng() % 3 == 0) s += (rng() % 2) ? "+" : "-";
    s += std::to_string(rng() % 30);
  }
  return s;
}

// A decimal of at most 19 digits exactly halfway between two doubles (the mantissa odd
// (2M + 1) * 2^j / 10^k, 54 bits), or one unit of its last digit beside it.
std::string tie_literal(std::mt19937_64& rng) {
  for (;;) {
    const int k = static_cast<int>(rng() % 4);
    const int j = -k + static_cast<int>(rng() % 8);
    const u128 odd = (u128{1} << 53) | (rng() & ((std::uint64_t{1} << 53) - 1)) | 1;
    u128 m = odd << (j + k);
    for (int i = 0; i < k; ++i) m *= 5;
    if (m >= static_cast<u128>(10000000000000000000ULL)) continue;
    const int nudge = static_cast<int>(rng() % 3) - 1;
    return fixed(m + static_cast<u128>(nudge + 1) - 1, k, rng() % 2);
  }
}

// The shortest form of a random double near a power of two (rounding may carry into the
// exponent), its last digit moved by one.
std::string near_power_of_two(std::mt19937_64& rng) {
  double x = std::ldexp(1.0, static_cast<int>(rng() % 40) - 10);
  for (std::uint64_t i = rng() % 4; i > 0; --i) x = std::nextafter(x, 0.0);
  std::string s = shortest(x);
  const std::size_t last = s.find_last_of("0123456789");
  const char d = s[last];
  if (rng() % 2 && d < '9') {
    s[last] = static_cast<char>(d + 1);
  } else if (d > '0') {
    s[last] = static_cast<char>(d - 1);
  }
  return s;
}

std::string any_literal(std::mt19937_64& rng) {
  switch (rng() % 8) {
    case 0:
    case 1:
    case 2:
      return float32_literal(rng, -1, 12);  // 0.5 .. 4096 mm, most of what bridges send
    case 3:
      return float32_literal(rng, -30, 40);
    case 4:
      return random_decimal(rng);
    case 5:
      return tie_literal(rng);
    case 6:
      return near_power_of_two(rng);
    default:
      return shortest(static_cast<double>(rng() % 2000000) / 1000.0 - 1000.0);
  }
}

// A datagram of all 24 markers with the given literals (72 of them), markers `null_at`
// (a multiple of 3 within range, or none) null.
std::string datagram(const std::vector<std::string>& literal, std::size_t null_at) {
  std::string s = R"({"type":"markers","subject":"Movement_trial","frame":695,"markers":{)";
  for (std::size_t i = 0; i < core::kMarkerCount; ++i) {
    if (i) s += ',';
    s += '"';
    s += core::name(static_cast<core::Marker>(i));
    s += "\":";
    if (3 * i == null_at) {
      s += "null";
    } else {
      s += '[' + literal[3 * i] + ',' + literal[3 * i + 1] + ',' + literal[3 * i + 2] + ']';
    }
  }
  return s + "}}";
}

TEST(DecodeNumbers, EveryCoordinateIsTheDoubleStdFromCharsReads) {
  std::mt19937_64 rng(20261222);
  std::vector<std::string> literal(3 * core::kMarkerCount);
  std::vector<double> expected(literal.size());
  MarkerMessage msg;
  std::size_t compared = 0;
  for (int n = 0; n < 40000; ++n) {
    for (std::size_t c = 0; c < literal.size(); ++c) {
      literal[c] = any_literal(rng);
      const char* first = literal[c].data();
      const auto [p, ec] = std::from_chars(first, first + literal[c].size(), expected[c]);
      ASSERT_EQ(p, first + literal[c].size()) << literal[c];
      if (ec == std::errc::result_out_of_range) {  // overflow and underflow: tested elsewhere
        literal[c] = "1";
        expected[c] = 1.0;
      }
    }
    const std::size_t null_at = 3 * (rng() % (2 * core::kMarkerCount));
    const std::string text = datagram(literal, null_at);
    ASSERT_TRUE(decode_markers(text, msg).ok()) << text;
    for (std::size_t i = 0; i < core::kMarkerCount; ++i) {
      const auto m = static_cast<core::Marker>(i);
      ASSERT_EQ(msg.frame.has(m), 3 * i != null_at) << text;
      if (3 * i == null_at) continue;
      for (int c = 0; c < 3; ++c) {
        const double got = msg.frame.at(m)[c];
        const double want = expected[3 * i + static_cast<std::size_t>(c)];
        ASSERT_EQ(std::memcmp(&got, &want, sizeof got), 0)
            << literal[3 * i + static_cast<std::size_t>(c)] << " read as " << shortest(got)
            << ", std::from_chars reads " << shortest(want) << " (marker " << i << ")";
        ++compared;
      }
    }
  }
  EXPECT_GT(compared, 2800000u);
}

TEST(DecodeNumbers, EveryDigitCountWithAndWithoutFractionAndSign) {
  std::mt19937_64 rng(5);
  MarkerMessage msg;
  std::vector<std::string> literal(3 * core::kMarkerCount, "0");
  for (int whole = 0; whole <= 20; ++whole) {
    for (int fraction = 0; fraction <= 20; ++fraction) {
      for (std::size_t c = 0; c < literal.size(); ++c) {
        std::string s = (rng() % 2) ? "-" : "";
        if (whole == 0) {
          s += '0';
        } else {
          s += static_cast<char>('1' + rng() % 9);
          for (int i = 1; i < whole; ++i) s += static_cast<char>('0' + rng() % 10);
        }
        if (fraction > 0) s += '.';
        for (int i = 0; i < fraction; ++i) s += static_cast<char>('0' + rng() % 10);
        literal[c] = s;
      }
      const std::string text = datagram(literal, literal.size());
      ASSERT_TRUE(decode_markers(text, msg).ok()) << text;
      for (std::size_t c = 0; c < literal.size(); ++c) {
        double want = 0;
        std::from_chars(literal[c].data(), literal[c].data() + literal[c].size(), want);
        const double got = msg.frame.at(static_cast<core::Marker>(c / 3))[static_cast<int>(c % 3)];
        ASSERT_EQ(std::memcmp(&got, &want, sizeof got), 0) << literal[c];
      }
    }
  }
}

// How decode_markers rejects a text that is not JSON: bad JSON, or, when two values in a
// marker's array lack the comma between them ([1,2,3 4], 01.5 read as 0 then 1.5), the shape
// error of an array that is not three numbers (the decoder skips the rest of such an array
// value by value).
bool not_json(const core::Status& e) {
  return !e.ok() && (error_kind(e) == ErrorKind::BadJson || error_kind(e) == ErrorKind::BadType);
}

// nlohmann_json's reading of a text into j: Json, NotJson, or Unknown when a number is too
// large for a double (nlohmann_json stops there, and decode_markers reads it as infinite).
enum class Reference { Json, NotJson, Unknown };
Reference reference(const std::string& text, nlohmann::json& j) {
  try {
    j = nlohmann::json::parse(text);
  } catch (const nlohmann::json::parse_error&) {
    return Reference::NotJson;
  } catch (const nlohmann::json::out_of_range&) {
    return Reference::Unknown;
  }
  return Reference::Json;
}

// Malformed and odd numbers in every position: bad JSON exactly when nlohmann_json says so;
// otherwise the coordinates are those nlohmann_json reads (strtod, correctly rounded; an
// integer literal as an integer, so -0 compares as 0).
TEST(DecodeNumbers, MalformedNumbersAreRejectedWhereverTheyAre) {
  const std::vector<std::string> odd = {
      "01.5", "-",    "1.",   ".5",   "1.5.2", "+1",  "1e",    "--1",  "0x10", "1.e5", "-.5",
      "00",   "-01",  "1-2",  "1.5-", "1..5",  "1e+", "1e-",   "1ee5", "0.",   "-0.",  "1.5e",
      " 1.5", "1.5 ", "1 .5", "1. 5", "- 1",   "0e0", "-0e-0", "1E5",  "1.0",  "-0",   "123456789"};
  std::mt19937_64 rng(3);
  MarkerMessage msg;
  std::vector<std::string> literal(3 * core::kMarkerCount);
  for (int round = 0; round < 20; ++round) {
    for (const std::string& bad : odd) {
      for (auto& l : literal) l = float32_literal(rng, -1, 12);
      const std::size_t at = rng() % literal.size();
      literal[at] = bad;
      const std::string text = datagram(literal, literal.size());
      const auto e = decode_markers(text, msg);
      nlohmann::json j;
      const Reference ref = reference(text, j);
      if (ref == Reference::Unknown) continue;
      if (ref == Reference::NotJson) {
        ASSERT_FALSE(e.ok()) << bad << " accepted in " << text;
        EXPECT_TRUE(not_json(e)) << bad << ": " << e.message();
        continue;
      }
      ASSERT_TRUE(e.ok()) << bad << ": " << e.message();
      const auto m = static_cast<core::Marker>(at / 3);
      const double want = j["markers"][std::string(core::name(m))][at % 3].get<double>();
      EXPECT_EQ(msg.frame.at(m)[static_cast<int>(at % 3)], want) << bad;
    }
  }
}

// Random single-byte changes within the coordinates of a datagram: bad JSON exactly when
// nlohmann_json rejects the text, and every coordinate as nlohmann_json reads it otherwise.
TEST(DecodeNumbers, MutatedCoordinatesAgreeWithNlohmannJson) {
  std::mt19937_64 rng(17);
  const std::string alphabet = "0123456789-+.eE,] [n";
  MarkerMessage msg;
  std::vector<std::string> literal(3 * core::kMarkerCount);
  std::size_t rejected = 0, accepted = 0;
  for (int n = 0; n < 20000; ++n) {
    for (auto& l : literal) l = any_literal(rng);
    std::string text = datagram(literal, literal.size());
    const std::size_t from = text.find("\"LFHD\""), to = text.size() - 2;
    for (std::uint64_t k = 1 + rng() % 2; k > 0; --k) {
      std::size_t at = from + rng() % (to - from);
      while (text[at] == '"' || std::isalpha(static_cast<unsigned char>(text[at]))) ++at;
      text[at] = alphabet[rng() % alphabet.size()];
    }
    const auto e = decode_markers(text, msg);
    nlohmann::json j;
    const Reference ref = reference(text, j);
    if (ref == Reference::Unknown) continue;
    if (ref == Reference::NotJson) {
      ASSERT_FALSE(e.ok()) << "accepted: " << text;
      ASSERT_TRUE(not_json(e)) << e.message() << " in " << text;
      ++rejected;
      continue;
    }
    if (!e.ok()) {  // valid JSON of the wrong shape (e.g. [1,2]): not a syntax error
      ASSERT_NE(error_kind(e), ErrorKind::BadJson) << e.message() << " in " << text;
      continue;
    }
    ++accepted;
    for (std::size_t i = 0; i < core::kMarkerCount; ++i) {
      const auto m = static_cast<core::Marker>(i);
      const auto& v = j["markers"][std::string(core::name(m))];
      if (!msg.frame.has(m)) continue;
      for (int c = 0; c < 3; ++c) {
        const double want = v[static_cast<std::size_t>(c)].get<double>();
        ASSERT_EQ(msg.frame.at(m)[c], want) << text;
      }
    }
  }
  EXPECT_GT(rejected, 1000u);
  EXPECT_GT(accepted, 1000u);
}

// Every prefix of a datagram (ending inside a key, a number, a vector, after a colon...) is
// rejected; under the fuzz build's AddressSanitizer, without reading past its end.
TEST(DecodeNumbers, EveryPrefixOfADatagramIsRejected) {
  std::mt19937_64 rng(29);
  std::vector<std::string> literal(3 * core::kMarkerCount);
  for (auto& l : literal) l = any_literal(rng);
  const std::string text = datagram(literal, 3);
  MarkerMessage msg;
  ASSERT_TRUE(decode_markers(text, msg).ok());
  for (std::size_t n = 0; n < text.size(); ++n) {
    // Its own heap block of exactly n bytes (a std::string would add a readable NUL, or keep
    // a short one inside itself), so that a read one past the end is an ASan report.
    const auto bytes = std::make_unique<char[]>(n == 0 ? 1 : n);
    std::memcpy(bytes.get(), text.data(), n);
    const std::string_view prefix(bytes.get(), n);
    EXPECT_FALSE(decode_markers(prefix, msg).ok()) << prefix;
  }
}

// Labels as labels.hpp's rule reads them (case ignored, a "Subject:" prefix stripped),
// whatever their length, case and characters, with a vector or null, in every position.
TEST(DecodeLabels, EveryLabelIsTheMarkerLabelsHppNames) {
  std::mt19937_64 rng(23);
  const std::string odd = "aZ09:_-. ~{}\x7f";
  MarkerMessage msg;
  for (int n = 0; n < 20000; ++n) {
    std::string label;
    if (rng() % 2) {
      label = std::string(core::name(static_cast<core::Marker>(rng() % core::kMarkerCount)));
      for (char& c : label) {
        if (rng() % 2) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
      }
      if (rng() % 4 == 0) label = (rng() % 2 ? "Movement_trial:" : ":") + label;
      if (rng() % 8 == 0) label.insert(rng() % (label.size() + 1), 1, odd[rng() % odd.size()]);
    } else {
      for (std::uint64_t k = rng() % 9; k > 0; --k) label += odd[rng() % odd.size()];
    }
    if (rng() % 16 == 0) label += "\xc3\xa9";  // U+00E9, not ASCII
    const std::string value = rng() % 4 ? "[1.5,-2.25,3]" : "null";
    const bool more = rng() % 2;  // then an unknown label
    const std::string text =
        R"({"type":"markers","subject":"S","frame":1,"markers":{"C7":[0,0,0],")" + label +
        "\":" + value + (more ? R"(,"Zq9":[1,2,3]}})" : "}}");
    ASSERT_TRUE(decode_markers(text, msg).ok()) << text;
    const auto m = marker_for_label(label);
    EXPECT_EQ(msg.unknown_labels, (m ? 0u : 1u) + (more ? 1u : 0u)) << label;
    if (!m) {
      EXPECT_TRUE(msg.frame.has(core::Marker::C7)) << label;
      continue;
    }
    EXPECT_EQ(msg.frame.has(*m), value != "null") << label;
    if (value != "null") {
      EXPECT_EQ(msg.frame.at(*m), core::Vec3(1.5, -2.25, 3)) << label;
    }
  }
}

}  // namespace
}  // namespace pigstream::protocol
