// Where locked calibrations outlive the process. Subject saves its calibration through a
// StateStore after every change of it and removes it on reset; the server loads them all
// once at start-up. The bytes are protocol::encode_calibration_state's; the store only
// keeps them (one record per subject name, replaced atomically).
// Thread safety: implementations are safe to call from any thread for different
// subjects; one subject's calls come from its strand, in order.
#pragma once

#include "pigstream/core/status.hpp"

#include <filesystem>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

namespace pigstream::server {

class StateStore {
 public:
  struct Record {
    std::string name;   // the subject name the record was saved under
    std::string where;  // for logs ("state file /var/lib/.../S01.calibration.json")
    core::Result<std::string> bytes = core::Status::NotFound("not read");
  };
  virtual ~StateStore() = default;
  // Replaces the subject's record; on failure the previous record is kept (IOError).
  virtual core::Status save(std::string_view subject, std::string_view bytes) = 0;
  // Removes the subject's record; ok (and nothing logged) when there is none.
  virtual core::Status remove(std::string_view subject) = 0;
  // Every record, sorted by name (start-up).
  virtual std::vector<Record> load_all() = 0;
};

// No --state-dir: nothing is kept; save and remove succeed.
std::unique_ptr<StateStore> make_null_state_store();
// --state-dir: one file NAME.calibration.json per subject, written to a temporary file,
// fsynced and renamed over the old one (state_store_posix.cpp).
// `suffix` and `what` name another kind of record in the same directory (the biofeedback
// settings: ".biofeedback.json", "biofeedback settings").
std::unique_ptr<StateStore> make_directory_state_store(std::filesystem::path dir,
                                                       std::string suffix = ".calibration.json",
                                                       std::string what = "calibration");

}  // namespace pigstream::server
