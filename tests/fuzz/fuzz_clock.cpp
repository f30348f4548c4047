// libFuzzer harness: the replay clock under a log header's dt and any sequence of commands a client can send
// (play, pause, step, seek, speed, loop) and wall times the session can measure. The first line is a log header
// (as a replay reads it); what follows drives the clock. Whatever comes, the position is a frame of the log.
#include "replay/log_format.h"
#include "replay/player_clock.h"
#include "json/json_read.h"

#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <string_view>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace encircle;
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  const std::size_t newline = text.find('\n');
  const std::string_view header_line = text.substr(0, newline);
  std::size_t at = newline == std::string_view::npos ? size : newline + 1;
  auto take = [&](void* out, std::size_t n) {
    std::memset(out, 0, n);
    const std::size_t k = std::min(n, size - at);
    std::memcpy(out, data + at, k);
    at += k;
  };
  double dt = 0.1;
  const auto j = nlohmann::json::parse(header_line, nullptr, false);
  bool header_ok = false;
  if (!j.is_discarded()) {
    try {
      dt = log_format::parse_header(j).dt;
      header_ok = true;
      if (!(dt >= kMinStepSeconds && dt <= kMaxStepSeconds)) std::abort();  // the reader's own promise
    } catch (const json_read::Error&) {
    }
  }
  if (!header_ok) take(&dt, sizeof dt);  // no header: any bits as dt, as if a reader had let it through
  std::uint32_t frames = 0;
  take(&frames, sizeof frames);
  frames %= 1u << 20;
  PlayerClock clock(frames, dt);
  while (at < size) {
    std::uint8_t op = 0;
    double value = 0;
    take(&op, 1);
    take(&value, sizeof value);
    switch (op % 8) {
      case 0: clock.play(); break;
      case 1: clock.pause(); break;
      case 2: clock.step(); break;
      case 3: clock.seek(static_cast<std::size_t>(std::fabs(value) < 1e18 ? std::fabs(value) : 0)); break;
      case 4: clock.set_speed(value); break;
      case 5: clock.set_loop((op & 8) != 0); break;
      default: (void)clock.advance(value); break;
    }
    const std::size_t p = clock.position();
    if (frames == 0 ? p != 0 : p >= frames) std::abort();
    if (!(clock.speed() >= PlayerClock::kMinSpeed && clock.speed() <= PlayerClock::kMaxSpeed)) std::abort();
  }
  return 0;
}
