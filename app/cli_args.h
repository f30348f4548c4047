#pragma once
// Reading the subcommands' option values: one rule for every integer, number and size a person types.
#include <cstdint>
#include <string>

namespace encircle {

/// The whole of `text` as a decimal integer in [low, high]; false (out untouched) for anything else.
[[nodiscard]] bool parse_integer(const std::string& text, std::int64_t low, std::int64_t high, std::int64_t& out);
/// The whole of `text` as a finite number in [low, high]; false (out untouched) for anything else.
[[nodiscard]] bool parse_number(const std::string& text, double low, double high, double& out);
/// "512M", "4G", "1000000": bytes from 1 MiB to 1 TiB (K, M, G are powers of 1024).
[[nodiscard]] bool parse_bytes(const std::string& text, std::uint64_t& out);

}  // namespace encircle
