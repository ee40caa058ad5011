#include "refdata.hpp"

#include <cstdlib>
#include <string_view>

namespace pigstream::testing {

std::optional<std::filesystem::path> refdata_dir() {
  const char* env = std::getenv("PIGSTREAM_REFDATA");
  std::filesystem::path dir = (env && *env) ? env : PIGSTREAM_REFDATA_DEFAULT;
  std::error_code ec;
  if (std::filesystem::is_directory(dir, ec)) return dir;
  return std::nullopt;
}

std::optional<std::filesystem::path> refdata_file(const std::string& relative) {
  auto dir = refdata_dir();
  if (!dir) return std::nullopt;
  auto p = *dir / relative;
  std::error_code ec;
  if (std::filesystem::is_regular_file(p, ec)) return p;
  return std::nullopt;
}

std::filesystem::path bin_dir() { return PIGSTREAM_BIN_DIR; }
std::filesystem::path source_dir() { return PIGSTREAM_SOURCE_DIR; }

bool running_in_ci() {
  const char* ci = std::getenv("CI");
  return ci && std::string_view(ci) == "true";
}

std::string missing_refdata_message(const std::string& relative) {
  const char* env = std::getenv("PIGSTREAM_REFDATA");
  return "Nexus reference file '" + relative + "' not found under PIGSTREAM_REFDATA=" +
         std::string((env && *env) ? env : PIGSTREAM_REFDATA_DEFAULT) +
         " (set PIGSTREAM_REFDATA to the shared/refdata folder)";
}

}  // namespace pigstream::testing
