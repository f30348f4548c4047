#pragma once
// Helpers for the tests that simulate: small scenario builders and the closed loop over the simulator.
#include "core/closed_loop.h"
#include "sensors/scenario.h"
#include "sensors/simulator.h"
#include "test_support.h"

#include <functional>

namespace encircle::test {

inline Scenario scenario_from(const std::string& json_text) {
  return parse_scenario(nlohmann::json::parse(json_text), "test scenario");
}

inline Scenario paper_scenario_with(const std::string& targets_json, const std::string& gains_json = "{}") {
  Scenario s = scenario_from(R"({"agents": [[0, 3, 0.5], [0, 6, 0.5]], "center_estimate": [0, 0, 0.5],
                                  "targets": )" + targets_json + "}");
  s.gains = parse_gains(nlohmann::json::parse(gains_json), "gains", s.gains);
  return s;
}

/// Runs the closed loop for `steps`, calling `each` with every frame and result; Upsilon starts at `start_phase`
/// (LoopSetup::start_phase).
inline RunStatistics run_closed_loop(const Scenario& s, std::int64_t steps,
                                     const std::function<void(const Frame&, const StepResult&)>& each = {},
                                     std::int64_t settle = 50, double start_phase = 0.0) {
  Simulator sim(s);
  ClosedLoop closed(s.gains, {s.center_estimate, s.target_weights(), start_phase}, settle);
  for (std::int64_t k = 0; k < steps; ++k)
    closed.step(sim, [&](const Frame& f, const StepResult& r) {
      if (each) each(f, r);
    });
  return closed.statistics();
}

}  // namespace encircle::test
