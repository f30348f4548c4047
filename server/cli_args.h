#pragma once
// Reading the subcommands' option values: one rule for every integer a person types.
#include <cstdint>
#include <string>

namespace encircle {

/// The whole of `text` as a decimal integer in [low, high]; false (out untouched) for anything else.
bool parse_integer(const std::string& text, std::int64_t low, std::int64_t high, std::int64_t& out);

}  // namespace encircle
