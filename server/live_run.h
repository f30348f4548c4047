#pragma once
// A live run: the simulator on a scenario (closed loop), or a rig (pose streams or cameras, and the command
// output that flies the agents: sensors/rig_source.h).
#include "sensors/rig.h"
#include "sensors/rig_source.h"
#include "sensors/scenario.h"
#include "server/computed_run.h"

#include <optional>

namespace encircle {

class LiveRun final : public ComputedRun {
 public:
  static std::unique_ptr<LiveRun> of_scenario(const Scenario& scenario, const Gains& gains, StepObserver observer);
  /// Opens the rig's inputs and outputs (throws RigError naming what does not open), or restarts `reuse` on them.
  static std::unique_ptr<LiveRun> of_rig(const Rig& rig, const Gains& gains, StepObserver observer,
                                         std::unique_ptr<RigSource> reuse = nullptr);

  const char* mode() const override { return "live"; }
  std::unique_ptr<Run> restart(const Gains& gains, StepObserver observer) override;
  bool repeats() const override { return scenario_.has_value(); }
  std::optional<log_format::Header> recording_header() const override;
  void describe(protocol::StateView& v) const override;

 private:
  LiveRun(std::unique_ptr<RangeSource> source, const Gains& gains, const LoopSetup& setup, StepObserver observer,
          double silence_wait);
  std::string seek_refusal(const std::string& action) const override;

  std::optional<Scenario> scenario_;
  std::optional<Rig> rig_;
};

}  // namespace encircle
