#include "pigstream/clients/version.hpp"
namespace pigstream::clients {
std::string_view version() { return "0.1.0"; }
}  // namespace pigstream::clients
