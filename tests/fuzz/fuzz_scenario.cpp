// libFuzzer harness: bytes as a scenario file; a scenario that loads must also run a few steps. Only
// json_read::Error may come out of the loader. Relative paths resolve under a folder that does not exist, so the
// fuzzer cannot make the harness read the machine's files.
#include "core/encirclement_loop.h"
#include "json/json_read.h"
#include "sensors/scenario.h"
#include "sensors/simulator.h"

#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <string>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace encircle;
  Scenario s;
  try {
    s = parse_scenario(json_read::parse(std::string(reinterpret_cast<const char*>(data), size), "fuzz.json"),
                       "fuzz.json", "/nonexistent-fuzz-base");
  } catch (const json_read::Error&) {
    return 0;
  }
  Simulator sim(s);
  EncirclementLoop loop(s.gains, {s.center_estimate, s.target_weights()});
  for (int k = 0; k < 20 && k < s.steps; ++k) {
    const StepResult r = loop.step(sim.frame());
    if (!r.covariance.allFinite()) std::abort();
    sim.apply(r.commands);
  }
  return 0;
}
