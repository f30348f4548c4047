// libFuzzer harness: one WebSocket text message through the command parser, then any gains it carries through
// the gain parser and validation, as the session does; and the same bytes as a Foxglove client's message, as text and as binary
// (a Foxglove connection's two parsers). Must never crash; errors are values.
#include "core/gains.h"
#include "json/json_read.h"
#include "sensors/scenario.h"
#include "server/foxglove_protocol.h"
#include "server/protocol.h"

#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <string_view>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace encircle;
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  const foxglove_protocol::ClientMessage fox = foxglove_protocol::parse(text);
  if (fox.error.empty() == (fox.op == foxglove_protocol::ClientMessage::Op::ignored)) std::abort();  // one of them
  if (fox.subscriptions.size() > foxglove_protocol::kMaxSubscriptions || fox.names.size() > foxglove_protocol::kMaxParameterNames)
    std::abort();
  // The same bytes as a binary Foxglove message (a playback control request, or a refusal).
  const foxglove_protocol::ClientMessage binary = foxglove_protocol::parse_binary(text);
  if (binary.error.empty() != (binary.op == foxglove_protocol::ClientMessage::Op::playback)) std::abort();
  if (binary.op == foxglove_protocol::ClientMessage::Op::playback &&
      (!(binary.playback.speed > 0) || !std::isfinite(binary.playback.speed) || !binary.id || binary.id->size() > 64))
    std::abort();
  const protocol::Parsed p = protocol::parse_command(text);
  if (p.command.has_value() == !p.error.empty()) std::abort();  // exactly one of command and error
  if (p.command && p.command->type == protocol::Command::Type::history) {
    const protocol::Command& c = *p.command;
    if (c.history_from < 0 || c.history_to < c.history_from || c.history_fields == 0 ||
        (c.history_fields & ~protocol::kSeriesAll) != 0)
      std::abort();
    // The answer's text, with the input's bytes as values (NaN, infinities, huge and tiny numbers included), is
    // JSON whatever they are.
    StepRow row;
    if (size >= sizeof(float) * 4) {
      std::memcpy(&row.as_error_norm, data, sizeof(float));
      std::memcpy(&row.radius, data + 4, sizeof(float));
      std::memcpy(&row.clearance, data + 8, sizeof(float));
      std::memcpy(&row.center_error_norm, data + 12, sizeof(float));
    }
    row.k = c.history_from;
    const std::string answer = protocol::history(c.id, 1, {row, row}, c.history_fields, true);
    if (nlohmann::json::parse(answer, nullptr, false).is_discarded()) std::abort();
  }
  if (p.command && p.command->type == protocol::Command::Type::set_gains) {
    try {
      const Gains g = parse_gains(p.command->gains, "gains", Gains{});
      (void)validate(g);
    } catch (const json_read::Error&) {
    }
  }
  return 0;
}
