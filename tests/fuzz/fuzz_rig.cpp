// libFuzzer harness: bytes as a rig file (sensors/rig.h), then its "commands" block as the command output reads
// it (uplink/). Only json_read::Error may come out. Nothing is opened: a fuzzed rig must not bind ports or read
// the machine's files, so the harness stops where RigSource would start.
#include "json/json_read.h"
#include "sensors/rig.h"
#include "uplink/command_sink.h"

#include <cstdint>
#include <cstdlib>
#include <string>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace encircle;
  try {
    const Rig rig = parse_rig(json_read::parse(std::string(reinterpret_cast<const char*>(data), size), "fuzz.json"),
                              "fuzz.json", "/nonexistent-fuzz-base");
    if (rig.target_bodies.empty() || !(rig.dt > 0)) std::abort();  // the parser promised both
    for (const CameraSpec::Eye& eye : rig.camera.agents)
      if (!eye.stream.empty() && stream_host(eye.stream).size() > eye.stream.size()) std::abort();
    if (rig.type == Rig::Type::camera && rig.camera.marker_ids.size() != rig.target_bodies.size()) std::abort();
    if (!rig.commands.is_null()) {
      const CommandOutputConfig c = parse_command_output(rig.commands, "commands");
      if (c.format == CommandOutputConfig::Format::tello && (c.max_rc < 1 || c.max_rc > 100)) std::abort();
    }
  } catch (const json_read::Error&) {
  }
  return 0;
}
