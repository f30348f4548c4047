// libFuzzer harness: one WebSocket text message through the command parser, then any gains it carries through
// the gain parser and validation, as the session does. Must never crash; errors are values.
#include "core/gains.h"
#include "json/json_read.h"
#include "sensors/scenario.h"
#include "server/protocol.h"

#include <cstdint>
#include <cstdlib>
#include <string_view>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace encircle;
  const protocol::Parsed p = protocol::parse_command(std::string_view(reinterpret_cast<const char*>(data), size));
  if (p.command.has_value() == !p.error.empty()) std::abort();  // exactly one of command and error
  if (p.command && p.command->type == protocol::Command::Type::set_gains) {
    try {
      const Gains g = parse_gains(p.command->gains, "gains", Gains{});
      (void)validate(g);
    } catch (const json_read::Error&) {
    }
  }
  return 0;
}
