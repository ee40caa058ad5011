// The one Asio include of server/ (Boost 1.74 Asio under C++20 needs <utility> first).
#pragma once

#include <utility>

#include <boost/asio.hpp>

namespace pigstream::server {
namespace asio = boost::asio;
using tcp = asio::ip::tcp;
using udp = asio::ip::udp;
using Clock = std::chrono::steady_clock;
}  // namespace pigstream::server
