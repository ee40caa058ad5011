#include "pigstream/protocol/nats_subjects.hpp"

namespace pigstream::protocol {

namespace {

constexpr std::string_view kPrefix = "pigstream.";
constexpr char kHex[] = "0123456789ABCDEF";

bool plain(char c) {
  return (c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '-';
}

int hex_value(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  return -1;  // lower case is never written, so never read
}

}  // namespace

std::string_view name(NatsStream s) {
  switch (s) {
    case NatsStream::Markers:
      return "markers";
    case NatsStream::Kinematics:
      return "kinematics";
    case NatsStream::Calibration:
      return "calibration";
    case NatsStream::Targets:
      return "targets";
  }
  return "unknown";
}

std::string nats_token(std::string_view subject_name) {
  std::string out;
  out.reserve(subject_name.size() + 8);
  for (char c : subject_name) {
    if (plain(c)) {
      out.push_back(c);
    } else {
      const auto b = static_cast<unsigned char>(c);
      out.push_back('_');
      out.push_back(kHex[b >> 4]);
      out.push_back(kHex[b & 0xF]);
    }
  }
  return out;
}

std::optional<std::string> subject_from_token(std::string_view token) {
  if (token.empty()) return std::nullopt;
  std::string out;
  out.reserve(token.size());
  for (std::size_t i = 0; i < token.size(); ++i) {
    const char c = token[i];
    if (plain(c)) {
      out.push_back(c);
      continue;
    }
    if (c != '_' || i + 2 >= token.size()) return std::nullopt;
    const int hi = hex_value(token[i + 1]), lo = hex_value(token[i + 2]);
    if (hi < 0 || lo < 0) return std::nullopt;
    const char decoded = static_cast<char>(hi * 16 + lo);
    if (plain(decoded)) return std::nullopt;  // nats_token never escapes these
    out.push_back(decoded);
    i += 2;
  }
  return out;
}

std::string nats_subject(std::string_view subject_name, NatsStream stream) {
  std::string out(kPrefix);
  out += nats_token(subject_name);
  out.push_back('.');
  out += name(stream);
  return out;
}

std::optional<NatsRoute> parse_nats_subject(std::string_view s) {
  if (s.substr(0, kPrefix.size()) != kPrefix) return std::nullopt;
  s.remove_prefix(kPrefix.size());
  const auto dot = s.find('.');
  if (dot == std::string_view::npos) return std::nullopt;
  auto subject = subject_from_token(s.substr(0, dot));
  if (!subject) return std::nullopt;
  const std::string_view stream = s.substr(dot + 1);
  for (NatsStream k : {NatsStream::Markers, NatsStream::Kinematics, NatsStream::Calibration,
                       NatsStream::Targets}) {
    if (stream == name(k)) return NatsRoute{std::move(*subject), k};
  }
  return std::nullopt;
}

std::optional<MessageHead> message_head(std::string_view bytes) {
  constexpr std::string_view kHead = "{\"v\":1,\"type\":\"";
  constexpr std::string_view kSubject = "\",\"subject\":\"";
  if (bytes.substr(0, kHead.size()) != kHead) return std::nullopt;
  bytes.remove_prefix(kHead.size());
  const auto type_end = bytes.find('"');
  if (type_end == std::string_view::npos) return std::nullopt;
  MessageHead h;
  h.type = bytes.substr(0, type_end);
  bytes.remove_prefix(type_end);
  if (bytes.substr(0, kSubject.size()) != kSubject) return std::nullopt;
  bytes.remove_prefix(kSubject.size());
  // Subject names never need JSON escapes ([A-Za-z0-9_.-]), so the next quote ends it.
  const auto subject_end = bytes.find_first_of("\"\\");
  if (subject_end == std::string_view::npos || bytes[subject_end] != '"') return std::nullopt;
  h.subject = bytes.substr(0, subject_end);
  return h;
}

}  // namespace pigstream::protocol
