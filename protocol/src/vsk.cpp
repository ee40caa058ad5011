// VSK reader: a small XML tag scanner (no external XML library). Reads the NAME and
// VALUE attributes of every <Parameter> and <StaticParameter> element.
#include "pigstream/protocol/vsk.hpp"

#include <charconv>
#include <cmath>

namespace pigstream::protocol {
namespace {

using core::Status;

bool is_space(char c) { return c == ' ' || c == '\t' || c == '\r' || c == '\n'; }

bool is_name_char(char c) {
  return (c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '_' ||
         c == ':' || c == '-' || c == '.';
}

// Replaces the five predefined XML entities; other '&' sequences are kept as is.
std::string unescape(std::string_view s) {
  std::string out;
  out.reserve(s.size());
  static constexpr std::pair<std::string_view, char> kEntities[] = {
      {"&amp;", '&'}, {"&lt;", '<'}, {"&gt;", '>'}, {"&quot;", '"'}, {"&apos;", '\''}};
  for (std::size_t i = 0; i < s.size(); ++i) {
    bool done = false;
    if (s[i] == '&') {
      for (const auto& [ent, c] : kEntities) {
        if (s.substr(i, ent.size()) == ent) {
          out.push_back(c);
          i += ent.size() - 1;
          done = true;
          break;
        }
      }
    }
    if (!done) out.push_back(s[i]);
  }
  return out;
}

std::string line_of(std::string_view xml, std::size_t pos) {
  std::size_t line = 1;
  for (std::size_t i = 0; i < pos && i < xml.size(); ++i) line += xml[i] == '\n';
  return "line " + std::to_string(line);
}

struct Attributes {
  std::optional<std::string> name, value;
};

// Parses the attributes of a start tag body ("NAME=\"x\" VALUE='1'").
Status parse_attributes(std::string_view body, Attributes& out) {
  std::size_t i = 0;
  while (i < body.size()) {
    while (i < body.size() && is_space(body[i])) ++i;
    if (i >= body.size() || body[i] == '/') break;
    const std::size_t a = i;
    while (i < body.size() && is_name_char(body[i])) ++i;
    if (i == a) return Status::Error("bad attribute syntax");
    const std::string_view key = body.substr(a, i - a);
    while (i < body.size() && is_space(body[i])) ++i;
    if (i >= body.size() || body[i] != '=') return Status::Error("attribute without a value");
    ++i;
    while (i < body.size() && is_space(body[i])) ++i;
    if (i >= body.size() || (body[i] != '"' && body[i] != '\'')) {
      return Status::Error("unquoted attribute value");
    }
    const char quote = body[i++];
    const std::size_t end = body.find(quote, i);
    if (end == std::string_view::npos) return Status::Error("unterminated attribute value");
    const std::string_view raw = body.substr(i, end - i);
    if (key == "NAME") out.name = unescape(raw);
    if (key == "VALUE") out.value = unescape(raw);
    i = end + 1;
  }
  return Status::Ok();
}

std::optional<double> to_number(std::string_view s) {
  while (!s.empty() && is_space(s.front())) s.remove_prefix(1);
  while (!s.empty() && is_space(s.back())) s.remove_suffix(1);
  if (!s.empty() && s.front() == '+') s.remove_prefix(1);
  double v = 0;
  auto [ptr, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
  if (ec != std::errc() || ptr != s.data() + s.size() || !std::isfinite(v)) return std::nullopt;
  return v;
}

}  // namespace

core::Result<VskFile> parse_vsk(std::string_view xml) {
  if (xml.substr(0, 3) == "\xEF\xBB\xBF") xml.remove_prefix(3);  // UTF-8 BOM
  std::size_t i = 0;
  while (i < xml.size() && is_space(xml[i])) ++i;
  if (i >= xml.size() || xml[i] != '<') return Status::Error("not a VSK file: not XML");

  VskFile vsk;
  bool saw_model = false;
  std::size_t parameter_elements = 0;
  while (true) {
    const std::size_t lt = xml.find('<', i);
    if (lt == std::string_view::npos) break;
    if (xml.substr(lt, 4) == "<!--") {
      const std::size_t end = xml.find("-->", lt + 4);
      if (end == std::string_view::npos) {
        return Status::Error("not a VSK file: unterminated comment at " + line_of(xml, lt));
      }
      i = end + 3;
      continue;
    }
    // Find the tag's '>' outside quoted attribute values.
    std::size_t gt = lt + 1;
    char quote = 0;
    for (; gt < xml.size(); ++gt) {
      const char c = xml[gt];
      if (quote) {
        if (c == quote) quote = 0;
      } else if (c == '"' || c == '\'') {
        quote = c;
      } else if (c == '>') {
        break;
      } else if (c == '<') {
        return Status::Error("not a VSK file: '<' inside a tag at " + line_of(xml, gt));
      }
    }
    if (gt >= xml.size()) {
      return Status::Error("not a VSK file: unterminated tag at " + line_of(xml, lt));
    }
    std::string_view tag = xml.substr(lt + 1, gt - lt - 1);
    i = gt + 1;
    if (tag.empty() || tag.front() == '/' || tag.front() == '?' || tag.front() == '!') continue;
    std::size_t n = 0;
    while (n < tag.size() && is_name_char(tag[n])) ++n;
    if (n == 0) return Status::Error("not a VSK file: bad tag at " + line_of(xml, lt));
    const std::string_view element = tag.substr(0, n);
    if (element == "KinematicModel") saw_model = true;
    if (element != "Parameter" && element != "StaticParameter") continue;
    ++parameter_elements;
    Attributes attrs;
    if (Status st = parse_attributes(tag.substr(n), attrs); !st.ok()) {
      return Status::Error("bad VSK <" + std::string(element) + "> at " + line_of(xml, lt) + ": " +
                           st.message());
    }
    if (!attrs.name || !attrs.value) continue;  // e.g. an expression without a value
    const auto v = to_number(*attrs.value);
    if (!v) continue;
    vsk.parameters[*attrs.name] = *v;
    if (auto m = core::measure_from_name(*attrs.name)) vsk.measurements.set(*m, *v);
    if (*attrs.name == "HeadOffset") vsk.head_offset_rad = *v;
  }
  if (!saw_model) return Status::Error("not a VSK file: no <KinematicModel> element");
  if (parameter_elements == 0) return Status::Error("VSK file has no <Parameter> elements");
  return vsk;
}

}  // namespace pigstream::protocol
