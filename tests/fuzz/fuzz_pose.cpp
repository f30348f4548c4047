// libFuzzer harness: bytes as UDP pose datagrams (one JSON line each, split at newlines) into the parser and a
// body's track, then resampled. Never throws; a resampled position is finite.
#include "sensors/pose_stream.h"

#include <cstdint>
#include <cstdlib>
#include <string>
#include <string_view>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace encircle;
  std::string_view rest(reinterpret_cast<const char*>(data), size);
  PoseTrack track(10.0, 1000);
  std::string error;
  while (!rest.empty()) {
    const auto nl = rest.find('\n');
    const std::string_view line = rest.substr(0, nl);
    rest = nl == std::string_view::npos ? std::string_view() : rest.substr(nl + 1);
    const auto packet = parse_pose_packet(line, error);
    if (!packet) {
      if (error.empty()) std::abort();  // a refusal always says why
      continue;
    }
    track.add(packet->t, packet->p);
    for (double dt : {-0.5, -0.05, 0.0})
      if (const auto p = track.at(packet->t + dt, 0.2); p && !p->allFinite()) std::abort();
  }
  return 0;
}
