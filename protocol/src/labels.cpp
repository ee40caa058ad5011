#include "pigstream/protocol/labels.hpp"

namespace pigstream::protocol {
namespace {

char ascii_upper(char c) { return c >= 'a' && c <= 'z' ? static_cast<char>(c - 'a' + 'A') : c; }

bool equal_ignoring_case(std::string_view a, std::string_view b) {
  if (a.size() != b.size()) return false;
  for (std::size_t i = 0; i < a.size(); ++i) {
    if (ascii_upper(a[i]) != ascii_upper(b[i])) return false;
  }
  return true;
}

}  // namespace

std::string_view strip_subject_prefix(std::string_view label) {
  const auto colon = label.rfind(':');
  return colon == std::string_view::npos ? label : label.substr(colon + 1);
}

std::optional<core::Marker> marker_for_label(std::string_view label) {
  const std::string_view name = strip_subject_prefix(label);
  if (auto exact = core::marker_from_name(name)) return exact;
  for (std::size_t i = 0; i < core::kMarkerCount; ++i) {
    const auto m = static_cast<core::Marker>(i);
    if (equal_ignoring_case(name, core::name(m))) return m;
  }
  return std::nullopt;
}

std::optional<core::Marker> mapped_marker(std::string_view label, const LabelMap& map) {
  if (map.extra.empty()) return std::nullopt;
  auto e = map.extra.find(std::string(label));
  if (e == map.extra.end()) e = map.extra.find(std::string(strip_subject_prefix(label)));
  if (e == map.extra.end()) return std::nullopt;
  return core::marker_from_name(e->second);
}

std::optional<core::Marker> marker_for_label(std::string_view label, const LabelMap& map) {
  const bool has_entry =
      !map.extra.empty() && (map.extra.count(std::string(label)) ||
                             map.extra.count(std::string(strip_subject_prefix(label))));
  return has_entry ? mapped_marker(label, map) : marker_for_label(label);
}

}  // namespace pigstream::protocol
