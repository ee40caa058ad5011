// shortest_json: JSON text with every number in append_double's form.
#include "json_text.hpp"
#include "pigstream/protocol/messages.hpp"

#include <nlohmann/json.hpp>

namespace pigstream::protocol {
namespace {

using ordered = nlohmann::ordered_json;

void write(const ordered& j, std::string& out) {
  switch (j.type()) {
    case ordered::value_t::object: {
      out.push_back('{');
      bool first = true;
      for (const auto& [key, value] : j.items()) {
        if (!first) out.push_back(',');
        first = false;
        detail::append_string(key, out);
        out.push_back(':');
        write(value, out);
      }
      out.push_back('}');
      break;
    }
    case ordered::value_t::array: {
      out.push_back('[');
      for (std::size_t i = 0; i < j.size(); ++i) {
        if (i) out.push_back(',');
        write(j[i], out);
      }
      out.push_back(']');
      break;
    }
    case ordered::value_t::number_float:
      append_double(j.get<double>(), out);
      break;
    default:  // strings, integers, booleans, null: as the library writes them
      out.append(j.dump());
      break;
  }
}

}  // namespace

std::string shortest_json(std::string_view json_text) {
  const ordered j = ordered::parse(json_text.begin(), json_text.end(), nullptr, false);
  if (j.is_discarded()) return std::string(json_text);
  std::string out;
  out.reserve(json_text.size());
  write(j, out);
  return out;
}

}  // namespace pigstream::protocol
