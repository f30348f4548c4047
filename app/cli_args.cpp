#include "app/cli_args.h"

#include <cctype>
#include <cmath>
#include <cstdlib>
#include <stdexcept>

namespace encircle {

bool parse_integer(const std::string& text, std::int64_t low, std::int64_t high, std::int64_t& out) {
  try {
    std::size_t used = 0;
    const long long v = std::stoll(text, &used);
    if (used != text.size() || v < low || v > high) return false;
    out = v;
    return true;
  } catch (const std::logic_error&) {  // invalid_argument, out_of_range
    return false;
  }
}

bool parse_number(const std::string& text, double low, double high, double& out) {
  char* end = nullptr;
  const double v = std::strtod(text.c_str(), &end);
  if (text.empty() || *end != '\0' || !(v >= low && v <= high)) return false;
  out = v;
  return true;
}

bool parse_bytes(const std::string& text, std::uint64_t& out) {
  if (text.empty()) return false;
  double scale = 1;
  std::string digits = text;
  switch (std::toupper(static_cast<unsigned char>(text.back()))) {
    case 'K': scale = 1024.0; break;
    case 'M': scale = 1024.0 * 1024; break;
    case 'G': scale = 1024.0 * 1024 * 1024; break;
    default: break;
  }
  if (scale > 1) digits.pop_back();
  double v = 0;
  if (!parse_number(digits, 0, 1e15, v)) return false;
  v *= scale;
  if (!(v >= 1024.0 * 1024 && v <= 1024.0 * 1024 * 1024 * 1024)) return false;
  out = static_cast<std::uint64_t>(std::floor(v));
  return true;
}

}  // namespace encircle
