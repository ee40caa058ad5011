// Build-time generator of the display's name lists (names.js) from core's tables, so the
// page never holds a hand-copied list: pigstream-web-names OUT.js
#include "pigstream/core/types.hpp"

#include <cstdio>
#include <fstream>
#include <string>
#include <string_view>

namespace {

template <class E>
std::string list(std::string_view js_name, std::size_t count) {
  std::string out = "export const " + std::string(js_name) + " = [";
  for (std::size_t i = 0; i < count; ++i) {
    out += (i ? ", '" : "'") + std::string(pigstream::core::name(static_cast<E>(i))) + "'";
  }
  return out + "];\n";
}

}  // namespace

int main(int argc, char** argv) {
  using namespace pigstream::core;
  if (argc != 2) {
    std::fprintf(stderr, "usage: %s OUT.js\n", argv[0]);
    return 2;
  }
  std::string js =
      "// Generated at build time by web/tools/names_js.cpp from core's name tables; do not "
      "edit.\n";
  js += list<Marker>("MARKER_NAMES", kMarkerCount);
  js += list<Joint>("JOINT_NAMES", kJointCount);
  js += list<Segment>("SEGMENT_NAMES", kSegmentCount);
  js += list<Angle>("ANGLE_NAMES", kAngleCount);
  std::ofstream out(argv[1], std::ios::trunc);
  out << js;
  if (!out.flush()) {
    std::fprintf(stderr, "%s: error: cannot write %s\n", argv[0], argv[1]);
    return 1;
  }
  return 0;
}
