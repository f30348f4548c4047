#pragma once
// The closed loop, written once for every caller (encircle run, the suite, import, the live session, the tests):
// a step takes the frame its source holds, runs the loop on it, adds the result to the run's figures, lets the
// caller see both (a log line, a state), and hands the commands back to the source, which moves to its next step.
#include "core/encirclement_loop.h"
#include "core/run_statistics.h"

#include <array>

namespace encircle {

/// What a closed loop steps on: the frame of the current step, and the commands back (a simulator moves its
/// agents by them, a rig sends them out, an open-loop source only moves on). sensors/range_source.h is one.
class LoopPort {
 public:
  virtual ~LoopPort() = default;
  virtual const Frame& frame() const = 0;
  virtual void apply(const std::array<Vec3, 2>& commands) = 0;
  /// Where the agents believe the centre will be at the next step, C_hat(k) + h_hat(k) (§2.5), told before
  /// apply(): a simulated camera yaws its agent towards it, as a drone keeping the group in view would.
  virtual void aim(const Vec3& next_center_estimate) { (void)next_center_estimate; }
};

class ClosedLoop {
 public:
  ClosedLoop(const Gains& gains, const LoopSetup& setup, std::int64_t settle_step = 50);

  /// frame -> step -> statistics -> observe(frame, result) -> apply. The result is valid until the next step.
  template <class Observe>
  const StepResult& step(LoopPort& port, Observe&& observe) {
    const Frame& frame = port.frame();
    const StepResult& result = loop_.step(frame);
    statistics_.add(result);
    observe(frame, result);
    port.aim(result.center_estimate + result.displacement_prediction);
    port.apply(result.commands);
    return result;
  }
  const StepResult& step(LoopPort& port) {
    return step(port, [](const Frame&, const StepResult&) {});
  }

  EncirclementLoop& loop() { return loop_; }
  const EncirclementLoop& loop() const { return loop_; }
  const RunStatistics& statistics() const { return statistics_; }
  const StepResult& last() const { return loop_.last(); }

 private:
  EncirclementLoop loop_;
  RunStatistics statistics_;
};

}  // namespace encircle
