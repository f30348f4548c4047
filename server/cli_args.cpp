#include "server/cli_args.h"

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

}  // namespace encircle
