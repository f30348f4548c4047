// The per-step cost of `encircle run --scenario FILE --steps N --summary`, measurable under callgrind: the same
// path (the scenario loader, the simulator, the closed loop and its statistics, no log) in a program that loads no
// image codecs. (The encircle binary links OpenCV's imgcodecs for `plot`, and libjxl's libhwy executes rdtscp in a
// static initializer, which valgrind 3.19 refuses on AVX-512 machines.) bench/instructions.sh runs it at two step
// counts; the difference over the difference in steps is the cost of one step.
// usage: encircle_run_cost SCENARIO STEPS
#include "core/closed_loop.h"
#include "sensors/scenario.h"
#include "sensors/simulator.h"

#include <cstdio>
#include <cstdlib>

int main(int argc, char** argv) {
  using namespace encircle;
  if (argc != 3) {
    std::fprintf(stderr, "usage: encircle_run_cost SCENARIO STEPS\n");
    return 2;
  }
  const Scenario s = load_scenario(argv[1]);
  const long steps = std::atol(argv[2]);
  Simulator sim(s, s.noise.seed);
  ClosedLoop closed(s.gains, {s.center_estimate, s.target_weights()});
  for (long k = 0; k < steps; ++k) closed.step(sim);
  const RunStatistics& st = closed.statistics();
  std::printf("{\"steps\": %lld, \"as_error_mean\": %.6f, \"clearance_min_settled\": %.6f}\n", (long long)st.steps,
              st.as_error_mean(), st.clearance_min_settled);
  return 0;
}
