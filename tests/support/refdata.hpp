// Test support: where the Nexus reference data and the built programs are.
// Reference data come from PIGSTREAM_REFDATA (environment) or the path resolved at
// configure time; when absent a test skips with a clear message, except under CI=true,
// where it fails.
#pragma once

#include <gtest/gtest.h>

#include <filesystem>
#include <optional>
#include <string>

namespace pigstream::testing {

// The refdata directory if it exists.
std::optional<std::filesystem::path> refdata_dir();
// A file under refdata (e.g. "cadop-pyCGM/Test_Files/Static_trial.c3d") if it exists.
std::optional<std::filesystem::path> refdata_file(const std::string& relative);
// Directory of the built programs (build/bin).
std::filesystem::path bin_dir();
std::filesystem::path source_dir();
bool running_in_ci();
std::string missing_refdata_message(const std::string& relative);

}  // namespace pigstream::testing

// Declares `var` as the path of a refdata file, or skips (fails under CI=true).
#define PIGSTREAM_REQUIRE_REFDATA(var, relative)                               \
  auto var##_opt = ::pigstream::testing::refdata_file(relative);               \
  if (!var##_opt) {                                                            \
    if (::pigstream::testing::running_in_ci()) {                               \
      FAIL() << ::pigstream::testing::missing_refdata_message(relative);       \
    } else {                                                                   \
      GTEST_SKIP() << ::pigstream::testing::missing_refdata_message(relative); \
    }                                                                          \
  }                                                                            \
  const std::filesystem::path var = *var##_opt
