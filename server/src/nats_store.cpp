#include "nats_store.hpp"

namespace pigstream::server {

core::Status NatsSiteStore::save(std::string_view subject, std::string_view bytes) {
  core::Status st = local_->save(subject, bytes);
  std::lock_guard lock(mu_);
  pending_[std::string(subject)] = std::string(bytes);
  return st;
}

core::Status NatsSiteStore::remove(std::string_view subject) {
  core::Status st = local_->remove(subject);
  std::lock_guard lock(mu_);
  pending_[std::string(subject)] = std::nullopt;
  return st;
}

std::map<std::string, std::optional<std::string>> NatsSiteStore::take_pending() {
  std::lock_guard lock(mu_);
  return std::exchange(pending_, {});
}

}  // namespace pigstream::server
