// The one way this folder includes Boost.Asio: Boost 1.74's Asio under C++20 needs
// <utility> first.
#pragma once
// clang-format off
#include <utility>
#include <boost/asio.hpp>
// clang-format on
